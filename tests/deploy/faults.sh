#!/usr/bin/env bash
# Fault tests of the deployed cell: builds the image from the host's release binary (deploy/build.sh, the
# local Debian base first when missing), makes fresh certificates, starts deploy/compose.yaml with the sim
# running peg-in-hole (then on, up to 240 s), and while it runs (sim time at the earliest; docker commands take
# seconds under load, so later faults drift later):
#   20 s   the scenario has run end to end across both networks (intent and planner on `workstation`)
#   22 s   planner container killed, started again 2 s later
#   34 s   the router cut off the workstation network (`docker network disconnect`) for 3 s
#   48 s   router killed and started again
#   64 s   rogue containers publish robot commands and plans: without a certificate, with a self-signed one
#          claiming to be the driver, and with the ergonomics service's real certificate
#   then   control: the driver's and the planner's certificates publish the same marked messages (they must
#          arrive, so the counting would see leaks)
# then stops the recorder and checks its MCAP with tests/deploy/check_run.py (Python mcap readers), which prints
# every figure. Exit status 1 when a check fails. Run by scripts/test.sh after the cargo tests.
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
for _ in $(seq 1 120); do
    healthy=0
    for s in "${services[@]}"; do
        [ "$(docker inspect -f '{{.State.Health.Status}}' "$(dc ps -q "$s")" 2>/dev/null)" = healthy ] && healthy=$((healthy + 1))
    done
    [ "$healthy" -eq ${#services[@]} ] && break
    sleep 1
done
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
rogue() { # NAME NETWORK CERTS STREAM JSON [extra args]: 2 s at 200 Hz; prints the put count
    local name="$1" net="$2" certs="$3" stream="$4" msg="$5"
    shift 5
    docker run --rm --network "$net" -v "$certs:/certs:ro" -v "$work/rogue.json5:/rogue.json5:ro" \
        -e COMANIP_CELL="$COMANIP_CELL" -e COMANIP_ZENOH_CONFIG=/rogue.json5 "$COMANIP_IMAGE" "$@" \
        pub "$stream" "$msg" --rate 200 -n 400 --wait 1 --name rogue 2>&1 \
        | sed -n 's/.*comanip pub: \([0-9]*\) messages put.*/\1/p' >"$work/put.$name" &
}
with_cert=(--cfg 'transport/link/tls/enable_mtls:true'
           --cfg 'transport/link/tls/connect_certificate:"/certs/service.crt"'
           --cfg 'transport/link/tls/connect_private_key:"/certs/service.key"')
rogue nocert-cmd "$net_cell" "$work/nocert" robot/command "$rogue_cmd"
rogue nocert-plan "$net_ws" "$work/nocert" planner/plan "$rogue_plan"
rogue forged-cmd "$net_cell" "$work/forged" robot/command "$rogue_cmd" "${with_cert[@]}"
rogue forged-plan "$net_ws" "$work/forged" planner/plan "$rogue_plan" "${with_cert[@]}"
rogue stolen-cmd "$net_cell" "$COMANIP_CERTS/ergonomics" robot/command "$rogue_cmd" "${with_cert[@]}"
rogue stolen-plan "$net_ws" "$COMANIP_CERTS/ergonomics" planner/plan "$rogue_plan" "${with_cert[@]}"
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

say "stopping the recorder"
dc stop -t 20 recorder >/dev/null 2>&1
mkdir -p "$work/rec"
docker cp "$(cid recorder):/recordings/." "$work/rec/"
mcap_file="$(ls "$work"/rec/*.mcap | head -n1)"
dc logs --no-color recorder 2>/dev/null | grep -i 'received\|written\|dropped' | tail -3 >&2 || true
{ echo "{"; cat "$work/events.part"; echo "\"script\": \"tests/deploy/faults.sh\" }"; } >"$events"

say "checking $(basename "$mcap_file") ($(du -h "$mcap_file" | cut -f1))"
rc=0
"$VENV/bin/python" tests/deploy/check_run.py "$mcap_file" "$events" || rc=1
[ "$rogue_fail" = 0 ] || rc=1
say "done, wall time $(( $(date +%s) - started_at )) s"
exit "$rc"
