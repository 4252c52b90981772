//! A synthetic cell load: real protocol messages on eight streams at 1 kHz, as the sim and the services publish
//! them, for the recorder's benchmark and end-to-end tests.

use std::time::{Duration, Instant};

use comanip_bus::{Bus, RawPublisher, Shutdown};
use comanip_protocol::msgs::{Belief, Ergonomics, RobotCommand, RobotState, SimTruth};
use comanip_protocol::ros::{Clock, Header, Point, Time, Twist, Wrench, WrenchStamped};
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
    /// Ticks that started more than one period late.
    pub late_ticks: u64,
    /// Wall time, s.
    pub wall_s: f64,
}

/// Publishes every [`LOAD_STREAMS`] stream at `rate_hz` (one message of each per tick, from this thread) for
/// `seconds`, or until `shutdown`. With `rate_hz` = 0 it publishes as fast as it can.
pub fn publish_load(
    bus: &Bus,
    rate_hz: f64,
    seconds: f64,
    keep: bool,
    shutdown: &Shutdown,
) -> Result<LoadSent, Error> {
    let publishers: Vec<RawPublisher> = LOAD_STREAMS
        .iter()
        .map(|s| bus.raw_publisher(s))
        .collect::<Result<_, _>>()?;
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
        if now >= end || shutdown.is_triggered() {
            break;
        }
        if due > now {
            std::thread::sleep(due - now);
        } else if now - due > period && rate_hz > 0.0 {
            out.late_ticks += 1;
        }
        for (i, p) in publishers.iter().enumerate() {
            let payload = load_message(i, k);
            p.put(&payload)?;
            out.sent[i] += 1;
            if keep {
                out.payloads[i].push(payload);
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
    }
}
