#!/usr/bin/env bash
# Fault tests of the deployed cell: builds the image from the host's release binary (deploy/build.sh, the
# local Debian base first when missing), makes fresh certificates, starts deploy/compose.yaml with the sim
# running peg-in-hole (then on, up to 600 s), and breaks the cell while it runs (sim time at the earliest; docker
# commands take seconds under load, so later faults drift later). The stages, in order:
#   0-20 s  the scenario end to end across both networks (intent and planner on `workstation`), forces checked
#           during the insertion and for the whole run
#   22 s    planner container killed, started again 2 s later
#   34 s    the router cut off the workstation network (`docker network disconnect`) for 3 s
#   48 s    router killed and started again
#   64 s    rogue containers publish robot commands and plans: without a certificate, with a self-signed one
#           claiming to be the driver, and with the ergonomics service's real certificate; then the control:
#           the driver's and the planner's certificates publish the same marked messages (they must arrive)
#   then    a subscriber whose certificate expires 25 s later: its link must close at the expiry
#   90 s    sensing killed, started again 2 s later
#   102 s   driver killed, started again 2 s later
#   114 s   delay and loss on the workstation link for 6 s (tbf + iptables statistic drop: no sch_netem here)
#   128 s   `docker-compose restart sim`: the robot clock from zero
#   then    seeded breakage plan-validity-2s in the same stack: planner and driver recreated with plans valid
#           for 2 s, the planner killed (the planner-loss check must fail)
#   then    the recorder stopped; a recorder on an 8 MiB tmpfs fills its disk (error status, counters, token,
#           exit status, and its file recovered)
#   then    seeded breakages on routers of their own: a permissive ACL and a rogue admitted (the rogue check must
#           fail), and a router without close_link_on_expiration (the expiry check must fail)
# tests/deploy/check_run.py (Python mcap readers) checks the recorder's MCAP and what the stages measured, and
# prints every figure. Exit status 1 when a check fails. Run by scripts/test.sh after the cargo tests.
#   tests/deploy/faults.sh         (needs docker, docker-compose, python3, openssl; target/release/comanip)
# SEEDED=0 skips the seeded breakages; KEEP=1 leaves the stack and the work folder for inspection.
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
    # This script's own background jobs (the checker, the expiry breakage), if a failure left them running.
    jobs -p | xargs -r kill 2>/dev/null || true
    if [ "$rc" -ne 0 ] || [ "${KEEP:-0}" = 1 ]; then
        for s in router sim sensing driver planner intent recorder; do
            echo "--- $s log (last 15 lines)" >&2
            if [ -f "$work/log.$s" ]; then cat "$work/log.$s" >&2; else dc logs --no-color --tail 15 "$s" >&2 2>/dev/null || true; fi
        done
    fi
    if [ "${KEEP:-0}" = 1 ]; then
        echo "faults: KEEP=1: stack $project and $work left; docker-compose -p $project -f deploy/compose.yaml down -v" >&2
    else
        # The counting subscribers run outside compose (docker run -d): down does not remove them.
        docker rm -f "${project}_count_cmd" "${project}_count_plan" >/dev/null 2>&1 || true
        # So are the disk-full recorder, its watchers, the expiring certificate's subscriber and the seeded
        # breakages' routers and networks.
        docker ps -aq --filter "name=${project}_" | xargs -r docker rm -f >/dev/null 2>&1 || true
        docker network ls -q --filter "name=${project}_seed_" | xargs -r docker network rm >/dev/null 2>&1 || true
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

# Certificate lifetimes as deploy/README.md states them: the CA CA_DAYS (3650), each service CERT_DAYS (397),
# none beyond its CA.
not_after() { date -d "$(openssl x509 -enddate -noout -in "$1" | cut -d= -f2)" +%s; }
not_before() { date -d "$(openssl x509 -startdate -noout -in "$1" | cut -d= -f2)" +%s; }
days() { echo $(( ($(not_after "$1") - $(not_before "$1") + 43200) / 86400 )); }
cert_fail=0
ca_days=$(days "$COMANIP_CERTS/ca.crt")
svc_days=$(for c in "$COMANIP_CERTS"/*/service.crt; do days "$c"; done | sort -u | tr '\n' ' ')
beyond=$(for c in "$COMANIP_CERTS"/*/service.crt; do
    [ "$(not_after "$c")" -le "$(not_after "$COMANIP_CERTS/ca.crt")" ] || echo "$c"; done | wc -l)
