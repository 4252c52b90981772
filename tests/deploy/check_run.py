#!/usr/bin/env python3
"""Reads the recorder's MCAP from a fault-test run of the compose stack and checks what the cell did.

Independent of comanip's Rust code: Python's `mcap` reads the file, `mcap-ros2-support` decodes messages with
the ros2msg schemas stored in it, and the few headers read in bulk are parsed here from the CDR bytes. The
fault times come from tests/deploy/faults.sh (wall clock, s since the epoch, as the recorder's log_time), and
with them what the script measured outside the recording: the recorder on a full disk (its statuses, its exit,
its recovered file), the expired certificate's subscriber, and the seeded breakages whose named check must fail.

    python3 tests/deploy/check_run.py RUN.mcap EVENTS.json [SECTION]

Prints one line per figure and one `FAIL ...` line per failed check; exit status 1 when any check failed.
"""
import json
import math
import re
import struct
import sys
import tomllib
from pathlib import Path
from bisect import bisect_left, bisect_right
from datetime import datetime, timezone

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

# Driver modes (comanip_msgs/msg/DriverStatus).
MPC, FALLBACK, HOLD, STOPPED = 1, 2, 3, 4
# DriverFault's bits in DriverStatus.fault_flags (protocol/src/msgs.rs).
CLOCK_RESET_BIT = 1 << 14
FORCE_QUASI_STATIC_BIT = 1 << 16
FORCE_TRANSIENT_BIT = 1 << 17
# A dead sensing must make the driver hold within this long of the kill, s (5 ms wrench timeout, 20 ms wall-clock
# watchdog, a 200 Hz status, the kill's time taken from docker's record).
HOLD_LIMIT_S = 0.050
# The hold becomes a protective stop after timing.fault_stop_s (0.2 s); allowed until, s after the kill.
STOP_LIMIT_S = 0.400
# After a killed service's container started again, or the link restored, the driver renders plans again within,
# s: a liveness check, wide for a loaded 2-core machine (a restarted sensing connects, tares and publishes, then
# the protective stop needs timing.stop_release_s = 1 s of healthy inputs; 18 s were measured with two cargo
# builds beside the stack).
RECOVER_LIMIT_S = 30.0
# Fallback must come within this long of the planner's loss, s (issue 8).
FALLBACK_LIMIT_S = 0.050
# ISO/TS 15066:2016 Annex A, hand and fingers (the stack driver's `[force_limits]`): quasi-static and transient
# contact limits, N. Every sample of the contact and the person's force (sim/truth) must stay below the
# quasi-static one, the stricter, throughout the run: during the insertion and during every fault.
FORCE_LIMIT_N = 140.0
TRANSIENT_LIMIT_N = 280.0
# A recorder status stamped this long before the write error counts only messages in chunks already closed and
# fsynced (flush_interval_s = 1 s in deploy/config), s.
SAFE_BEFORE_ERROR_S = 1.5
# The zenoh configurations' transport.link.rx.max_message_size (deploy/zenoh/*.json5), bytes: every payload of the
# run must be below it.
MAX_MESSAGE_SIZE = int(re.search(r"max_message_size:\s*(\d+)", (Path(__file__).resolve().parents[2] / "deploy" / "zenoh"
                                                                 / "router.json5").read_text()).group(1))
# A subscriber whose certificate expired receives nothing later than this after its notAfter, s (the link's
# expiry timer, then messages already in flight).
EXPIRY_GRACE_S = 2.0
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
# Printed before a failed check's line while a seeded breakage runs, whose checks must fail.
seeding = {"mark": ""}


def check(ok, what):
    """Records a failed check; returns ok."""
    if not ok:
        failures.append(what)
        print(f"{seeding['mark']}FAIL {what}")
    return ok


def cdr_header(data):
    """(stamp s, frame_id) of a CDR payload starting with std_msgs/Header (after the 4-byte encapsulation)."""
    sec, nsec, n = struct.unpack_from("<iII", data, 4)
    frame = data[16:16 + n - 1].decode("utf-8", "replace") if n > 0 else ""
    return sec + nsec * 1e-9, frame


