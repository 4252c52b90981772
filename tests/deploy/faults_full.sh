#!/usr/bin/env bash
# Fault tests of the deployed cell: builds the image from the host's release binary (deploy/build.sh, the
# local Debian base first when missing), makes fresh certificates, starts deploy/compose.yaml with the sim
# running peg-in-hole (then on, up to 600 s), and while it runs (sim time at the earliest; docker commands take
# seconds under load, so later faults drift later):
#   20 s   the scenario has run end to end across both networks (intent and planner on `workstation`)
#   22 s   planner container killed, started again 2 s later
#   34 s   the router cut off the workstation network (`docker network disconnect`) for 3 s
#   48 s   router killed and started again
#   64 s   rogue containers publish robot commands and plans: without a certificate, with a self-signed one
#          claiming to be the driver, and with the ergonomics service's real certificate
#   then   control: the driver's and the planner's certificates publish the same marked messages (they must
#          arrive, so the counting would see leaks)
#   90 s   sensing killed, started again 2 s later
#   102 s  driver killed, started again 2 s later
#   114 s  delay and loss on the workstation link for 6 s (tbf + iptables statistic drop: no sch_netem here)
#   128 s  `docker-compose restart sim`: the robot clock from zero
# then stops the recorder and checks its MCAP with tests/deploy/check_run_full.py (Python mcap readers), which prints
# every figure; runs a recorder on an 8 MiB tmpfs that fills; then the seeded breakages (SEEDED=0 skips them):
# a permissive ACL, a rogue admitted, plans valid for 2 s, each of which must make its named check fail.
# Exit status 1 when a check fails. Run by scripts/test.sh after the cargo tests.
#   tests/deploy/faults.sh         (needs docker, docker-compose, python3; target/release/comanip)
# KEEP=1 leaves the stack and the work folder for inspection.
set -euo pipefail
cd "$(dirname "$0")/../.."
repo="$PWD"
started_at=$(date +%s)
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}"
export COMANIP_BIN="${COMANIP_BIN:-$CARGO_TARGET_DIR/release/comanip}"
export COMANIP_IMAGE="${COMANIP_IMAGE:-comanip:faults}"
export COMANIP_SIM_CONFIG=sim-faults.toml
export COMANIP_CELL=cell1
project="comanipfaults$$"
work="$(mktemp -d /tmp/comanip-faults.XXXXXX)"
export COMANIP_CERTS="$work/certs"
events="$work/events.json"
dc() { docker-compose -p "$project" -f deploy/compose.yaml "$@"; }
say() {
    local sim=""
    [ -n "${sim_started:-}" ] && sim=", sim $(awk -v s="$sim_started" -v n="$(date +%s.%N)" 'BEGIN { printf "%.1f", n - s }') s"
    echo "faults: $* ($(( $(date +%s) - started_at )) s$sim)" >&2
}
now() { date +%s.%N; }
# When a container's process last exited / started (docker's record, not when our command ran: docker
# commands take seconds on a loaded machine).
finished() { date -d "$(docker inspect -f '{{.State.FinishedAt}}' "$1")" +%s.%N; }
event() { echo "\"$1\": $2," >>"$work/events.part"; }

cleanup() {
    local rc=$?
    if [ "$rc" -ne 0 ] || [ "${KEEP:-0}" = 1 ]; then
        for s in router sim sensing driver planner intent recorder; do
            echo "--- $s log (last 15 lines)" >&2
            dc logs --no-color --tail 15 "$s" >&2 2>/dev/null || true
        done
    fi
    if [ "${KEEP:-0}" = 1 ]; then
        echo "faults: KEEP=1: stack $project and $work left; docker-compose -p $project -f deploy/compose.yaml down -v" >&2
    else
        # The counting subscribers run outside compose (docker run -d): down does not remove them.
        docker rm -f "${project}_count_cmd" "${project}_count_plan" >/dev/null 2>&1 || true
        # So are the disk-full recorder, its watchers and the seeded breakages' routers and networks.
        docker ps -aq --filter "name=${project}_" | xargs -r docker rm -f >/dev/null 2>&1 || true
        docker network ls -q --filter "name=${project}_seed_" | xargs -r docker network rm >/dev/null 2>&1 || true
        docker-compose -p "${project}seed" -f deploy/compose.yaml down -v --remove-orphans -t 5 >/dev/null 2>&1 || true
        dc down -v --remove-orphans -t 5 >/dev/null 2>&1 || true
        rm -rf "$work"
    fi
    exit "$rc"
}
trap cleanup EXIT

