#!/usr/bin/env python3
"""Reads the recorder's MCAP from a fault-test run of the compose stack and checks what the cell did.

Independent of comanip's Rust code: Python's `mcap` reads the file, `mcap-ros2-support` decodes messages with
the ros2msg schemas stored in it, and the few headers read in bulk are parsed here from the CDR bytes. The
fault times come from tests/deploy/faults.sh (wall clock, ns since the epoch, as the recorder's log_time).

    python3 tests/deploy/check_run.py RUN.mcap EVENTS.json

Prints one line per figure and one `FAIL ...` line per failed check; exit status 1 when any check failed.
"""
import json
import math
import struct
import sys
import tomllib
from pathlib import Path
from bisect import bisect_left, bisect_right

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

# Driver modes (comanip_msgs/msg/DriverStatus).
MPC, FALLBACK = 1, 2
# Fallback must come within this long of the planner's loss, s (issue 8).
FALLBACK_LIMIT_S = 0.050
# ISO/TS 15066 transient contact limit for the hand, N: neither the contact nor the person's force may pass it.
FORCE_LIMIT_N = 140.0
# Missing stamps of the 1 kHz sim/clock longer than this are a gap in the log, s. (Stamps, not arrival times:
# on a loaded machine the real-time sim and the transport stall for seconds and then catch up; that delays
# messages but loses none. Lost messages are what a gap is; the express 1 kHz streams also drop up to ~0.1 s
# under congestion, which is counted and printed separately.)
GAP_S = 0.250
# The marker the rogue publishers put in header.frame_id.
ROGUE = "rogue-test"
# The positive control's marker (a permitted publisher, after the scenario).
CONTROL = "permitted-test"

failures = []


def check(ok, what):
    """Records a failed check; returns ok."""
    if not ok:
        failures.append(what)
        print(f"FAIL {what}")
    return ok


def cdr_header(data):
    """(stamp s, frame_id) of a CDR payload starting with std_msgs/Header (after the 4-byte encapsulation)."""
    sec, nsec, n = struct.unpack_from("<iII", data, 4)
    frame = data[16:16 + n - 1].decode("utf-8", "replace") if n > 0 else ""
    return sec + nsec * 1e-9, frame


def load(path):
    """Per topic suffix: log times (s) and raw payloads; decoded messages for the topics read in full."""
    decoded_topics = {"driver/status", "sim/truth", "planner/plan"}
    raw, dec = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        factory = DecoderFactory()
        decoders = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            # /comanip/<cell>/<stream>: the stream's name, e.g. driver/status.
            topic = "/".join(channel.topic.strip("/").split("/")[2:])
            raw.setdefault(topic, []).append((message.log_time * 1e-9, message.publish_time * 1e-9, message.data))
            if topic in decoded_topics or (topic == "intent/belief" and len(raw[topic]) % 10 == 1):
                d = decoders.get(schema.id)
                if d is None:
                    d = decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                dec.setdefault(topic, []).append((message.log_time * 1e-9, d(message.data)))
    return raw, dec


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def norm3(v):
    return math.sqrt(v.x * v.x + v.y * v.y + v.z * v.z)


class Clock:
    """Sim time at a wall time, from the recorder's sim/clock messages (log time -> stamp)."""

    def __init__(self, clock_msgs):
        self.wall = [m[0] for m in clock_msgs]
        self.sim = [m[1] for m in clock_msgs]

    def sim_at(self, wall):
        i = bisect_right(self.wall, wall) - 1
        if i < 0:
            return self.sim[0]
        # Before the clock message received last before `wall`, plus the wall time since (real time).
        return self.sim[i] + (wall - self.wall[i])


