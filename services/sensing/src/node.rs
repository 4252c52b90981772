//! Sensing on the bus: raw samples arrive in a bounded queue and are processed on the caller's thread, one
//! `sensing/wrench` per accepted sample (stamped with the raw stamp); the robot orientation comes from a slot the
//! `robot/state` callback fills; a wall-clock watchdog flags a silent sensor; status at `status_rate_hz`.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown};
use comanip_protocol::msgs::{SensingFault, SensingStatus};
use comanip_protocol::ros::{Header, Time, Wrench, WrenchStamped};
use comanip_protocol::streams;
use thiserror::Error;

use crate::config::{Config, ConfigError};
use crate::pipeline::{Outcome, RawSample, Sensing, SensingSnapshot, TareEvent, fault};

/// Frame of the output wrench.
pub const CONTROL_FRAME: &str = "base";

/// Why the sensing node could not run.
#[derive(Debug, Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// Latest orientation `[x, y, z, w]` and linear speed (m/s) from `robot/state`.
type PoseSlot = Mutex<Option<([f64; 4], f64)>>;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The `SensingStatus` message of a snapshot, stamped `stamp_ns`; `decode_rejected` adds the raw samples the
/// bus dropped (undecodable or NaN) to the rejected count.
pub fn status_message(snapshot: &SensingSnapshot, stamp_ns: u64, decode_rejected: u64) -> SensingStatus {
    let flags = u64::from(snapshot.faults);
    SensingStatus {
        header: Header::new(Time::from_nanos(stamp_ns), "sensor"),
        bias: Wrench::from_array(snapshot.bias),
        samples: snapshot.samples + decode_rejected,
        rejected: snapshot.rejected + decode_rejected,
        faults: SensingFault::in_flags(flags)
            .map(|f| f.name().to_owned())
            .collect(),
        fault_flags: flags,
        previous_bias: Wrench::from_array(snapshot.previous_bias),
        tares: snapshot.tares,
        tares_refused: snapshot.tares_refused,
    }
}

/// The log line of a tare's outcome (stderr: operators see every tare with the old and the new bias).
pub fn tare_log_line(event: &TareEvent) -> String {
    let w = |b: &[f64; 6]| {
        format!(
            "[{:.3}, {:.3}, {:.3} N; {:.4}, {:.4}, {:.4} N m]",
            b[0], b[1], b[2], b[3], b[4], b[5]
        )
    };
    match event {
        TareEvent::Accepted { old_bias, new_bias } => {
            format!("sensing: tare done, bias {} -> {}", w(old_bias), w(new_bias))
        }
        TareEvent::Refused {
            reason,
            force_n,
            speed_m_s,
            bias,
        } => format!(
            "sensing: tare refused ({reason:?}: force {force_n:.2} N, speed {speed_m_s:.4} m/s), bias kept {}",
            w(bias)
        ),
    }
}

/// Runs sensing until `shutdown` is triggered: declares the liveliness token `sensing`, subscribes `ft/raw`,
/// `robot/state` and `sensing/tare`, publishes `sensing/wrench` and `sensing/status`.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    config.validate()?;
    let _alive = bus.declare_alive("sensing")?;
    let raw = bus.channel(&streams::FT_RAW, 256)?;
    let tare = bus.channel(&streams::SENSING_TARE, 8)?;
    let pose: Arc<PoseSlot> = Arc::new(Mutex::new(None));
    let p = Arc::clone(&pose);
    let _state = bus.subscribe(&streams::ROBOT_STATE, move |r| {
        let v = r.message.twist.linear;
        let speed = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
        *lock(&p) = Some((r.message.pose.orientation.to_array(), speed));
    })?;
    let mut wrench_pub = bus.publisher(&streams::SENSING_WRENCH)?;
    let mut status_pub = bus.publisher(&streams::SENSING_STATUS)?;

    let mut sensing = Sensing::new(config);
    let mut out = WrenchStamped {
        header: Header::new(Time::default(), CONTROL_FRAME),
        wrench: Wrench::default(),
    };
    let stale_after = Duration::from_secs_f64(config.stale_timeout_s);
    let status_period = Duration::from_secs_f64(1.0 / config.status_rate_hz);
    let mut last_sample = Instant::now();
    let mut last_status = Instant::now();
    let mut last_stamp = 0u64;
    let mut decode_seen = 0u64;
    let mut last_tare: Option<TareEvent> = None;
    let wait = stale_after.min(status_period).min(Duration::from_millis(5));

    while !shutdown.is_triggered() {
        while let Some(request) = tare.try_recv() {
            sensing.request_tare(request.message.samples);
        }
        if let Some(sample) = raw.recv_timeout(wait) {
            last_sample = Instant::now();
            sensing.set_stale(false);
            if let Ok(slot) = pose.try_lock()
                && let Some((q, speed)) = *slot
            {
                sensing.set_pose(q, speed);
            }
            let stamp = sample.message.header.stamp.as_nanos();
            last_stamp = stamp;
            let outcome = sensing.process(&RawSample {
                stamp_ns: stamp,
                wrench: sample.message.wrench.to_array(),
            });
            let event = sensing.last_tare();
            if event != last_tare {
                last_tare = event;
                if let Some(e) = &event {
                    eprintln!("{}", tare_log_line(e));
                }
            }
            if let Outcome::Wrench(w) = outcome {
                out.header.stamp = sample.message.header.stamp;
                out.wrench = Wrench::from_array(w);
                // Fails only on a closed session; the pipeline never produces a non-finite wrench from a
                // finite sample.
                let _ = wrench_pub.put(&out);
            }
        }
        // Silent since start or since the last sample for longer than the timeout: a stale sensor.
        if last_sample.elapsed() > stale_after {
            sensing.set_stale(true);
        }
        if last_status.elapsed() >= status_period {
            last_status = Instant::now();
            let decode = raw.stats().rejected;
            if decode > decode_seen {
                sensing.add_window_faults(fault::DECODE_REJECTED);
                decode_seen = decode;
            }
            let snapshot = sensing.take_window_faults();
            let _ = status_pub.put(&status_message(&snapshot, last_stamp, decode));
        }
    }
    Ok(())
}