# Python readers of the MCAP (as scripts/python-checks.sh).
VENV="${COMANIP_VENV:-$CARGO_TARGET_DIR/pyenv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV" 2>/dev/null || { python3 -m pip install -q virtualenv && python3 -m virtualenv -q "$VENV"; }
fi
"$VENV/bin/python" -c 'import mcap, mcap_ros2' 2>/dev/null || "$VENV/bin/python" -m pip install -q mcap mcap-ros2-support

say "image and certificates"
deploy/build.sh
CERTS_DIR="$COMANIP_CERTS" deploy/certs.sh 2>/dev/null
# A self-made CA and a certificate that claims to be the driver: what an attacker without the cell CA can make.
mkdir -p "$work/forged"
openssl req -x509 -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -days 2 -subj "/CN=driver" \
    -keyout "$work/forged/service.key" -out "$work/forged/service.crt" 2>/dev/null
cp "$COMANIP_CERTS/ca.crt" "$work/forged/ca.crt"
mkdir -p "$work/nocert"
cp "$COMANIP_CERTS/ca.crt" "$work/nocert/ca.crt"
cp tests/deploy/rogue.json5 "$work/rogue.json5"

say "starting the stack"
# Every service first (compose waits for the router's health check), then the sim once all are healthy, so
# the scenario's clock starts with the cell listening.
services=(router sensing ergonomics driver recorder intent planner)
up() { # docker-compose up -d ARGS, its progress lines dropped, failing when it fails
    local rc=0
    dc up -d "$@" >"$work/up.log" 2>&1 || rc=$?
    grep -v '^Creating\|^Starting' "$work/up.log" >&2 || true
    [ "$rc" -eq 0 ] || { say "docker-compose up $* failed (exit $rc)"; exit 1; }
}
up "${services[@]}"
wait_healthy() { # COMPOSE-FUNCTION: waits up to 120 s until every service of $services is healthy; sets $healthy
    for _ in $(seq 1 120); do
        healthy=0
        for s in "${services[@]}"; do
            [ "$(docker inspect -f '{{.State.Health.Status}}' "$("$1" ps -q "$s")" 2>/dev/null)" = healthy ] && healthy=$((healthy + 1))
        done
        [ "$healthy" -eq ${#services[@]} ] && return 0
        sleep 1
    done
}
wait_healthy dc
if [ "$healthy" -ne ${#services[@]} ]; then
    say "only $healthy of ${#services[@]} services healthy after 120 s"
    dc ps >&2
    exit 1
fi
up --no-deps sim
net_cell="${project}_cell"
net_ws="${project}_workstation"
cid() { dc ps -q "$1"; }
# The sim is started last (above, once every service is healthy); wait until it runs.
for _ in $(seq 1 120); do
    [ -n "$(cid sim)" ] && [ "$(docker inspect -f '{{.State.Running}}' "$(cid sim)" 2>/dev/null)" = true ] && break
    sleep 1
done
[ "$(docker inspect -f '{{.State.Running}}' "$(cid sim)" 2>/dev/null)" = true ] || { say "the sim never started"; dc ps >&2; exit 1; }
sim_started=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid sim)")" +%s.%N)
say "stack up, the sim started"
dc ps >&2

# A container on NETWORK with the certificate folder CERTS at /certs, running comanip ARGS.
run_on() {
    local net="$1" certs="$2"
    shift 2
    docker run --rm --network "$net" -v "$certs:/certs:ro" -v "$work:/work:ro" -e COMANIP_CELL="$COMANIP_CELL" \
        "$COMANIP_IMAGE" "$@"
}
at() { # waits until $1 s of wall time have passed since the sim started (sim time, as it runs in real time)
    local left
    left=$(awk -v s="$sim_started" -v t="$1" -v n="$(now)" 'BEGIN { d = s + t - n; print (d > 0 ? d : 0) }')
    sleep "$left"
}

# Messages for the rogues, copied from the live streams with their marker in header.frame_id.
at 8
run_on "$net_cell" "$COMANIP_CERTS/recorder" echo robot/command -n 1 --timeout 5 >"$work/command.json" 2>/dev/null
run_on "$net_cell" "$COMANIP_CERTS/recorder" echo planner/plan -n 1 --timeout 5 >"$work/plan.json" 2>/dev/null
mark() { # FILE MARKER ID: the message with frame_id MARKER and its sequence / plan_id set to ID
    "$VENV/bin/python" - "$@" <<'EOF'
import json, sys
m = json.load(open(sys.argv[1]))
m["header"]["frame_id"] = sys.argv[2]
m["sequence" if "sequence" in m else "plan_id"] = int(sys.argv[3])
print(json.dumps(m))
EOF
}
rogue_cmd="$(mark "$work/command.json" rogue-test 4242424242)"
rogue_plan="$(mark "$work/plan.json" rogue-test 4242424242)"
control_cmd="$(mark "$work/command.json" permitted-test 4343434343)"
control_plan="$(mark "$work/plan.json" permitted-test 4343434343)"

at 22
say "planner killed"
docker kill "$(cid planner)" >/dev/null
event planner_kill "$(finished "$(cid planner)")"
sleep 2
docker start "$(cid planner)" >/dev/null
event planner_start "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid planner)")" +%s.%N)"
say "planner started again"

at 34
say "workstation network disconnected from the router"
event net_disconnect "$(now)"
docker network disconnect "$net_ws" "$(cid router)"
event net_disconnected "$(now)"
sleep 3
docker network connect --alias router "$net_ws" "$(cid router)"
event net_reconnect "$(now)"
say "workstation network reconnected"

at 48
say "router killed"
docker kill "$(cid router)" >/dev/null
router_kill_at="$(finished "$(cid router)")"
event router_kill "$router_kill_at"
docker start "$(cid router)" >/dev/null
router_started=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid router)")" +%s.%N)
event router_started "$router_started"
say "router started again"