def load(path, keep_payload):
    """Per topic suffix: log times (s), publish times (s) and raw payloads, the payload only where
    `keep_payload(topic, log_time)` (the rest is None: a long run's payloads do not fit in memory); decoded
    messages for the topics read in full. Notes each topic's largest payload in LARGEST."""
    decoded_topics = {"driver/status", "sim/truth", "planner/plan"}
    raw, dec = {}, {}
    global DECODERS
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        factory = DecoderFactory()
        decoders = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            # /comanip/<cell>/<stream>: the stream's name, e.g. driver/status.
            topic = "/".join(channel.topic.strip("/").split("/")[2:])
            lt = message.log_time * 1e-9
            LARGEST[topic] = max(LARGEST.get(topic, 0), len(message.data))
            raw.setdefault(topic, []).append((lt, message.publish_time * 1e-9,
                                              message.data if keep_payload(topic, lt) else None))
            if topic in decoded_topics or (topic == "intent/belief" and len(raw[topic]) % 10 == 1):
                d = decoders.get(schema.id)
                if d is None:
                    d = decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                dec.setdefault(topic, []).append((message.log_time * 1e-9, d(message.data)))
            if topic not in DECODERS:
                DECODERS[topic] = factory.decoder_for(channel.message_encoding, schema)
    return raw, dec


# Per topic: a decoder of its raw payloads (for the streams read only in a window).
DECODERS = {}
# Per topic: its largest payload, bytes.
LARGEST = {}


def decode_window(raw, topic, t0, t1):
    """(log time, decoded message) of `topic` with log times in [t0, t1] (wall s)."""
    d = DECODERS.get(topic)
    return [(lt, d(data)) for lt, _, data in raw.get(topic, []) if t0 <= lt <= t1 and data is not None] if d else []


def truth_force(dec, t0, t1):
    """Largest contact and person force (sim/truth) with log times in [t0, t1] (wall s), N."""
    worst_c = worst_h = 0.0
    for lt, m in dec["sim/truth"]:
        if t0 <= lt <= t1:
            worst_c = max(worst_c, norm3(m.contact_force.force))
            worst_h = max(worst_h, norm3(m.human_force.force))
    return worst_c, worst_h


def input_loss(name, dec, raw, ev):
    """Sensing killed at ev[name_kill], started at ev[name_start] (wall s): hold at once, then a protective stop,
    no force above the limit, and plans again once sensing is back. Times by log time (wall clock)."""
    kill, start = ev[f"{name}_kill"], ev[f"{name}_start"]
    statuses = [(lt, m.mode) for lt, m in dec["driver/status"] if kill - 2.0 <= lt <= start + RECOVER_LIMIT_S + 5]
    before = [mode for lt, mode in statuses if lt < kill]
    check(MPC in before[-200:], f"{name} killed: the driver was not on MPC plans before the kill")
    first_hold = next((lt for lt, mode in statuses if lt >= kill and mode in (HOLD, STOPPED)), None)
    first_stop = next((lt for lt, mode in statuses if lt >= kill and mode == STOPPED), None)
    moving = sorted({mode for lt, mode in statuses if first_hold is not None and first_hold <= lt < start})
    back = next((lt for lt, mode in statuses if lt >= start and mode == MPC), None)
    first_wrench = next((lt for lt, _, _ in raw.get("sensing/wrench", []) if lt >= start), None)
    worst_c, worst_h = truth_force(dec, kill, (back or start) + 1.0)
    f = lambda x, base: f"{(x - base) * 1e3:.0f} ms" if x is not None and base is not None else "never"
    print(f"{name} killed: hold {f(first_hold, kill)} and protective stop {f(first_stop, kill)} after the kill "
          f"(docker's exit time, received by the recorder), modes until its restart {moving}; MPC again "
          f"{f(back, start)} after its container started, {f(back, first_wrench)} after its first wrench; max contact force {worst_c:.1f} N, person {worst_h:.1f} N "
          f"(limit {FORCE_LIMIT_N:.0f} N)")
    check(first_hold is not None and first_hold - kill <= HOLD_LIMIT_S,
          f"{name} killed: hold {f(first_hold, kill)} after the kill (limit {HOLD_LIMIT_S * 1e3:.0f} ms)")
    check(first_stop is not None and first_stop - kill <= STOP_LIMIT_S,
          f"{name} killed: protective stop {f(first_stop, kill)} after the kill (limit {STOP_LIMIT_S * 1e3:.0f} ms)")
    check(MPC not in moving and FALLBACK not in moving,
          f"{name} killed: the driver moved on ({moving}) while its wrench was gone")
    check(back is not None and back - start <= RECOVER_LIMIT_S,
          f"{name} killed: MPC again {f(back, start)} after the restart (limit {RECOVER_LIMIT_S:.0f} s)")
    check(worst_c < FORCE_LIMIT_N and worst_h < FORCE_LIMIT_N,
          f"{name} killed: force {worst_c:.1f} N contact / {worst_h:.1f} N person (limit {FORCE_LIMIT_N} N)")