def peg_in_hole(dec):
    """The scenario end to end: the belief reaches the true goal (sim/truth) after each change of goal."""
    truth = [(stamp(m), m.goal) for _, m in dec["sim/truth"]]
    beliefs = [(stamp(m), list(m.modes), list(m.probabilities)) for _, m in dec.get("intent/belief", [])]
    check(len(beliefs) > 100, f"peg-in-hole: {len(beliefs)} beliefs decoded")
    if not beliefs:
        return
    t_truth = [t for t, _ in truth]
    # The scenario's own length (the sim goes on past it with the person at the last goal).
    scenario_file = Path(__file__).resolve().parents[2] / "sim" / "scenarios" / "peg-in-hole.toml"
    with open(scenario_file, "rb") as f:
        scenario_end = float(tomllib.load(f)["duration_s"])
    segments = []
    for t, goal in truth:
        if t > scenario_end:
            break
        if not segments or segments[-1][0] != goal:
            segments.append([goal, t, t])
        segments[-1][2] = t
    for goal, start, end in segments:
        reached = None
        last = None
        held = total = 0
        for t, modes, p in beliefs:
            if start <= t <= end and goal in modes:
                last = p[modes.index(goal)]
                if reached is None and last >= 0.9:
                    reached = t - start
                if reached is not None:
                    total += 1
                    held += last >= 0.9
        share = held / max(total, 1)
        print(f"peg-in-hole: goal {goal:6} {start:6.2f}-{end:6.2f} s: belief >= 0.9 after "
              f"{'never' if reached is None else f'{reached:.2f} s'}, then >= 0.9 {share * 100:.0f} % of the time, "
              f"at the end {last if last is not None else float('nan'):.3f}")
        # What the issue asks: the belief reaches the true goal (within 3 s of the person heading for it, as
        # in the cell's end-to-end test), and holds it for most of the segment.
        check(reached is not None and reached <= 3.0,
              f"peg-in-hole: belief in {goal} reached 0.9 after {reached} s (limit 3 s)")
        check(share >= 0.5, f"peg-in-hole: belief in {goal} >= 0.9 only {share * 100:.0f} % of the time after reaching it")
    final_goal = segments[-1][0]
    check(segments[-1][0] != segments[0][0], f"peg-in-hole: the person never changed goal ({segments})")
    # The insertion's last second, up to 0.1 s before the scenario's end. Reported, not required: where the
    # tool dwells at the right hole's approach the fitted right model (taught at 600 Ns/m) predicts a few N while
    # the person, against the planner's higher damping, pushes 30 N, and the belief can flip to the far model
    # (issue 6, open); the shares above are what the stack must show.
    end_beliefs = [p[m.index(final_goal)] for t, m, p in beliefs if scenario_end - 1.1 <= t <= scenario_end - 0.1]
    above = sum(1 for b in end_beliefs if b >= 0.9) / max(len(end_beliefs), 1)
    print(f"peg-in-hole: P({final_goal}) >= 0.9 in {above * 100:.0f} % of the last scenario second, "
          f"{end_beliefs[-1] if end_beliefs else float('nan'):.3f} at {scenario_end - 0.1:.1f} s")
    i = bisect_left(t_truth, scenario_end)
    if i < len(truth):
        m = dec["sim/truth"][i][1]
        print(f"peg-in-hole: at {scenario_end} s the true goal is {m.goal}, in contact {m.in_contact}, "
              f"penetration {m.penetration * 1e3:.1f} mm")


def max_force(dec, t0, t1):
    """Largest contact and person force (sim/truth) with stamps in [t0, t1], N."""
    worst_c = worst_h = 0.0
    for _, m in dec["sim/truth"]:
        t = stamp(m)
        if t0 <= t <= t1:
            worst_c = max(worst_c, norm3(m.contact_force.force))
            worst_h = max(worst_h, norm3(m.human_force.force))
    return worst_c, worst_h