echo "certificates: the CA valid $ca_days days, the services' ${svc_days}days; $beyond outlive the CA"
[ "$ca_days" = 3650 ] && [ "$svc_days" = "397 " ] && [ "$beyond" = 0 ] \
    || { echo "FAIL certificates: lifetimes are not the documented 3650 (CA) and 397 days (services)"; cert_fail=1; }
# A client certificate signed by the cell CA for SECONDS from now (openssl ca: x509 -days has whole days only),
# valid from a minute ago: NAME CN SECONDS -> $work/NAME/{ca.crt,service.crt,service.key}.
short_cert() {
    local dir="$work/$1" db="$work/ca-db"
    mkdir -p "$dir" "$db"
    [ -f "$db/serial" ] || { echo 1000 >"$db/serial"; : >"$db/index.txt"; }
    cat >"$db/ca.cnf" <<EOF
[ca]
default_ca = cell
[cell]
database = $db/index.txt
new_certs_dir = $db
serial = $db/serial
default_md = sha256
policy = any
unique_subject = no
[any]
organizationName = optional
commonName = supplied
[client]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyEncipherment
extendedKeyUsage = clientAuth
EOF
    openssl req -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -sha256 -subj "/O=comanip/CN=$2" \
        -keyout "$dir/service.key" -out "$dir/service.csr" 2>/dev/null
    openssl ca -batch -config "$db/ca.cnf" -extensions client -notext -cert "$COMANIP_CERTS/ca.crt" \
        -keyfile "$COMANIP_CERTS/ca.key" -in "$dir/service.csr" -out "$dir/service.crt" \
        -startdate "$(date -u -d "@$(( $(date +%s) - 60 ))" +%y%m%d%H%M%SZ)" \
        -enddate "$(date -u -d "@$(( $(date +%s) + $3 ))" +%y%m%d%H%M%SZ)" 2>/dev/null
    cp "$COMANIP_CERTS/ca.crt" "$dir/ca.crt"
    chmod 644 "$dir"/*
}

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
mode_mpc() { # 0 once a driver/status in MPC mode arrives within 3 s
    run_on "$net_cell" "$COMANIP_CERTS/recorder" echo driver/status -n 20 --timeout 3 >"$work/mode.json" 2>/dev/null || true
    grep '"mode":1[,}]' "$work/mode.json" >/dev/null
}
# Each fault after the first comes once the cell is back from the one before: the driver renders plans again
# (at most RECOVER_WAIT_S), then 2 s more, so the checks before a fault see the cell running and their windows do
# not overlap the next fault, however slowly docker commands run.
RECOVER_WAIT_S=30
settle() {
    local until=$(( $(date +%s) + RECOVER_WAIT_S ))
    until mode_mpc; do
        [ "$(date +%s)" -lt "$until" ] || { say "the driver renders no plan ${RECOVER_WAIT_S} s on; going on"; break; }
        sleep 0.5
    done
    sleep 2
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

settle
say "workstation network disconnected from the router"
event net_disconnect "$(now)"
docker network disconnect "$net_ws" "$(cid router)"
event net_disconnected "$(now)"
sleep 3
docker network connect --alias router "$net_ws" "$(cid router)"
event net_reconnect "$(now)"
say "workstation network reconnected"

settle
say "router killed"
docker kill "$(cid router)" >/dev/null
router_kill_at="$(finished "$(cid router)")"
event router_kill "$router_kill_at"
docker start "$(cid router)" >/dev/null
router_started=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid router)")" +%s.%N)
event router_started "$router_started"
say "router started again"

settle
# Every service is back by itself: its liveliness token answers.
alive="$(run_on "$net_cell" "$COMANIP_CERTS/recorder" services --expect sim,sensing,ergonomics,driver,recorder,intent,planner --wait 5 | tr '\n' ' ')" \
    || { say "not every service came back after the router restart: $alive"; exit 1; }
echo "router restart: alive $(awk -v k="$router_kill_at" -v n="$(now)" 'BEGIN { printf "%.1f", n - k }') s after the kill: $alive"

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

# A subscriber whose certificate (the cell CA's, CN dashboard) expires 25 s from now, while it is connected: the
# router closes its link at the expiry (close_link_on_expiration) and refuses it after. It reads the 100 Hz
# ergonomics/state, which every later fault up to the sim's restart leaves running; docker's log timestamps
# are when each line arrived.
say "a subscriber with a certificate expiring in 25 s"
short_cert expiring dashboard 25
expiry_at=$(not_after "$work/expiring/service.crt")
docker run -d --name "${project}_expiry" --network "$net_cell" -v "$work/expiring:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo ergonomics/state --timeout 45 >/dev/null

# The cell's own inputs die: sensing, then the driver, each started again 2 s later (docker's record of when the
# process exited and started is the event's time).
kill_restart() { # SERVICE: once the cell has settled
    settle
    say "$1 killed"
    docker kill "$(cid "$1")" >/dev/null
    event "$1_kill" "$(finished "$(cid "$1")")"
    sleep 2
    docker start "$(cid "$1")" >/dev/null
    event "$1_start" "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid "$1")")" +%s.%N)"
    say "$1 started again"
}
kill_restart sensing
kill_restart driver

# Delay and loss on the workstation link (the router's interface on the workstation network). This kernel has no
# sch_netem, so `tc netem delay/loss` is not available: a token bucket (tbf) below the link's traffic queues
# (delays) and then drops, and an iptables `statistic` rule drops a share of the packets at random, both ways.
settle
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
settle
say "sim restarted"
event sim_restart "$(now)"
dc restart -t 2 sim >/dev/null 2>&1
event sim_restarted "$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid sim)")" +%s.%N)"

# Seeded breakage plan-validity-2s, in the same stack: the planner's plans valid for 2 s and the driver accepting
# them (its envelope widened to 2 s), both recreated with those configs, the planner killed once the driver
# renders its plans: the planner-loss check must fail (the driver goes on rendering the last plan).
seed_edit() { # FILE OLD NEW: replaces the first OLD by NEW in FILE; fails when OLD is not there
    "$VENV/bin/python" -c 'import sys
p, old, new = sys.argv[1:4]
t = open(p).read()
assert old in t, f"{old!r} not in {p}"
open(p, "w").write(t.replace(old, new, 1))' "$@"
}
seeded_fail=0
if [ "${SEEDED:-1}" = 1 ]; then
    settle
    say "seeded breakage: plans valid for 2 s (planner and driver recreated)"
    seed_cfg="$work/seed-validity/config"
    mkdir -p "$seed_cfg"
    cp deploy/config/* "$seed_cfg/"
    seed_edit "$seed_cfg/planner.toml" "valid_for_s = 0.040" "valid_for_s = 2.0"
    seed_edit "$seed_cfg/driver.toml" "max_valid_for_s = 0.1" "max_valid_for_s = 2.0"
    printf 'services:\n  planner:\n    volumes:\n      - %s:/etc/comanip/config:ro\n  driver:\n    volumes:\n      - %s:/etc/comanip/config:ro\n' \
        "$seed_cfg" "$seed_cfg" >"$work/seed-validity/compose.yaml"
    seed_from=$(now)
    docker-compose -p "$project" -f deploy/compose.yaml -f "$work/seed-validity/compose.yaml" \
        up -d --no-deps planner driver >"$work/seed-up.log" 2>&1 || { cat "$work/seed-up.log" >&2; seeded_fail=1; }
    settle
    docker kill "$(cid planner)" >/dev/null
    seed_kill=$(finished "$(cid planner)")
    sleep 3
    docker start "$(cid planner)" >/dev/null
    seed_start=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "$(cid planner)")" +%s.%N)
    event seeded "{\"plan-validity-2s\": {\"what\": \"plans valid for 2 s (planner valid_for_s, driver plan.max_valid_for_s), the planner killed\", \"section\": \"planner-kill\", \"expect\": \"planner killed: the driver rendered the last plan\", \"from\": $seed_from, \"planner_kill\": $seed_kill, \"planner_start\": $seed_start}}"
    sleep 2
else
    settle
fi
event run_end "$(now)"

say "stopping the recorder"
dc stop -t 20 recorder >/dev/null 2>&1
mkdir -p "$work/rec"
docker cp "$(cid recorder):/recordings/." "$work/rec/"
mcap_file="$(ls "$work"/rec/*.mcap | head -n1)"
dc logs --no-color recorder 2>/dev/null | sed -n '/^.*recorded /,$p' | cut -c1-160 >&2 || true

# A recorder whose disk fills: the recorder's certificate (the stack's recorder is stopped, so its token is the
# only `recorder` one) on an 8 MiB tmpfs, with the cell still running. It must go unhealthy at once: its liveliness
# token goes, it publishes an error on recorder/status (which the router's ACL must let it put) and goes on
# counting what arrives as dropped, and it exits non-zero when stopped; what it wrote before the error is read
# back by `comanip mcap recover`. Observers with another service's certificate: recorder/status as any
# subscriber would see it, and the token's appearance and disappearance (`comanip services --watch`), each line
# timed by docker's log timestamps.
say "recorder on an 8 MiB tmpfs"
docker run -d --name "${project}_rec_status" --network "$net_cell" -v "$COMANIP_CERTS/sim:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo recorder/status --timeout 90 >/dev/null
docker run -d --name "${project}_rec_watch" --network "$net_cell" -v "$COMANIP_CERTS/sim:/certs:ro" \
    -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" services --watch >/dev/null
# (grep reads all its input: with -q it could end docker logs by SIGPIPE, which pipefail counts as failure.)
for _ in $(seq 1 20); do docker logs "${project}_rec_watch" 2>/dev/null | grep '"appeared"' >/dev/null && break; sleep 0.5; done
docker run -d --name "${project}_rec_small" --network "$net_cell" --tmpfs /recordings:size=8m \
    -v "$repo/deploy/config:/etc/comanip/config:ro" -v "$repo/deploy/zenoh:/etc/comanip/zenoh:ro" \
    -v "$COMANIP_CERTS/recorder:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
    -e COMANIP_ZENOH_CONFIG=/etc/comanip/zenoh/client.json5 \
    "$COMANIP_IMAGE" run recorder --config /etc/comanip/config/recorder.toml >/dev/null
rec_started=$(date -d "$(docker inspect -f '{{.State.StartedAt}}' "${project}_rec_small")" +%s.%N)
# Until its error status arrives (at most 90 s), then 3 s more: two more statuses in error, with their counters.
for _ in $(seq 1 180); do
    docker logs "${project}_rec_status" 2>/dev/null | grep '"state":1[,}]' >/dev/null && break
    sleep 0.5
done
sleep 3
rec_df=$(docker exec "${project}_rec_small" df -k /recordings | awk 'NR == 2 {printf "%d of %d KiB used", $3, $2}')
rec_file=$(docker exec "${project}_rec_small" ls /recordings | head -n1)
# docker cp does not read tmpfs mounts; the file as it is on the full disk.
docker exec "${project}_rec_small" cat "/recordings/$rec_file" >"$work/disk-full.mcap"
docker stop -t 5 "${project}_rec_small" >/dev/null 2>&1 || true
rec_exit=$(docker inspect -f '{{.State.ExitCode}}' "${project}_rec_small")
docker logs "${project}_rec_small" 2>&1 | cut -c1-200 | tail -25 >&2
docker stop -t 1 "${project}_rec_status" "${project}_rec_watch" >/dev/null 2>&1 || true
docker logs -t "${project}_rec_status" >"$work/rec_status.log" 2>/dev/null
docker logs -t "${project}_rec_watch" >"$work/rec_watch.log" 2>/dev/null
docker rm -f "${project}_rec_small" "${project}_rec_status" "${project}_rec_watch" >/dev/null 2>&1 || true
"$COMANIP_BIN" mcap recover "$work/disk-full.mcap" -o "$work/disk-full.recovered.mcap" --json \
    >"$work/recover.json" 2>"$work/recover.err" || { cat "$work/recover.err" >&2; echo '{"read": {"messages": -1, "complete": false, "stopped": "recover failed"}}' >"$work/recover.json"; }
event disk_full "{\"tmpfs\": \"8 MiB\", \"started\": $rec_started, \"exit_code\": $rec_exit, \"df\": \"$rec_df\", \"status_log\": \"$work/rec_status.log\", \"watch_log\": \"$work/rec_watch.log\", \"recovered\": \"$work/disk-full.recovered.mcap\", \"recover_report\": \"$work/recover.json\"}"

# The expiring certificate's subscriber has run out its time by now.
docker wait "${project}_expiry" >/dev/null 2>&1 || true
docker logs -t "${project}_expiry" >"$work/expiry.log" 2>/dev/null
docker rm -f "${project}_expiry" >/dev/null 2>&1 || true
event cert_expiry "{\"not_after\": $expiry_at, \"log\": \"$work/expiry.log\", \"until\": $(now)}"

{ echo "{"; cat "$work/events.part"; echo "\"script\": \"tests/deploy/faults.sh\" }"; } >"$events"
# The recording is checked while the seeded breakages below run (they need no part of the stack).
say "checking $(basename "$mcap_file") ($(du -h "$mcap_file" | cut -f1)) in the background"
"$VENV/bin/python" tests/deploy/check_run.py "$mcap_file" "$events" >"$work/check.out" 2>&1 &
check_pid=$!
# The services' last lines, for a failure found after the stack is gone; then the stack goes at once (nothing
# in it needs a graceful stop any more), while the breakages below run.
teardown() {
    local c s
    for c in $(docker ps -aq --filter "label=com.docker.compose.project=$project"); do
        s=$(docker inspect -f '{{index .Config.Labels "com.docker.compose.service"}}' "$c")
        docker logs --tail 15 "$c" >"$work/log.$s" 2>&1 || true
    done
    [ "${KEEP:-0}" = 1 ] && return 0
    docker ps -aq --filter "label=com.docker.compose.project=$project" | xargs -r docker rm -f >/dev/null 2>&1 || true
    dc down -v --remove-orphans -t 1 >/dev/null 2>&1 || true
}
teardown &
teardown_pid=$!

# Seeded breakages on routers of their own (each on a network of its own, the deployment's router.json5 with one
# measure removed), whose named check must fail, so the checks above are shown able to fail:
#   permissive-acl     default_permission "allow": the stolen certificate's robot commands arrive
#   rogue-admitted     the ergonomics certificate in the driver's policy: the same
#   no-expiry-close    close_link_on_expiration false: a subscriber keeps its link after its certificate expired
seed_router() { # NAME OLD NEW: a router with the edit on network ${project}_seed_NAME
    local net="${project}_seed_$1" dir="$work/seed-$1"
    mkdir -p "$dir/zenoh"
    cp deploy/zenoh/*.json5 "$dir/zenoh/"
    seed_edit "$dir/zenoh/router.json5" "$2" "$3"
    docker network create --internal "$net" >/dev/null
    docker run -d --name "${net}_router" --network "$net" --network-alias router \
        -v "$dir/zenoh:/etc/comanip/zenoh:ro" -v "$COMANIP_CERTS/router:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
        "$COMANIP_IMAGE" --zenoh-config /etc/comanip/zenoh/router.json5 router >/dev/null
    for _ in $(seq 1 20); do
        docker run --rm --network "$net" -v "$COMANIP_CERTS/operator:/certs:ro" -e COMANIP_CELL="$COMANIP_CELL" \
            "$COMANIP_IMAGE" services --expect router --wait 1 >/dev/null 2>&1 && break
    done
}
seed_down() { # NAME
    local net="${project}_seed_$1"
    docker ps -aq --filter "name=${net}_" | xargs -r docker rm -f >/dev/null 2>&1 || true
    docker network rm "$net" >/dev/null 2>&1 || true
}
# A subscriber with a certificate expiring in 20 s and a permitted publisher, against the router without
# close_link_on_expiration (in the background: it waits for the expiry while the ACL breakages run).
expiry_seed() {
    local net="${project}_seed_no-expiry-close"
    seed_router no-expiry-close "close_link_on_expiration: true" "close_link_on_expiration: false"
    short_cert expiring-seed dashboard 20
    local until_at
    docker run -d --name "${net}_sub" --network "$net" -v "$work/expiring-seed:/certs:ro" \
        -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" echo robot/command --timeout 35 >/dev/null
    docker run -d --name "${net}_pub" --network "$net" -v "$COMANIP_CERTS/driver:/certs:ro" \
        -e COMANIP_CELL="$COMANIP_CELL" "$COMANIP_IMAGE" pub robot/command "$control_cmd" --rate 50 -n 2000 \
        --name control >/dev/null
    docker wait "${net}_sub" >/dev/null 2>&1 || true
    until_at=$(now)
    docker logs -t "${net}_sub" >"$work/expiry-seed.log" 2>/dev/null
    seed_down no-expiry-close
    echo "{\"seeded\": {\"no-expiry-close\": {\"what\": \"close_link_on_expiration false on the router\", \"section\": \"cert-expiry\", \"expect\": \"messages received more than\", \"not_after\": $(not_after "$work/expiring-seed/service.crt"), \"log\": \"$work/expiry-seed.log\", \"until\": $until_at}}}" \
        >"$work/seed-expiry.json"
}
# The stolen-certificate rogue (connected to the router before it puts) and the permitted control, counted by
# a subscriber with the sim's certificate.
acl_seed() { # NAME OLD NEW
    local name="$1" net="${project}_seed_$1"
    seed_router "$@"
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
    seed_down "$name"
    echo "seeded $name: the stolen-certificate rogue connected to ${routers:-0} router(s) and put ${put:-0}; received $got rogue and $control of ${control_put:-0} control robot commands"
    if [ "${routers:-0}" -ge 1 ] && [ "$got" -gt 0 ]; then
        echo "seeded $name: check \"rogue: rogue messages were received\" fails, as it must"
    else
        echo "FAIL seeded $name: the rogue check did not fail with the breakage seeded"; seeded_fail=1
    fi
    [ "$control" -gt 0 ] || { echo "FAIL seeded $name: the positive control was not received"; seeded_fail=1; }
}
if [ "${SEEDED:-1}" = 1 ]; then
    say "seeded breakage: a router without close_link_on_expiration (in the background)"
    expiry_seed >"$work/expiry-seed.out" 2>&1 &
    expiry_pid=$!
    say "seeded breakage: a permissive ACL"
    acl_seed permissive-acl 'default_permission: "deny"' 'default_permission: "allow"'
    say "seeded breakage: a rogue admitted (the ergonomics certificate in the driver's policy)"
    acl_seed rogue-admitted '{ id: "driver", rules: ["alive-driver", "put-driver"], subjects: ["driver"] }' \
        '{ id: "driver", rules: ["alive-driver", "put-driver"], subjects: ["driver", "ergonomics"] }'
    wait "$expiry_pid" || { cat "$work/expiry-seed.out" >&2; seeded_fail=1; }
    if [ -f "$work/seed-expiry.json" ]; then
        "$VENV/bin/python" tests/deploy/check_run.py - "$work/seed-expiry.json" seeded || seeded_fail=1
    else
        echo "FAIL seeded no-expiry-close: the breakage did not run"; seeded_fail=1
    fi
fi

rc=0
wait "$teardown_pid" || true
wait "$check_pid" || rc=1
cat "$work/check.out"
[ "$rogue_fail" = 0 ] || rc=1
[ "$cert_fail" = 0 ] || rc=1
[ "$seeded_fail" = 0 ] || rc=1
say "done, wall time $(( $(date +%s) - started_at )) s"
exit "$rc"