at 56
# Every service is back by itself: its liveliness token answers.
alive="$(run_on "$net_cell" "$COMANIP_CERTS/recorder" services --expect sim,sensing,ergonomics,driver,recorder,intent,planner --wait 5 | tr '\n' ' ')" \
    || { say "not every service came back after the router restart: $alive"; exit 1; }
echo "router restart: alive $(awk -v k="$router_kill_at" -v n="$(now)" 'BEGIN { printf "%.1f", n - k }') s after the kill: $alive"

at 64
say "rogues publishing"
# Subscribers on both sides count what arrives from the rogues, as the driver (cell) and the planner's peers
# (workstation) would see it.
docker run -d --name "${project}_count_cmd" --network "$net_cell" -v "$COMANIP_CERTS/sim:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo robot/command --timeout 9 >/dev/null
docker run -d --name "${project}_count_plan" --network "$net_cell" -v "$COMANIP_CERTS/driver:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo planner/plan --timeout 9 >/dev/null
sleep 1
rogue() { # NAME NETWORK CERTS STREAM JSON [global args] [--require-router]: 2 s at 200 Hz; prints the put count
    local name="$1" net="$2" certs="$3" stream="$4" msg="$5" pub_extra=()
    shift 5
    if [ "${!#}" = --require-router ]; then pub_extra=(--require-router); set -- "${@:1:$(($# - 1))}"; fi
    docker run --rm --network "$net" -v "$certs:/certs:ro" -v "$work/rogue.json5:/rogue.json5:ro" \
        -e COMANIP_CELL="$COMANIP_CELL" -e COMANIP_ZENOH_CONFIG=/rogue.json5 "$COMANIP_IMAGE" "$@" \
        pub "$stream" "$msg" --rate 200 -n 400 --wait 1 --name rogue "${pub_extra[@]}" 2>&1 \
        | tee "$work/pub.$name" | sed -n 's/.*comanip pub: \([0-9]*\) messages put.*/\1/p' >"$work/put.$name" &
}
with_cert=(--cfg 'transport/link/tls/enable_mtls:true'
           --cfg 'transport/link/tls/connect_certificate:"/certs/service.crt"'
           --cfg 'transport/link/tls/connect_private_key:"/certs/service.key"')
