#!/usr/bin/env bash
# The cell PC's real-time process: the Franka backend, sensing and the driver in one process (one zenoh session,
# no network hop between the robot state, the wrench and the command), under SCHED_FIFO 80, on this terminal:
# type `recover` and Enter here to clear a reflex once its cause is gone. Usage:
#   deploy/cell-pc/run.sh [--zenoh-config FILE] [extra comanip flags]
# Needs a PREEMPT_RT kernel (realtime = "enforce" refuses to start without one) and root or CAP_SYS_NICE.
set -euo pipefail
cd "$(dirname "$0")/../.."
here=deploy/cell-pc
bin="${COMANIP_BIN:-target/release/comanip}"
[ -x "$bin" ] || { echo "run.sh: $bin is missing: cargo build --release -p comanip" >&2; exit 1; }
if [ "$(cat /sys/kernel/realtime 2>/dev/null || echo 0)" != 1 ]; then
    echo "run.sh: this kernel is not PREEMPT_RT (/sys/kernel/realtime); the FCI loop will miss cycles" >&2
fi
exec chrt -f 80 "$bin" "$@" run robot sensing driver \
    --config "robot=$here/robot.toml" --config "sensing=$here/sensing.toml" --config "driver=$here/driver.toml"
