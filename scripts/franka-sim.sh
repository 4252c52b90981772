#!/usr/bin/env bash
# franka-sim (a MuJoCo server that speaks the Franka Control Interface, FCI v10) for comanip's Franka backend,
# offline, reached over loopback only.
#
#   scripts/franka-sim.sh install          # franka-sim in a private virtualenv, and the offline FR3 MJCF
#   scripts/franka-sim.sh start [PORT]     # starts the server in the background (default port 1337), waits
#                                          # until it serves the FCI, prints its pid and log file
#   scripts/franka-sim.sh stop [PORT]      # stops the server started on PORT
#   scripts/franka-sim.sh status [PORT]    # exit 0 when a server on PORT answers the FCI handshake
#
# `start` installs first where anything is missing. The server runs with --enforce-motion-limits (a command
# beyond the FCI's joint position/velocity/acceleration/jerk limits aborts the motion with a reflex, as on the
# robot) and --enforce-comm-constraints (20 consecutive lost command cycles abort the motion with
# communication_constraints_violation), without the gripper server.
#
# franka-sim listens on every interface (its --bind works only with --mobile-duo): connect over 127.0.0.1 only,
# and on a machine with other interfaces firewall the port (or run it in a network namespace).
#
# Environment: FRANKA_SIM_HOME (default target/franka-sim: the virtualenv, the MJCF, pid and log files),
# FRANKA_SIM_VERSION (default 1.1.7), PYTHON (default python3), FRANKA_SIM_NICE (a nice value for the server, e.g.
# -10; below 0 needs root or CAP_SYS_NICE), FRANKA_SIM_PRIORITY (a SCHED_FIFO priority for it). On a busy machine give
# it a nice value rather than SCHED_FIFO: its Python threads use about one core with a 1 kHz client, and under
# SCHED_FIFO that exhausts the kernel's real-time budget on that core (sched_rt_runtime_us, 95 %), which then
# stops every real-time thread there, the client's FCI thread included, for tens of milliseconds.
set -euo pipefail
cd "$(dirname "$0")/.."
HOME_DIR="${FRANKA_SIM_HOME:-${CARGO_TARGET_DIR:-$PWD/target}/franka-sim}"
VERSION="${FRANKA_SIM_VERSION:-1.1.7}"
PYTHON="${PYTHON:-python3}"
VENV="$HOME_DIR/venv"
MJCF="$HOME_DIR/fr3-offline.xml"

die() { echo "franka-sim.sh: $*" >&2; exit 1; }

install() {
    mkdir -p "$HOME_DIR"
    if [ ! -x "$VENV/bin/run-franka-sim-server" ] || ! "$VENV/bin/pip" show -q "franka-sim" 2>/dev/null \
        || [ "$("$VENV/bin/pip" show franka-sim 2>/dev/null | sed -n 's/^Version: //p')" != "$VERSION" ]; then
        echo "franka-sim.sh: installing franka-sim $VERSION into $VENV" >&2
        if [ ! -x "$VENV/bin/python" ]; then
            "$PYTHON" -m venv "$VENV" 2>/dev/null \
                || { "$PYTHON" -m pip install -q virtualenv && "$PYTHON" -m virtualenv -q "$VENV"; } \
                || die "cannot create a virtualenv with $PYTHON (install python3-venv)"
        fi
        "$VENV/bin/pip" install -q --disable-pip-version-check "franka-sim==$VERSION" \
            || die "pip could not install franka-sim==$VERSION"
    fi
    if [ ! -s "$MJCF" ] || [ "$MJCF" -ot "$0" ]; then
        build_mjcf
    fi
}