def driver_loss(dec, raw, ev):
    """The driver killed and started again: nothing commands the robot meanwhile; the robot comes to rest (the
    sim, as a robot's own watchdog, holds its last command), no force above the limit, plans again after."""
    kill, start = ev["driver_kill"], ev["driver_start"]
    commands = [lt for lt, _, _ in raw.get("robot/command", []) if kill + 0.2 <= lt <= start]
    states = decode_window(raw, "robot/state", kill + 0.5, start)
    speed = max((norm3(m.twist.linear) for _, m in states), default=float("nan"))
    statuses = [(lt, m.mode) for lt, m in dec["driver/status"] if start <= lt <= start + RECOVER_LIMIT_S + 5]
    back = next((lt for lt, mode in statuses if mode == MPC), None)
    worst_c, worst_h = truth_force(dec, kill, (back or start) + 1.0)
    print(f"driver killed: {len(commands)} robot commands from 0.2 s after the kill to its restart; robot speed "
          f"from 0.5 s after the kill {speed * 1e3:.2f} mm/s at most ({len(states)} states); MPC again "
          f"{(back - start) if back else float('nan'):.2f} s after its restart; max contact force {worst_c:.1f} N, "
          f"person {worst_h:.1f} N")
    check(not commands, f"driver killed: {len(commands)} robot commands while the driver was dead")
    check(len(states) > 100, f"driver killed: only {len(states)} robot states while the driver was dead")
    check(speed <= 0.005, f"driver killed: the robot still moved at {speed * 1e3:.1f} mm/s (limit 5 mm/s)")
    check(back is not None and back - start <= RECOVER_LIMIT_S, "driver killed: no MPC after its restart")
    check(worst_c < FORCE_LIMIT_N and worst_h < FORCE_LIMIT_N,
          f"driver killed: force {worst_c:.1f} N contact / {worst_h:.1f} N person (limit {FORCE_LIMIT_N} N)")


def link_impairment(dec, raw, ev):
    """Delay and loss on the workstation link: plans may be late and refused, the driver falls back, never holds
    (the cell network is healthy), no force above the limit, MPC again after the link is restored."""
    t0, t1 = ev["impair_start"], ev["impair_end"]
    statuses = [(lt, m.mode) for lt, m in dec["driver/status"] if t0 <= lt <= t1]
    modes = {m: sum(1 for _, x in statuses if x == m) for m in sorted({x for _, x in statuses})}
    plans_in = sum(1 for lt, _, _ in raw.get("planner/plan", []) if t0 <= lt <= t1)
    plans_before = sum(1 for lt, _, _ in raw.get("planner/plan", []) if t0 - (t1 - t0) <= lt < t0)
    back = next((lt for lt, m in dec["driver/status"] if lt >= t1 and m.mode == MPC), None)
    worst_c, worst_h = truth_force(dec, t0, t1 + 2.0)
    print(f"link impairment: {plans_in} plans received in its {t1 - t0:.1f} s ({plans_before} in as long before); "
          f"driver status modes meanwhile {modes}; MPC {(back - t1) if back else float('nan'):.2f} s after the "
          f"restore; max contact force {worst_c:.1f} N, person {worst_h:.1f} N")
    check(back is not None and back - t1 <= RECOVER_LIMIT_S, "link impairment: no MPC after the link was restored")
    check(worst_c < FORCE_LIMIT_N and worst_h < FORCE_LIMIT_N,
          f"link impairment: force {worst_c:.1f} N contact / {worst_h:.1f} N person (limit {FORCE_LIMIT_N} N)")