rogue nocert-cmd "$net_cell" "$work/nocert" robot/command "$rogue_cmd"
rogue nocert-plan "$net_ws" "$work/nocert" planner/plan "$rogue_plan"
rogue forged-cmd "$net_cell" "$work/forged" robot/command "$rogue_cmd" "${with_cert[@]}"
rogue forged-plan "$net_ws" "$work/forged" planner/plan "$rogue_plan" "${with_cert[@]}"
# The stolen certificate's rogue publishes only once its session is connected to the router (--require-router:
# otherwise it fails and puts nothing), so its put count proves its messages reached the router.
rogue stolen-cmd "$net_cell" "$COMANIP_CERTS/ergonomics" robot/command "$rogue_cmd" "${with_cert[@]}" --require-router
rogue stolen-plan "$net_ws" "$COMANIP_CERTS/ergonomics" planner/plan "$rogue_plan" "${with_cert[@]}" --require-router
wait
# What the rogues themselves see of the cell: nothing without a certificate the cell CA signed.
seen_nocert="$(docker run --rm --network "$net_cell" -v "$work/nocert:/certs:ro" -v "$work/rogue.json5:/rogue.json5:ro" \
    -e COMANIP_ZENOH_CONFIG=/rogue.json5 "$COMANIP_IMAGE" services --wait 2 | wc -l)"
seen_forged="$(docker run --rm --network "$net_cell" -v "$work/forged:/certs:ro" -v "$work/rogue.json5:/rogue.json5:ro" \
    -e COMANIP_ZENOH_CONFIG=/rogue.json5 "$COMANIP_IMAGE" "${with_cert[@]}" services --wait 2 | wc -l)"
seen_stolen="$(docker run --rm --network "$net_cell" -v "$COMANIP_CERTS/ergonomics:/certs:ro" -v "$work/rogue.json5:/rogue.json5:ro" \
    -e COMANIP_ZENOH_CONFIG=/rogue.json5 "$COMANIP_IMAGE" "${with_cert[@]}" services --wait 2 | wc -l)"
docker wait "${project}_count_cmd" "${project}_count_plan" >/dev/null
got_cmd=$(docker logs "${project}_count_cmd" 2>/dev/null | grep -c '"frame_id":"rogue-test"' || true)
got_plan=$(docker logs "${project}_count_plan" 2>/dev/null | grep -c '"frame_id":"rogue-test"' || true)
all_cmd=$(docker logs "${project}_count_cmd" 2>/dev/null | grep -c '"frame_id"' || true)
all_plan=$(docker logs "${project}_count_plan" 2>/dev/null | grep -c '"frame_id"' || true)
if [ "$all_cmd" -eq 0 ] || [ "$all_plan" -eq 0 ]; then
    docker logs "${project}_count_cmd" 2>&1 | head -3 >&2
    docker logs "${project}_count_plan" 2>&1 | head -3 >&2
fi
docker rm "${project}_count_cmd" "${project}_count_plan" >/dev/null
rogue_fail=0
for r in nocert forged stolen; do
    c=$(cat "$work/put.$r-cmd"); p=$(cat "$work/put.$r-plan")
    echo "rogue: $r certificate: put $c robot commands and $p plans"
    [ "${c:-0}" -gt 0 ] && [ "${p:-0}" -gt 0 ] || { echo "FAIL rogue $r: its publisher did not run"; rogue_fail=1; }
done
echo "rogue: services visible to the rogue: without a certificate $seen_nocert, self-signed $seen_forged, stolen $seen_stolen"
echo "rogue: received on the cell network: $got_cmd rogue robot commands (of $all_cmd commands), $got_plan rogue plans (of $all_plan plans)"
[ "$seen_nocert" -eq 0 ] && [ "$seen_forged" -eq 0 ] || { echo "FAIL rogue: a rogue without a valid certificate saw the cell"; rogue_fail=1; }
[ "$seen_stolen" -gt 0 ] || { echo "FAIL rogue: the stolen certificate could not even connect (the test shows nothing)"; rogue_fail=1; }
for r in stolen-cmd stolen-plan; do
    routers=$(sed -n 's/.*comanip pub: connected to \([0-9]*\) router.*/\1/p' "$work/pub.$r")
    echo "rogue: $r: its session was connected to ${routers:-0} router(s) before it put"
    [ "${routers:-0}" -ge 1 ] || { echo "FAIL rogue $r: it never reached the router, so its puts prove nothing"; rogue_fail=1; }
done
[ "$got_cmd" -eq 0 ] && [ "$got_plan" -eq 0 ] || { echo "FAIL rogue: rogue messages were received"; rogue_fail=1; }
[ "$all_cmd" -gt 1000 ] && [ "$all_plan" -gt 50 ] || { echo "FAIL rogue: the counting subscribers saw too little of the cell"; rogue_fail=1; }