# The offline FR3 model: franka-sim's bundled models/fr3.urdf without its mesh <visual>/<collision> elements
# (MuJoCo then compiles the inertials the URDF gives), with joint armature, damping and friction loss as the
# real arm's drives have them. Without them the model's light distal links run away under the position servo
# (joint 7 reached 58 rad/s and the motion aborted with a reflex).
build_mjcf() {
    echo "franka-sim.sh: building the offline FR3 MJCF $MJCF" >&2
    "$VENV/bin/python" - "$MJCF" <<'EOF'
import os, sys, tempfile, xml.etree.ElementTree as ET
import importlib.resources as resources
import mujoco

out = sys.argv[1]
urdf = resources.files("franka_sim") / "models" / "fr3.urdf"
tree = ET.parse(str(urdf))
root = tree.getroot()
for link in root.iter("link"):
    for tag in ("visual", "collision"):
        for child in link.findall(tag):
            link.remove(child)
# MuJoCo keeps fixed-joint child bodies apart instead of fusing them, so the FR3's flange (link8) stays a body.
mj = ET.SubElement(root, "mujoco")
ET.SubElement(mj, "compiler", {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "true"})
with tempfile.TemporaryDirectory() as tmp:
    stripped = os.path.join(tmp, "fr3.urdf")
    tree.write(stripped)
    spec = mujoco.MjSpec.from_file(stripped)
    arm = 0
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            joint.armature = 0.1
            joint.damping = 1.0
            joint.frictionloss = 0.1
            arm += 1
    if arm != 7:
        sys.exit(f"expected 7 arm joints in {urdf}, found {arm}")
    spec.compile()
    xml = spec.to_xml()
tmp_out = out + ".tmp"
with open(tmp_out, "w") as f:
    f.write(xml)
os.replace(tmp_out, out)
EOF
}

port_of() { echo "${1:-1337}"; }

status() {
    local port; port="$(port_of "${1:-}")"
    [ -x "$VENV/bin/franka-sim-check" ] || return 1
    "$VENV/bin/franka-sim-check" --host 127.0.0.1 --port "$port" --timeout "${2:-2}" >/dev/null 2>&1
}

start() {
    local port; port="$(port_of "${1:-}")"
    install
    local pidfile="$HOME_DIR/server-$port.pid" log="$HOME_DIR/server-$port.log"
    if [ -s "$pidfile" ] && kill -0 "$(cat "$pidfile")" 2>/dev/null; then
        die "a server started by this script already runs on port $port (pid $(cat "$pidfile")); stop it first"
    fi
    : >"$log"
    # Its own session, so a Ctrl+C meant for the caller does not stop it; `stop` ends it by its pid.
    local prio=()
    if [ -n "${FRANKA_SIM_PRIORITY:-}" ]; then
        chrt -f "$FRANKA_SIM_PRIORITY" true 2>/dev/null \
            || die "FRANKA_SIM_PRIORITY=$FRANKA_SIM_PRIORITY: cannot use SCHED_FIFO here (root or CAP_SYS_NICE needed)"
        prio=(chrt -f "$FRANKA_SIM_PRIORITY")
    fi
    if [ -n "${FRANKA_SIM_NICE:-}" ]; then
        nice -n "$FRANKA_SIM_NICE" true 2>/dev/null || die "FRANKA_SIM_NICE=$FRANKA_SIM_NICE: not allowed here"
        prio=(nice -n "$FRANKA_SIM_NICE" "${prio[@]}")
    fi
    FR3_MJCF="$MJCF" PYTHONUNBUFFERED=1 setsid "${prio[@]}" "$VENV/bin/run-franka-sim-server" --port "$port" --no-gripper \
        --enforce-motion-limits --enforce-comm-constraints >>"$log" 2>&1 </dev/null &
    echo $! >"$pidfile"
    if ! status "$port" 60; then
        echo "franka-sim.sh: the server did not come up on 127.0.0.1:$port; its log:" >&2
        tail -n 30 "$log" >&2 || true
        stop "$port"
        exit 1
    fi
    echo "franka-sim on 127.0.0.1:$port, pid $(cat "$pidfile"), log $log"
}

stop() {
    local port; port="$(port_of "${1:-}")"
    local pidfile="$HOME_DIR/server-$port.pid"
    [ -s "$pidfile" ] || { echo "franka-sim.sh: no server started on port $port" >&2; return 0; }
    local pid; pid="$(cat "$pidfile")"
    if kill -0 "$pid" 2>/dev/null; then
        kill -INT "$pid" 2>/dev/null || true
        for _ in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        if kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid" 2>/dev/null || true; fi
    fi
    rm -f "$pidfile"
}

case "${1:-}" in
    install) install ;;
    start) start "${2:-}" ;;
    stop) stop "${2:-}" ;;
    status) status "${2:-}" ;;
    *) die "usage: $0 install | start [PORT] | stop [PORT] | status [PORT]" ;;
esac