def plan_loss(name, dec, raw, clock, lost_wall, back_wall, cut_by=None):
    """A fault that cuts the planner off the driver at `lost_wall` and restores it at `back_wall` (wall s).

    With `cut_by` (a `docker network disconnect` began at `lost_wall` and returned at `cut_by`, so the cut's
    moment is not known) the fault's time is the stamp of the last plan the recorder received before `cut_by`:
    the figure is then an upper bound of the time from the cut to the fallback."""
    statuses = [(lt, stamp(m), m.mode) for lt, m in dec["driver/status"]]
    plans = [(lt, pt) for lt, pt, _ in raw.get("planner/plan", [])]
    if cut_by is not None:
        lost_sim = max((pt for lt, pt in plans if lt <= cut_by), default=clock.sim_at(lost_wall))
    else:
        lost_sim = clock.sim_at(lost_wall)
    back_sim = clock.sim_at(back_wall)
    mpc_before = sum(1 for lt, t, mode in statuses if lost_sim - 2.0 <= t < lost_sim and mode == MPC)
    check(mpc_before > 0, f"{name}: the driver was not on MPC plans in the 2 s before the fault")
    last_plan = max((pt for lt, pt in plans if pt <= lost_sim + 1e-9), default=None)
    first_fb = next((t for lt, t, mode in statuses if t >= lost_sim and mode == FALLBACK), None)
    # Off MPC: fallback, or hold (stricter: a stale wrench on a loaded machine) or stopped (a stale state).
    first_off = next((t for lt, t, mode in statuses if t >= lost_sim and mode != MPC), None)
    back_mpc = next(((lt, t) for lt, t, mode in statuses if lt >= back_wall and mode == MPC), None)
    if not check(first_fb is not None, f"{name}: the driver never reported fallback"):
        return
    fb_ms = (first_fb - lost_sim) * 1e3
    off_ms = (first_off - lost_sim) * 1e3
    since_plan_ms = (first_fb - last_plan) * 1e3 if last_plan is not None else float("nan")
    end = back_mpc[1] + 1.0 if back_mpc else back_sim + 5.0
    worst_c, worst_h = max_force(dec, lost_sim, end)
    # Modes between the fault and the return to MPC: fallback (or hold) only, never a stale plan.
    modes = sorted({mode for lt, t, mode in statuses if first_fb <= t < min(back_sim, back_mpc[1] if back_mpc else end)})
    print(f"{name}: off MPC {off_ms:.1f} ms and in fallback {fb_ms:.1f} ms after the fault (sim clock {lost_sim:.3f} s), "
          f"{since_plan_ms:.1f} ms after the last plan's stamp; max contact force {worst_c:.1f} N, "
          f"person {worst_h:.1f} N until 1 s after recovery (limit {FORCE_LIMIT_N:.0f} N); "
          f"MPC again {(back_mpc[0] - back_wall) if back_mpc else float('nan'):.2f} s after the restore; "
          f"modes meanwhile {modes}")
    check(off_ms <= FALLBACK_LIMIT_S * 1e3, f"{name}: off MPC {off_ms:.1f} ms after the fault (limit 50 ms)")
    check(MPC not in modes, f"{name}: MPC mode reported while the planner was cut off ({modes})")
    check(worst_c < FORCE_LIMIT_N and worst_h < FORCE_LIMIT_N,
          f"{name}: force {worst_c:.1f} N contact / {worst_h:.1f} N person (limit {FORCE_LIMIT_N} N)")
    check(back_mpc is not None, f"{name}: the driver did not return to MPC after the restore")


def gaps(times, t0, t1):
    """Pauses longer than 100 ms between successive log times within [t0, t1]: (start, length) in s."""
    ts = [t for t in times if t0 <= t <= t1]
    return [(a, b - a) for a, b in zip(ts, ts[1:]) if b - a > 0.100]