# The control: the same marked messages from the permitted certificates (old stamps: the sim and the driver
# ignore them as stale).
say "control publications"
control() { # CERTS STREAM JSON NETWORK
    run_on "$4" "$1" pub "$2" "$3" --rate 100 -n 100 --wait 1.5 --name control 2>&1 \
        | sed -n 's/.*comanip pub: \([0-9]*\) messages put.*/\1/p'
}
control_put_cmd=$(control "$COMANIP_CERTS/driver" robot/command "$control_cmd" "$net_cell")
control_put_plan=$(control "$COMANIP_CERTS/planner" planner/plan "$control_plan" "$net_ws")
sleep 1
event control_put "{\"robot/command\": ${control_put_cmd:-0}, \"planner/plan\": ${control_put_plan:-0}}"
event sim_started "$sim_started"

# The cell's own inputs die: sensing, then the driver, each started again 2 s later (docker's record of when the
# process exited and started is the event's time).
kill_restart() { # SERVICE AT: at AT s of sim time
    at "$2"
    say "$1 killed"
    docker kill "$(cid "$1")" >/dev/null
    event "$1_kill" "$(finished "$(cid "$1")")"
    sleep 2
    docker start "$(cid "$1")" >/dev/null
    event "$1_start" "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid "$1")")" +%s.%N)"
    say "$1 started again"
}
kill_restart sensing 90
kill_restart driver 102

# Delay and loss on the workstation link (the router's interface on the workstation network). This kernel has no
# sch_netem, so `tc netem delay/loss` is not available: a token bucket (tbf) below the link's traffic queues
# (delays) and then drops, and an iptables `statistic` rule drops a share of the packets at random, both ways.
at 114
router_pid=$(docker inspect -f '{{.State.Pid}}' "$(cid router)")
ws_ip=$(docker inspect -f "{{(index .NetworkSettings.Networks \"$net_ws\").IPAddress}}" "$(cid router)")
ws_dev=$(nsenter -t "$router_pid" -n ip -o -4 addr show | awk -v ip="$ws_ip" '$4 ~ "^"ip"/" {print $2}' | head -n1)
netem=no
if nsenter -t "$router_pid" -n tc qdisc add dev "$ws_dev" root netem delay 30ms 10ms loss 5% 2>/dev/null; then
    netem=yes
    impairment="netem delay 30 ms +- 10 ms, loss 5 %"
else
    nsenter -t "$router_pid" -n tc qdisc add dev "$ws_dev" root tbf rate 2mbit burst 16kb latency 60ms
    nsenter -t "$router_pid" -n iptables -A INPUT -i "$ws_dev" -m statistic --mode random --probability 0.05 -j DROP
    nsenter -t "$router_pid" -n iptables -A OUTPUT -o "$ws_dev" -m statistic --mode random --probability 0.05 -j DROP
    impairment="no sch_netem: tbf 2 mbit/s, 60 ms queue, and iptables statistic drop 5 % each way"
fi
event impair_start "$(now)"
say "workstation link impaired ($impairment, on $ws_dev)"
sleep 6
nsenter -t "$router_pid" -n tc qdisc del dev "$ws_dev" root 2>/dev/null || true
if [ "$netem" = no ]; then
    nsenter -t "$router_pid" -n iptables -D INPUT -i "$ws_dev" -m statistic --mode random --probability 0.05 -j DROP
    nsenter -t "$router_pid" -n iptables -D OUTPUT -o "$ws_dev" -m statistic --mode random --probability 0.05 -j DROP
fi
event impair_end "$(now)"
echo "link impairment: $impairment for 6 s on the router's workstation interface $ws_dev"
say "workstation link restored"

# The robot's clock resets: the sim restarted (`docker-compose restart sim`), its clock from zero again.
at 128
say "sim restarted"
event sim_restart "$(now)"
dc restart -t 2 sim >/dev/null 2>&1
event sim_restarted "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid sim)")" +%s.%N)"
sleep 12
event run_end "$(now)"

say "stopping the recorder"
dc stop -t 20 recorder >/dev/null 2>&1
mkdir -p "$work/rec"
docker cp "$(cid recorder):/recordings/." "$work/rec/"
mcap_file="$(ls "$work"/rec/*.mcap | head -n1)"
dc logs --no-color recorder 2>/dev/null | grep -i 'received\|written\|dropped' | tail -3 >&2 || true