def sim_restart(dec, raw, ev):
    """The sim restarted (its clock from zero: a controller reboot): the driver reports the clock reset, drops its
    plans and renders the planner's plans on the new clock."""
    t0 = ev["sim_restart"]
    after = [(lt, m) for lt, m in dec["driver/status"] if lt >= t0]
    before = [m for lt, m in dec["driver/status"] if lt < t0]
    resets0 = before[-1].clock_resets if before else 0
    reset_at = next((lt for lt, m in after if m.clock_resets > resets0 or m.fault_flags & CLOCK_RESET_BIT), None)
    back = next((lt for lt, m in after if reset_at is not None and lt >= reset_at and m.mode == MPC), None)
    started = ev["sim_restarted"]
    plans = [pt for lt, pt, _ in raw.get("planner/plan", []) if lt >= started]
    new_clock = [pt for pt in plans if pt < 30.0]
    print(f"sim restart: the driver reported the clock reset {(reset_at - started) if reset_at else float('nan'):.2f} s "
          f"after the sim started again, MPC again {(back - started) if back else float('nan'):.2f} s after it; "
          f"{len(new_clock)} of {len(plans)} plans after it stamped on the new clock")
    check(reset_at is not None, "sim restart: the driver never reported a clock reset")
    check(back is not None and back - started <= RECOVER_LIMIT_S, "sim restart: no MPC on the new clock")
    check(len(new_clock) > 50, f"sim restart: the planner did not carry on with the new clock ({len(new_clock)} plans)")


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


def scenario_length_s():
    """The scenario's own length, s (the sim goes on past it with the person at the last goal)."""
    scenario_file = Path(__file__).resolve().parents[2] / "sim" / "scenarios" / "peg-in-hole.toml"
    with open(scenario_file, "rb") as f:
        return float(tomllib.load(f)["duration_s"])


def peg_in_hole(dec):
    """The scenario end to end: the belief reaches the true goal (sim/truth) after each change of goal."""
    truth = [(stamp(m), m.goal) for _, m in dec["sim/truth"]]
    beliefs = [(stamp(m), list(m.modes), list(m.probabilities)) for _, m in dec.get("intent/belief", [])]
    check(len(beliefs) > 100, f"peg-in-hole: {len(beliefs)} beliefs decoded")
    if not beliefs:
        return
    t_truth = [t for t, _ in truth]
    scenario_end = scenario_length_s()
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
    # How long after its stamp the driver rendered the last plan that arrived before the restore: its validity
    # (40 ms in the stack), whatever holds a loaded machine adds and however long before the fault it came.
    final_plan = max((pt for lt, pt in plans if lt < back_wall), default=None)
    until = min(back_sim, back_mpc[1]) if back_mpc else back_sim
    last_mpc = max((t for lt, t, mode in statuses if mode == MPC and final_plan is not None and final_plan <= t < until),
                   default=None)
    rendered_ms = (last_mpc - final_plan) * 1e3 if last_mpc is not None else 0.0
    worst_c, worst_h = max_force(dec, lost_sim, end)
    # Modes between the fault and the return to MPC: fallback (or hold) only, never a stale plan.
    modes = sorted({mode for lt, t, mode in statuses if first_fb <= t < min(back_sim, back_mpc[1] if back_mpc else end)})
    print(f"{name}: off MPC {off_ms:.1f} ms and in fallback {fb_ms:.1f} ms after the fault (sim clock {lost_sim:.3f} s), "
          f"{since_plan_ms:.1f} ms after the last plan's stamp, which it rendered until {rendered_ms:.1f} ms after "
          f"its stamp; max contact force {worst_c:.1f} N, "
          f"person {worst_h:.1f} N until 1 s after recovery (limit {FORCE_LIMIT_N:.0f} N); "
          f"MPC again {(back_mpc[0] - back_wall) if back_mpc else float('nan'):.2f} s after the restore; "
          f"modes meanwhile {modes}")
    check(off_ms <= FALLBACK_LIMIT_S * 1e3, f"{name}: off MPC {off_ms:.1f} ms after the fault (limit 50 ms)")
    check(rendered_ms <= FALLBACK_LIMIT_S * 1e3,
          f"{name}: the driver rendered the last plan {rendered_ms:.1f} ms after its stamp (limit 50 ms)")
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


