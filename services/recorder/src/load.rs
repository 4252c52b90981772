//! A synthetic cell load: real protocol messages on eight streams at 1 kHz, as the sim and the services publish
//! them, for the recorder's benchmark and end-to-end tests.

use std::time::{Duration, Instant};

use comanip_bus::{Bus, RawPublisher, Shutdown};
use comanip_protocol::msgs::{
    Belief, DriverStatus, Ergonomics, ImpedancePlan, ImpedanceStep, PlannedTrajectory, RobotCommand,
    RobotState, SensingStatus, SimTruth,
};
use comanip_protocol::ros::{Clock, Header, Point, Time, Twist, Vector3, Wrench, WrenchStamped};
use comanip_protocol::{StreamInfo, encode, streams};

use crate::Error;

/// The eight streams of the load, each published at the load's rate.
pub const LOAD_STREAMS: [StreamInfo; 8] = [
    streams::FT_RAW.info(),
    streams::SENSING_WRENCH.info(),
    streams::ROBOT_STATE.info(),
    streams::ROBOT_COMMAND.info(),
    streams::INTENT_BELIEF.info(),
    streams::SIM_TRUTH.info(),
    streams::SIM_CLOCK.info(),
    streams::ERGONOMICS_STATE.info(),
];

/// The cell's slower streams, published beside [`LOAD_STREAMS`] by [`publish_cell_load`]: each with the number of
/// 1 kHz ticks between two of its messages (plans at 100 Hz, driver status at 50 Hz, sensing status at 10 Hz).
pub const STATUS_STREAMS: [(StreamInfo, u64); 3] = [
    (streams::PLANNER_PLAN.info(), 10),
    (streams::DRIVER_STATUS.info(), 20),
    (streams::SENSING_STATUS.info(), 100),
];

/// The encoded message of [`STATUS_STREAMS`] entry `stream` at tick `k` (stamped `k` ms): a plan of 20 steps
/// with two predicted trajectories of 21 points (the planner's size), a driver and a sensing status.
pub fn status_message(stream: usize, k: u64) -> Vec<u8> {
    let stamp = Time::from_nanos(k * 1_000_000);
    let s = (k as f64 * 3e-3).sin();
    let header = Header::new(stamp, "base");
    let encoded = match stream {
        0 => {
            let trajectory = |mode: &str, belief: f64| PlannedTrajectory {
                mode: mode.into(),
                belief,
                position: (0..21)
                    .map(|i| Point::new(0.01 * i as f64, 0.3 * s, 1.0))
                    .collect(),
                position_variance: vec![Vector3::new(1e-4, 1e-4, 1e-4); 21],
            };
            encode(&ImpedancePlan {
                header,
                plan_id: k / 10,
                step_dt: 0.02,
                valid_for: 0.1,
                solve_time: 0.004,
                sqp_iterations: 3,
                qp_iterations: 30,
                objective: 1.0 + s * s,
                steps: vec![
                    ImpedanceStep {
                        force_reference: Wrench::from_array([2.0 * s, 0.0, 5.0, 0.0, 0.0, 0.0]),
                        mass: [10.0; 6],
                        damping: [1000.0; 6],
                    };
                    20
                ],
                trajectories: vec![
                    trajectory("left", 0.5 + 0.4 * s),
                    trajectory("right", 0.5 - 0.4 * s),
                ],
                ..Default::default()
            })
        }
        1 => encode(&DriverStatus {
            header,
            active_plan_id: k / 10,
            mass: [10.0; 6],
            damping: [1000.0 + 100.0 * s; 6],
            ticks: k,
            plans_accepted: k / 10,
            ..Default::default()
        }),
        _ => encode(&SensingStatus {
            header,
            samples: k,
            ..Default::default()
        }),
    };
    // Valid by construction, like the messages of `load_message`.
    encoded.unwrap_or_default()
}

/// The encoded message number `k` of load stream `stream` (an index into [`LOAD_STREAMS`]): stamped `k` ms
/// after the epoch, with values that change every step.
pub fn load_message(stream: usize, k: u64) -> Vec<u8> {
    let stamp = Time::from_nanos(k * 1_000_000);
    let t = k as f64 * 1e-3;
    let s = (t * 3.0).sin();
    let header = |frame: &str| Header::new(stamp, frame);
    let wrench = Wrench::from_array([5.0 * s, -2.0 * s, 10.0 + s, 0.1 * s, 0.0, -0.1 * s]);
    let twist = Twist::from_array([0.1 * s, 0.05 * s, 0.0, 0.0, 0.0, 0.01 * s]);
    let encoded = match stream {
        0 => encode(&WrenchStamped {
            header: header("ft_sensor"),
            wrench,
        }),
        1 => encode(&WrenchStamped {
            header: header("tool"),
            wrench,
        }),
        2 => encode(&RobotState {
            header: header("base"),
            twist,
            sequence: k,
            ..Default::default()
        }),
        3 => encode(&RobotCommand {
            header: header("base"),
            twist,
            sequence: k,
            ..Default::default()
        }),
        4 => {
            let p = 0.5 + 0.4 * s;
            encode(&Belief {
                header: header("base"),
                modes: vec!["left".into(), "right".into()],
                probabilities: vec![p, 1.0 - p],
                log_likelihoods: vec![-1.0 - s, -1.0 + s],
                updated: k.is_multiple_of(2),
            })
        }
        5 => encode(&SimTruth {
            header: header("base"),
            human_force: wrench,
            goal: "left".into(),
            in_contact: k % 100 < 50,
            penetration: 1e-4 * s.abs(),
            shoulder: Point::new(0.0, 0.5, 1.4),
            ..Default::default()
        }),
        6 => encode(&Clock { clock: stamp }),
        _ => encode(&Ergonomics {
            header: header("base"),
            joint_angles: [0.1 * s, 0.2, 0.3, 1.0 + 0.1 * s],
            shoulder: Point::new(0.0, 0.5, 1.4),
            elbow: Point::new(0.1, 0.4, 1.1),
            hand: Point::new(0.3 + 0.1 * s, 0.3, 1.0),
            reachable: true,
            manipulability: 0.01,
            cost: 2.0 + s,
            ..Default::default()
        }),
    };
    // Every message above is valid by construction (finite values, unit quaternions, beliefs summing to 1).
    encoded.unwrap_or_default()
}