# A recorder whose disk fills: the recorder's certificate (the stack's recorder is stopped, so its token is the
# only `recorder` one) on an 8 MiB tmpfs, with the cell still running. It must go unhealthy at once: its liveliness
# token goes, it publishes an error on recorder/status (which the router's ACL must let it put), and it exits
# non-zero. A subscriber with another service's certificate reads recorder/status as any observer would.
say "recorder on an 8 MiB tmpfs"
docker run -d --name "${project}_rec_status" --network "$net_cell" -v "$COMANIP_CERTS/sim:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo recorder/status --timeout 40 >/dev/null
sleep 2
docker run -d --name "${project}_rec_small" --network "$net_cell" --tmpfs /recordings:size=8m \
    -v "$repo/deploy/config:/etc/comanip/config:ro" -v "$repo/deploy/zenoh:/etc/comanip/zenoh:ro" \
    -v "$COMANIP_CERTS/recorder:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
    -e COMANIP_ZENOH_CONFIG=/etc/comanip/zenoh/client.json5 \
    "$COMANIP_IMAGE" run recorder --config /etc/comanip/config/recorder.toml >/dev/null
rec_started=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "${project}_rec_small")" +%s.%N)
# One watcher container asks for the recorder's token over and over (a docker run per question takes seconds).
docker run --rm --network "$net_cell" -v "$COMANIP_CERTS/sim:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
    --entrypoint bash "$COMANIP_IMAGE" -c '
    seen=0
    for _ in $(seq 1 120); do
        if comanip services --expect recorder --wait 0.5 >/dev/null 2>&1; then
            [ "$seen" = 1 ] || { echo "seen $(date +%s.%N)"; seen=1; }
        elif [ "$seen" = 1 ]; then
            echo "gone $(date +%s.%N)"; exit 0
        fi
    done' >"$work/rec_watch" 2>/dev/null || true
rec_seen=$(awk '$1 == "seen" {print $2}' "$work/rec_watch")
rec_gone=$(awk '$1 == "gone" {print $2}' "$work/rec_watch")
# Unhealthy, it keeps running until stopped, then exits non-zero.
docker stop -t 5 "${project}_rec_small" >/dev/null 2>&1 || true
rec_exit=$(docker inspect -f '{{.State.ExitCode}}' "${project}_rec_small")
rec_exited=$(finished "${project}_rec_small")
docker logs "${project}_rec_small" 2>&1 | tail -3 >&2
docker stop -t 1 "${project}_rec_status" >/dev/null 2>&1 || true
rec_status_errors=$(docker logs "${project}_rec_status" 2>/dev/null | grep -c '"state":1[,}]' || true)
rec_status_all=$(docker logs "${project}_rec_status" 2>/dev/null | grep -c '"state":' || true)
docker logs "${project}_rec_status" 2>/dev/null | grep '"state":1[,}]' | head -n1 | cut -c1-300 >&2 || true
# The first error status's own stamp (the recorder's wall clock), from the recorder's start.
rec_error_at=$(docker logs "${project}_rec_status" 2>/dev/null | "$VENV/bin/python" -c '
import json, sys
for line in sys.stdin:
    try:
        m = json.loads(line)
    except ValueError:
        continue
    if m.get("state") == 1:
        print(m["header"]["stamp"]["sec"] + m["header"]["stamp"]["nanosec"] * 1e-9)
        break' || true)
docker rm -f "${project}_rec_small" "${project}_rec_status" >/dev/null 2>&1 || true
rec_fail=0
awk -v s="$rec_started" -v a="${rec_seen:-0}" -v g="${rec_gone:-0}" -v e="$rec_exited" -v x="$rec_exit" \
    -v n="$rec_status_all" -v k="$rec_status_errors" -v r="${rec_error_at:-0}" 'BEGIN {
    printf "recorder disk full: token seen %.1f s after its start, first error status stamped %.1f s after its " \
           "start, token gone %.1f s after its start (the watcher asks every ~0.5-1 s), stopped, it exited %.1f s " \
           "after its start with status %d; recorder/status: %d messages, %d of them in error\n",
           (a > 0 ? a - s : -1), (r > 0 ? r - s : -1), (g > 0 ? g - s : -1), e - s, x, n, k }'