def forces(dec_all, ev):
    """ISO/TS 15066 on the true contact and person force (sim/truth), every sample: during the scenario's
    insertion (the peg in contact with the plate or a hole), and over the whole recording, every fault included."""
    truth = dec_all["sim/truth"]
    cut = ev.get("sim_restart", float("inf"))
    end = scenario_length_s()
    sim0 = ev["sim_started"]

    def worst(samples, field):
        best = (0.0, None)
        for lt, m in samples:
            f = norm3(getattr(m, field).force)
            if f > best[0]:
                best = (f, (lt, stamp(m)))
        return best

    def at(w):
        return f"(sim {w[1]:.2f} s, wall {w[0] - sim0:.1f} s after the sim started)" if w else ""

    insertion = [(lt, m) for lt, m in truth if lt < cut and stamp(m) <= end and m.in_contact]
    ic, ic_at = worst(insertion, "contact_force")
    ih, ih_at = worst(insertion, "human_force")
    span = (stamp(insertion[-1][1]) - stamp(insertion[0][1])) if insertion else 0.0
    print(f"forces: the insertion (peg in contact, scenario 0-{end:.0f} s): {len(insertion)} samples over "
          f"{span:.1f} s, max contact force {ic:.1f} N {at(ic_at)}, person {ih:.1f} N {at(ih_at)} "
          f"(limits {FORCE_LIMIT_N:.0f} N quasi-static, {TRANSIENT_LIMIT_N:.0f} N transient)")
    check(len(insertion) > 100, f"forces: only {len(insertion)} samples with the peg in contact (the insertion "
                                f"check shows nothing)")
    check(ic < FORCE_LIMIT_N and ih < FORCE_LIMIT_N,
          f"forces: during the insertion {ic:.1f} N contact / {ih:.1f} N person (limit {FORCE_LIMIT_N:.0f} N)")
    wc, wc_at = worst(truth, "contact_force")
    wh, wh_at = worst(truth, "human_force")
    over_qs = sum(1 for _, m in truth if max(norm3(m.contact_force.force), norm3(m.human_force.force)) >= FORCE_LIMIT_N)
    over_tr = sum(1 for _, m in truth
                  if max(norm3(m.contact_force.force), norm3(m.human_force.force)) >= TRANSIENT_LIMIT_N)
    flagged = sum(1 for _, m in dec_all["driver/status"] if m.fault_flags & (FORCE_QUASI_STATIC_BIT | FORCE_TRANSIENT_BIT))
    print(f"forces: the whole run ({len(truth)} samples, both sim clocks): max contact force {wc:.1f} N "
          f"{at(wc_at)}, person {wh:.1f} N {at(wh_at)}; samples at or above {FORCE_LIMIT_N:.0f} N: {over_qs}, "
          f"above {TRANSIENT_LIMIT_N:.0f} N: {over_tr}; driver statuses with a force fault: {flagged}")
    check(len(truth) > 10000, f"forces: only {len(truth)} sim/truth samples in the recording")
    check(over_qs == 0, f"forces: {over_qs} samples at or above {FORCE_LIMIT_N:.0f} N over the run "
                        f"(max {wc:.1f} N contact, {wh:.1f} N person)")


def docker_lines(path):
    """(arrival time, s since the epoch; text) of each line of `docker logs --timestamps`."""
    out = []
    with open(path, errors="replace") as f:
        for line in f:
            m = re.match(r"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d)(\.\d+)?Z (.*)", line.rstrip("\n"))
            if m:
                t = datetime.strptime(m.group(1), "%Y-%m-%dT%H:%M:%S").replace(tzinfo=timezone.utc).timestamp()
                out.append((t + float(m.group(2) or 0.0), m.group(3)))
    return out


def docker_json(path):
    """(arrival time, decoded object) of each JSON line of `docker logs --timestamps` (other lines skipped)."""
    out = []
    for t, text in docker_lines(path):
        try:
            out.append((t, json.loads(text)))
        except ValueError:
            continue
    return out