/// What [`publish_load`] sent.
#[derive(Debug, Clone, Default)]
pub struct LoadSent {
    /// Messages sent per stream of [`LOAD_STREAMS`].
    pub sent: [u64; 8],
    /// The payloads sent per stream, in order, when asked to keep them.
    pub payloads: Vec<Vec<Vec<u8>>>,
    /// Wall-clock time each tick's messages were handed to zenoh, ns since the Unix epoch, when asked to keep
    /// the payloads (the receive latency is a message's `log_time` minus this).
    pub tick_wall_ns: Vec<u64>,
    /// Ticks that started more than one period late.
    pub late_ticks: u64,
    /// Wall time, s.
    pub wall_s: f64,
}

/// Publishes every [`LOAD_STREAMS`] stream at `rate_hz` (one message of each per tick, from this thread) for
/// `seconds` (exactly `rate_hz * seconds` ticks, catching up after a stall), or until `shutdown`. With
/// `rate_hz` = 0 it publishes as fast as it can until `seconds` have passed.
pub fn publish_load(
    bus: &Bus,
    rate_hz: f64,
    seconds: f64,
    keep: bool,
    shutdown: &Shutdown,
) -> Result<LoadSent, Error> {
    publish(bus, rate_hz, seconds, keep, false, shutdown)
}

/// The cell's traffic: [`LOAD_STREAMS`] at 1 kHz and [`STATUS_STREAMS`] at their rates, for `seconds` or until
/// `shutdown`. Returns what was sent and the number of status-stream messages among it.
pub fn publish_cell_load(bus: &Bus, seconds: f64, shutdown: &Shutdown) -> Result<(LoadSent, u64), Error> {
    let sent = publish(bus, 1000.0, seconds, false, true, shutdown)?;
    let ticks = sent.sent[0];
    let status = STATUS_STREAMS
        .iter()
        .map(|(_, every)| ticks.div_ceil(*every))
        .sum();
    Ok((sent, status))
}

fn publish(
    bus: &Bus,
    rate_hz: f64,
    seconds: f64,
    keep: bool,
    with_status: bool,
    shutdown: &Shutdown,
) -> Result<LoadSent, Error> {
    let publishers: Vec<RawPublisher> = LOAD_STREAMS
        .iter()
        .map(|s| bus.raw_publisher(s))
        .collect::<Result<_, _>>()?;
    let status: Vec<(RawPublisher, u64)> = if with_status {
        STATUS_STREAMS
            .iter()
            .map(|(s, every)| Ok((bus.raw_publisher(s)?, *every)))
            .collect::<Result<_, comanip_bus::BusError>>()?
    } else {
        Vec::new()
    };
    let mut out = LoadSent {
        payloads: if keep { vec![Vec::new(); 8] } else { Vec::new() },
        ..Default::default()
    };
    let period = if rate_hz > 0.0 {
        Duration::from_secs_f64(1.0 / rate_hz)
    } else {
        Duration::ZERO
    };
    let started = Instant::now();
    let end = started + Duration::from_secs_f64(seconds);
    let mut k = 0u64;
    loop {
        let due = started + period.mul_f64(k as f64);
        let now = Instant::now();
        // At a rate the tick count is `rate * seconds` whatever the machine does: after a stall the loop
        // catches up (publishing the ticks it owes at once) rather than stop short at the wall-clock end.
        let over = if rate_hz > 0.0 { due >= end } else { now >= end };
        if over || shutdown.is_triggered() {
            break;
        }
        if due > now {
            std::thread::sleep(due - now);
        } else if now - due > period && rate_hz > 0.0 {
            out.late_ticks += 1;
        }
        if keep {
            out.tick_wall_ns.push(comanip_bus::wall_clock_ns());
        }
        for (i, p) in publishers.iter().enumerate() {
            let payload = load_message(i, k);
            p.put(&payload)?;
            out.sent[i] += 1;
            if keep {
                out.payloads[i].push(payload);
            }
        }
        for (j, (p, every)) in status.iter().enumerate() {
            if k.is_multiple_of(*every) {
                p.put(&status_message(j, k))?;
            }
        }
        k += 1;
    }
    out.wall_s = started.elapsed().as_secs_f64();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_load_message_decodes_on_its_stream() {
        for (i, s) in LOAD_STREAMS.iter().enumerate() {
            for k in [0, 1, 999, 123_456] {
                let bytes = load_message(i, k);
                assert!(!bytes.is_empty());
                (s.decode_json)(&bytes).unwrap_or_else(|e| panic!("{} k={k}: {e}", s.name));
                assert_eq!(crate::stamp::header_stamp_ns(&bytes), Some(k * 1_000_000));
            }
        }
        for (i, (s, _)) in STATUS_STREAMS.iter().enumerate() {
            for k in [0, 10, 123_450] {
                let bytes = status_message(i, k);
                assert!(!bytes.is_empty(), "{}", s.name);
                (s.decode_json)(&bytes).unwrap_or_else(|e| panic!("{} k={k}: {e}", s.name));
                assert_eq!(crate::stamp::header_stamp_ns(&bytes), Some(k * 1_000_000));
            }
        }
    }
}