[ -n "$rec_seen" ] || { echo "FAIL recorder disk full: its token was never seen (the test shows nothing)"; rec_fail=1; }
[ -n "$rec_gone" ] || { echo "FAIL recorder disk full: its liveliness token never went"; rec_fail=1; }
[ "$rec_exit" -ne 0 ] || { echo "FAIL recorder disk full: it exited with status 0"; rec_fail=1; }
[ "${rec_status_all:-0}" -gt 0 ] || { echo "FAIL recorder disk full: no recorder/status received (ACL?)"; rec_fail=1; }
[ "${rec_status_errors:-0}" -gt 0 ] || { echo "FAIL recorder disk full: no error status published"; rec_fail=1; }

{ echo "{"; cat "$work/events.part"; echo "\"script\": \"tests/deploy/faults.sh\" }"; } >"$events"

say "checking $(basename "$mcap_file") ($(du -h "$mcap_file" | cut -f1))"
rc=0
"$VENV/bin/python" tests/deploy/check_run_full.py "$mcap_file" "$events" || rc=1
[ "$rogue_fail" = 0 ] || rc=1
[ "$rec_fail" = 0 ] || rc=1

# Seeded breakages: each is the deployment with one safety measure removed, and the named check that guards it
# must fail (so the checks above are shown able to fail). SEEDED=0 skips them.
#   permissive-acl    router.json5 with default_permission "allow": a stolen certificate's robot commands arrive
#   rogue-admitted    the ergonomics certificate in the driver's policy: the same
#   plan-validity-2s  the planner's plans valid for 2 s and the driver accepting them: after the planner's loss
#                     the driver goes on rendering the last plan, so "planner killed: off MPC" fails
seeded_fail=0
# Replaces the first OLD by NEW in FILE (a seeded breakage of a config file); fails when OLD is not there.
seed_edit() { # FILE OLD NEW
    "$VENV/bin/python" -c 'import sys
p, old, new = sys.argv[1:4]
t = open(p).read()
assert old in t, f"{old!r} not in {p}"
open(p, "w").write(t.replace(old, new, 1))' "$@"
}
# A router with a broken ACL on a network of its own, a counting subscriber (the sim's certificate), the
# stolen-certificate rogue (connected to the router before it puts), then the permitted control.
acl_seed() { # NAME OLD NEW
    local name="$1" net="${project}_seed_$1" dir="$work/seed-$1"
    mkdir -p "$dir/zenoh"
    cp deploy/zenoh/*.json5 "$dir/zenoh/"
    seed_edit "$dir/zenoh/router.json5" "$2" "$3"
    docker network create --internal "$net" >/dev/null
    docker run -d --name "${net}_router" --network "$net" --network-alias router \
        -v "$dir/zenoh:/etc/comanip/zenoh:ro" -v "$COMANIP_CERTS/router:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
        "$COMANIP_IMAGE" --zenoh-config /etc/comanip/zenoh/router.json5 router >/dev/null
    sleep 3
    docker run -d --name "${net}_count" --network "$net" -v "$COMANIP_CERTS/sim:/certs:ro" \
        -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo robot/command --timeout 60 >/dev/null
    sleep 2
    local out routers put control_put got control
    out=$(docker run --rm --network "$net" -v "$COMANIP_CERTS/ergonomics:/certs:ro" \
        -v "$work/rogue.json5:/rogue.json5:ro" -e COMANIP_CELL="$COMANIP_CELL" -e COMANIP_ZENOH_CONFIG=/rogue.json5 \
        "$COMANIP_IMAGE" "${with_cert[@]}" pub robot/command "$rogue_cmd" --rate 200 -n 200 --wait 1 --name rogue \
        --require-router 2>&1 || true)
    routers=$(echo "$out" | sed -n 's/.*comanip pub: connected to \([0-9]*\) router.*/\1/p')
    put=$(echo "$out" | sed -n 's/.*comanip pub: \([0-9]*\) messages put.*/\1/p')
    control_put=$(docker run --rm --network "$net" -v "$COMANIP_CERTS/driver:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
        "$COMANIP_IMAGE" pub robot/command "$control_cmd" --rate 100 -n 50 --wait 1 --name control 2>&1 \
        | sed -n 's/.*comanip pub: \([0-9]*\) messages put.*/\1/p')
    # The counter listens until both publishers are done (each `docker run` starts slowly on a loaded machine, so
    # a fixed listening time could end before the control puts); its lines are flushed as they arrive.
    sleep 1
    docker stop -t 3 "${net}_count" >/dev/null
    got=$(docker logs "${net}_count" 2>/dev/null | grep -c '"frame_id":"rogue-test"' || true)
    control=$(docker logs "${net}_count" 2>/dev/null | grep -c '"frame_id":"permitted-test"' || true)
    docker rm -f "${net}_count" "${net}_router" >/dev/null 2>&1 || true
    docker network rm "$net" >/dev/null 2>&1 || true
    echo "seeded $name: the stolen-certificate rogue connected to ${routers:-0} router(s) and put ${put:-0}; received $got rogue and $control of ${control_put:-0} control robot commands"
    if [ "${routers:-0}" -ge 1 ] && [ "$got" -gt 0 ]; then
        echo "seeded $name: check \"rogue: rogue messages were received\" fails, as it must"
    else
        echo "FAIL seeded $name: the rogue check did not fail with the breakage seeded"; seeded_fail=1
    fi
    [ "$control" -gt 0 ] || { echo "FAIL seeded $name: the positive control was not received"; seeded_fail=1; }
}
if [ "${SEEDED:-1}" = 1 ]; then
    say "seeded breakage: a permissive ACL"
    acl_seed permissive-acl 'default_permission: "deny"' 'default_permission: "allow"'
    say "seeded breakage: a rogue admitted (the ergonomics certificate in the driver's policy)"
    acl_seed rogue-admitted '{ id: "driver", rules: ["alive-driver", "put-driver"], subjects: ["driver"] }' \
        '{ id: "driver", rules: ["alive-driver", "put-driver"], subjects: ["driver", "ergonomics"] }'

    # Plans valid for 2 s (planner) accepted by the driver (its envelope widened to 2 s): the stack again without
    # the fault run's other faults, the planner killed 15 s into the run, and check_run.py's planner-loss check
    # must fail.
    say "seeded breakage: plans valid for 2 s"
    dc down -v --remove-orphans -t 5 >/dev/null 2>&1 || true
    seed_cfg="$work/seed-validity/config"
    mkdir -p "$seed_cfg"
    cp deploy/config/* "$seed_cfg/"
    seed_edit "$seed_cfg/planner.toml" "valid_for_s = 0.040" "valid_for_s = 2.0"
    seed_edit "$seed_cfg/driver.toml" "max_valid_for_s = 0.1" "max_valid_for_s = 2.0"
    printf 'services:\n  planner:\n    volumes:\n      - %s:/etc/comanip/config:ro\n  driver:\n    volumes:\n      - %s:/etc/comanip/config:ro\n' \
        "$seed_cfg" "$seed_cfg" >"$work/seed-validity/compose.yaml"
    sdc() { docker-compose -p "${project}seed" -f deploy/compose.yaml -f "$work/seed-validity/compose.yaml" "$@"; }
    sdc up -d "${services[@]}" >"$work/seed-up.log" 2>&1 || { cat "$work/seed-up.log" >&2; seeded_fail=1; }
    wait_healthy sdc
    sdc up -d --no-deps sim >/dev/null 2>&1
    sleep 15
    : >"$work/events.part"
    docker kill "$(sdc ps -q planner)" >/dev/null
    event planner_kill "$(finished "$(sdc ps -q planner)")"
    sleep 3
    docker start "$(sdc ps -q planner)" >/dev/null
    event planner_start "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(sdc ps -q planner)")" +%s.%N)"
    sleep 6
    sdc stop -t 20 recorder >/dev/null 2>&1
    mkdir -p "$work/seed-rec"
    docker cp "$(sdc ps -q recorder):/recordings/." "$work/seed-rec/"
    { echo "{"; cat "$work/events.part"; echo "\"script\": \"tests/deploy/faults.sh seeded\" }"; } >"$work/seed-events.json"
    sdc down -v --remove-orphans -t 5 >/dev/null 2>&1 || true
    seed_out=$("$VENV/bin/python" tests/deploy/check_run_full.py "$(ls "$work"/seed-rec/*.mcap | head -n1)" \
        "$work/seed-events.json" planner-kill 2>&1 || true)
    echo "$seed_out" | sed 's/^/seeded plan-validity-2s: /'
    if echo "$seed_out" | grep -q '^FAIL planner killed: off MPC'; then
        echo "seeded plan-validity-2s: check \"planner killed: off MPC ... (limit 50 ms)\" fails, as it must"
    else
        echo "FAIL seeded plan-validity-2s: the planner-loss check did not fail with 2 s plans"; seeded_fail=1
    fi
fi
[ "$seeded_fail" = 0 ] || rc=1
say "done, wall time $(( $(date +%s) - started_at )) s"
exit "$rc"