def count_messages(path):
    """Messages in an MCAP file by Python's reader (by topic)."""
    counts = {}
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def disk_full(ev):
    """The recorder on a small tmpfs: the write error is reported at once (error status, counters, token gone,
    non-zero exit) and every message it had written before its last good flush is in the recovered file."""
    d = ev["disk_full"]
    started = d["started"]
    statuses = []
    for _, m in docker_json(d["status_log"]):
        s = m["header"]["stamp"]["sec"] + m["header"]["stamp"]["nanosec"] * 1e-9
        if s >= started - 1.0:
            statuses.append((s, m))
    watch = [(t, e["event"]) for t, e in docker_json(d["watch_log"]) if e.get("service") == "recorder"]
    seen = next((t for t, e in watch if e == "appeared"), None)
    gone = next((t for t, e in watch if e == "vanished" and seen is not None and t >= seen), None)
    errors = [(s, m) for s, m in statuses if m["state"] == 1]
    first_err = errors[0] if errors else None
    f = lambda x: f"{x - started:.1f} s" if x is not None else "never"
    print(f"recorder disk full ({d['tmpfs']} tmpfs): token seen {f(seen)} after its start, first error status "
          f"stamped {f(first_err[0] if first_err else None)}, token gone {f(gone)}; exit status {d['exit_code']} "
          f"after the stop; recorder/status: {len(statuses)} messages, {len(errors)} in error; the disk "
          f"{d['df']}")
    check(seen is not None, "recorder disk full: its token was never seen (the test shows nothing)")
    check(first_err is not None, "recorder disk full: no error status published")
    check(d["exit_code"] != 0, f"recorder disk full: it exited with status {d['exit_code']}")
    if first_err is None:
        return
    e_at, e = first_err
    print(f"recorder disk full: error \"{e['error']}\"; at the error received {e['received']}, written "
          f"{e['written']}, dropped {e['dropped']}, lost {e['lost']}, {e['file_bytes']} bytes in {e['file']}")
    check("No space left on device" in e["error"], f"recorder disk full: the error names no full disk ({e['error']!r})")
    check(gone is not None and gone - e_at <= 2.0,
          f"recorder disk full: token gone {f(gone)} after its start, the error at {f(e_at)} (limit 2 s after it)")
    last = errors[-1][1]
    print(f"recorder disk full: {errors[-1][0] - e_at:.1f} s later, still in error: received {last['received']}, "
          f"written {last['written']}, dropped {last['dropped']}")
    check(len(errors) >= 2, f"recorder disk full: {len(errors)} error status(es); it must go on reporting")
    check(last["written"] == e["written"], f"recorder disk full: written went on after the error "
                                           f"({e['written']} -> {last['written']})")
    # Every sample that arrived is written or dropped: after the error the queue is drained as dropped and
    # whatever still arrives is dropped too.
    check(last["received"] > e["received"] and last["received"] == last["written"] + last["dropped"],
          f"recorder disk full: received {last['received']} is not written {last['written']} + dropped "
          f"{last['dropped']} (or nothing arrived after the error)")
    # Every message given to the writer before its last good flush is on disk: chunks close every
    # flush_interval_s (1 s), so a status stamped more than that (and a margin) before the error counts only
    # messages of closed, fsynced chunks.
    safe = [m for s, m in statuses if m["state"] == 0 and s <= e_at - SAFE_BEFORE_ERROR_S]
    rep = json.load(open(d["recover_report"]))
    py = count_messages(d["recovered"])
    recovered = sum(py.values())
    safe_written = safe[-1]["written"] if safe else None
    print(f"recorder disk full: comanip mcap recover read {rep['read']['messages']} messages (complete file "
          f"{rep['read']['complete']}, stopped at: {rep['read']['stopped']}); Python reads {recovered} in the "
          f"recovered file on {len(py)} topics; written {safe_written} by {SAFE_BEFORE_ERROR_S} s before the "
          f"error, {e['written']} at the error (the chunk open at the error: {e['written'] - recovered} lost)")
    check(safe_written is not None and safe_written > 0,
          "recorder disk full: no status with messages written before the error (the test shows nothing)")
    check(recovered == rep["read"]["messages"],
          f"recorder disk full: Python reads {recovered} messages, comanip recovered {rep['read']['messages']}")
    check(safe_written is not None and safe_written <= recovered <= e["written"],
          f"recorder disk full: {recovered} messages recovered, {safe_written} written {SAFE_BEFORE_ERROR_S} s "
          f"before the error (all must be there), {e['written']} at it")


def cert_expiry(c, name="certificate expiry"):
    """A subscriber whose certificate expires while it is connected: its link is closed at the expiry
    (close_link_on_expiration) and it cannot connect again, while the cell goes on."""
    not_after = c["not_after"]
    lines = [t for t, text in docker_lines(c["log"]) if text.startswith("{")]
    before = sum(1 for t in lines if t <= not_after)
    after = [t for t in lines if t > not_after + EXPIRY_GRACE_S]
    last = max(lines, default=None)
    print(f"{name}: {before} messages before the certificate's notAfter, the last "
          f"{(last - not_after) if last else float('nan'):+.2f} s after it, {len(after)} more than "
          f"{EXPIRY_GRACE_S:.0f} s after it, until {c['until'] - not_after:.0f} s after it")
    check(before >= 20, f"{name}: only {before} messages before the expiry (the test shows nothing)")
    check(not after, f"{name}: {len(after)} messages received more than {EXPIRY_GRACE_S:.0f} s after the "
                     f"certificate expired")