def router_restart(raw, dec, ev):
    """The router killed and started again: every stream resumes, the log's only gap is the outage."""
    kill, started = ev["router_kill"], ev["router_started"]
    sim_start, sim_end = ev["sim_running"], ev["scenario_end"]
    # Gaps in the sim's stamps (sim time, real time in this run), placed on the wall clock by the log time of
    # the message before each gap.
    clock_msgs = raw["sim/clock"]
    g = []
    for (lt0, st0, _), (lt1, st1, _) in zip(clock_msgs, clock_msgs[1:]):
        if st1 - st0 > GAP_S and sim_start <= lt0 <= sim_end:
            g.append((lt0, st1 - st0))
    stalls = gaps([lt for lt, _, _ in clock_msgs], sim_start, sim_end)
    print(f"router restart: sim/clock arrival stalls > 100 ms (delayed, not lost) over the run: {len(stalls)}, "
          f"longest {max((x[1] for x in stalls), default=0) * 1e3:.0f} ms")
    outage = [x for x in g if x[0] <= started + 10.0 and x[0] + x[1] >= kill]
    small = []
    for (lt0, st0, _), (lt1, st1, _) in zip(clock_msgs, clock_msgs[1:]):
        if 0.0015 < st1 - st0 <= GAP_S and sim_start <= lt0 <= sim_end:
            small.append(st1 - st0)
    print(f"router restart: shorter losses in sim/clock over the run: {len(small)}, "
          f"{sum(small) * 1e3:.0f} ms of stamps in all, longest {max(small, default=0) * 1e3:.0f} ms")
    others = [x for x in g if x not in outage]
    check(len(outage) == 1, f"router restart: {len(outage)} gaps around the outage in sim/clock ({g})")
    if outage:
        start, length = outage[0]
        resumed = start + length
        print(f"router restart: router down {started - kill:.2f} s (kill to container start); log gap "
              f"{length:.2f} s in sim/clock from {start - kill:+.3f} s to {resumed - kill:+.3f} s after the kill, "
              f"i.e. {resumed - started:.2f} s after the router started")
        check(start >= kill - 0.05, f"router restart: the gap began {kill - start:.3f} s before the kill")
        check(resumed - started <= 5.0, f"router restart: logging resumed {resumed - started:.2f} s after the "
              f"router started (allowed 5 s)")
    print(f"router restart: other gaps > {GAP_S * 1e3:.0f} ms in sim/clock stamps over the run: {len(others)} "
          f"{[(round(a - kill, 3), round(b, 3)) for a, b in others]} (s after the kill, length s)")
    check(not others, f"router restart: gaps outside the outage {others}")
    # Every stream resumed by itself.
    for topic in ["ft/raw", "robot/state", "sensing/wrench", "intent/belief", "ergonomics/state", "planner/plan",
                  "driver/status", "robot/command", "sim/truth", "sim/clock", "sensing/status"]:
        after = [lt for lt, _, _ in raw.get(topic, []) if started < lt <= sim_end]
        first = (after[0] - started) if after else None
        check(first is not None, f"router restart: nothing on {topic} after the router came back")
        if first is not None:
            print(f"router restart: {topic:17} back {first:.2f} s after the router started, "
                  f"{len(after)} messages until the scenario end")
    statuses = [(lt, m.mode) for lt, m in dec["driver/status"]]
    back = next((lt for lt, mode in statuses if lt > started and mode == MPC), None)
    check(back is not None, "router restart: the driver never returned to MPC")
    if back is not None:
        print(f"router restart: driver on MPC again {back - started:.2f} s after the router started")


def rogues(raw, dec, ev):
    """Publications of the rogue containers (marker `rogue`) never reach a subscriber; the control's do."""
    counts = {}
    for topic in ["robot/command", "planner/plan"]:
        frames = [cdr_header(d)[1] for _, _, d in raw.get(topic, [])]
        counts[topic] = (frames.count(ROGUE), frames.count(CONTROL))
    for topic, (rogue, control) in counts.items():
        print(f"rogue: {topic}: the recorder received {rogue} rogue messages and {control} of "
              f"{ev['control_put'][topic]} control messages")
        check(rogue == 0, f"rogue: the recorder received {rogue} rogue messages on {topic}")
        # The control's QoS drops under congestion like the real streams, and these VMs stall every thread for
        # 10-130 ms several times a second (a run lost 6 of 100 plans): most, not all, must arrive.
        check(control >= 0.90 * ev["control_put"][topic] > 0,
              f"rogue: control on {topic}: {control} received of {ev['control_put'][topic]} put")


def main():
    mcap_path, events_path = sys.argv[1], sys.argv[2]
    with open(events_path) as f:
        ev = json.load(f)
    raw, dec = load(mcap_path)
    total = sum(len(v) for v in raw.values())
    print(f"recording: {total} messages on {len(raw)} streams: "
          + ", ".join(f"{k} {len(v)}" for k, v in sorted(raw.items())))
    clock = Clock(raw["sim/clock"])
    # The scenario ran from the first to the last sim/clock message the recorder received.
    ev["sim_running"], ev["scenario_end"] = raw["sim/clock"][0][0], raw["sim/clock"][-1][0]
    section = sys.argv[3] if len(sys.argv) > 3 else "all"
    if section in ("all", "peg-in-hole"):
        peg_in_hole(dec)
    if section in ("all", "planner-kill"):
        plan_loss("planner killed", dec, raw, clock, ev["planner_kill"], ev["planner_start"])
    if section in ("all", "network"):
        plan_loss("workstation disconnected", dec, raw, clock, ev["net_disconnect"], ev["net_reconnect"],
                  cut_by=ev["net_disconnected"])
    if section in ("all", "router"):
        router_restart(raw, dec, ev)
    if section in ("all", "rogue"):
        rogues(raw, dec, ev)
    if failures:
        print(f"{len(failures)} checks failed")
        sys.exit(1)
    print("all deploy checks passed")


if __name__ == "__main__":
    main()