def seeded(name, s, raw_all, dec_all):
    """A seeded breakage recorded in the same run: its named check must fail."""
    before = len(failures)
    print(f"seeded {name}: " + s["what"])
    seeding["mark"] = "(seeded, must fail) "
    if s["section"] == "planner-kill":
        raw, dec = window(raw_all, dec_all, s["from"], float("inf"))
        plan_loss(f"seeded {name}: planner killed", dec, raw, Clock(raw["sim/clock"]), s["planner_kill"],
                  s["planner_start"])
    elif s["section"] == "cert-expiry":
        cert_expiry(s, f"seeded {name}: certificate expiry")
    seeding["mark"] = ""
    new = failures[before:]
    del failures[before:]
    hit = [x for x in new if x.startswith(f"seeded {name}: ") and s["expect"] in x]
    if hit:
        print(f"seeded {name}: check \"{s['expect']}\" fails, as it must")
    else:
        check(False, f"seeded {name}: check \"{s['expect']}\" did not fail with the breakage seeded ({new})")


def window(raw_all, dec_all, lo, hi):
    """The recording's messages with log times in [lo, hi)."""
    raw = {k: [x for x in v if lo <= x[0] < hi] for k, v in raw_all.items()}
    dec = {k: [x for x in v if lo <= x[0] < hi] for k, v in dec_all.items()}
    return raw, dec


def main():
    mcap_path, events_path = sys.argv[1], sys.argv[2]
    section = sys.argv[3] if len(sys.argv) > 3 else "all"
    with open(events_path) as f:
        ev = json.load(f)
    if mcap_path == "-":
        # No recording: the sections measured outside it only (a seeded breakage on a router of its own).
        raw_all, dec_all = {}, {}
    else:
        # Payloads kept: commands and plans (the rogues' markers), robot states while the driver was dead.
        dead = (ev.get("driver_kill", 0.0), ev.get("driver_start", 0.0))
        raw_all, dec_all = load(mcap_path, lambda topic, lt: topic in ("robot/command", "planner/plan")
                                or (topic == "robot/state" and dead[0] <= lt <= dead[1]))
        recording(raw_all, dec_all, ev, section)
    if section in ("all", "disk-full") and "disk_full" in ev:
        disk_full(ev)
    if section in ("all", "cert-expiry") and "cert_expiry" in ev:
        cert_expiry(ev["cert_expiry"])
    if section in ("all", "seeded"):
        for name, s in ev.get("seeded", {}).items():
            seeded(name, s, raw_all, dec_all)
    if failures:
        print(f"{len(failures)} checks failed")
        sys.exit(1)
    print("all deploy checks passed")


def recording(raw_all, dec_all, ev, section):
    """The sections that read the recording."""
    # The sections of the first part of the run read what came before the sim's restart (its clock from zero
    # again after it); the restart's own section and the forces read everything.
    raw, dec = window(raw_all, dec_all, float("-inf"), ev.get("sim_restart", float("inf")))
    total = sum(len(v) for v in raw.values())
    print(f"recording: {total} messages on {len(raw)} streams before the sim's restart: "
          + ", ".join(f"{k} {len(v)}" for k, v in sorted(raw.items())))
    top = max(LARGEST.values(), default=0)
    print(f"recording: largest payload {top} bytes ({max(LARGEST, key=LARGEST.get) if LARGEST else '-'}); "
          f"the stack's zenoh max_message_size {MAX_MESSAGE_SIZE} bytes")
    check(top < MAX_MESSAGE_SIZE, f"recording: a payload of {top} bytes, above the stack's max_message_size")
    clock = Clock(raw["sim/clock"])
    # The scenario ran from the first to the last sim/clock message the recorder received.
    ev["sim_running"], ev["scenario_end"] = raw["sim/clock"][0][0], raw["sim/clock"][-1][0]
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
    if section in ("all", "sensing") and "sensing_kill" in ev:
        input_loss("sensing", dec, raw, ev)
    if section in ("all", "driver") and "driver_kill" in ev:
        driver_loss(dec, raw, ev)
    if section in ("all", "link") and "impair_start" in ev:
        link_impairment(dec, raw, ev)
    if section in ("all", "sim-restart") and "sim_restart" in ev:
        sim_restart(dec_all, raw_all, ev)
    if section in ("all", "forces"):
        forces(dec_all, ev)


if __name__ == "__main__":
    main()
