//! The dashboard on the bus: typed subscriptions whose callbacks decimate and log to Rerun.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use comanip_bus::{Bus, Shutdown, Subscription};
use comanip_protocol::msgs::{Belief, DriverStatus, Ergonomics, ImpedancePlan, RobotState, SimTruth};
use comanip_protocol::ros::{Point, Time, WrenchStamped};
use comanip_protocol::streams;
use rerun::{RecordingStream, RecordingStreamBuilder};
use serde::Serialize;

use crate::scene::{Decimator, belief_colour, ellipsoid_half_size, mode_colour};
use crate::{Config, Error};

/// The timeline every entity is logged on: the header stamps (robot/sim clock), s.
pub const TIMELINE: &str = "sim_time";

/// Counts of what the dashboard received and drew.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct DashboardReport {
    /// Messages received, all streams.
    pub received: u64,
    /// Messages drawn (after decimation).
    pub shown: u64,
    /// Logging calls Rerun refused.
    pub log_errors: u64,
}

impl fmt::Display for DashboardReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "dashboard: received {} messages, drew {}, {} logging errors",
            self.received, self.shown, self.log_errors
        )
    }
}

struct Shared {
    rec: RecordingStream,
    config: Config,
    received: AtomicU64,
    shown: AtomicU64,
    log_errors: AtomicU64,
    tool: Mutex<[f32; 3]>,
    driver_mode: Mutex<Option<u8>>,
}

impl Shared {
    fn at(&self, stamp: Time) {
        self.rec.set_duration_secs(TIMELINE, stamp.as_secs_f64());
    }

    fn log<A: rerun::AsComponents + ?Sized>(&self, path: &str, what: &A) {
        if self.rec.log(path, what).is_err() {
            self.log_errors.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn scalar(&self, path: &str, value: f64) {
        self.log(path, &rerun::Scalars::single(value));
    }

    fn style(&self, path: &str, name: &str, colour: [u8; 3]) {
        let lines = rerun::SeriesLines::new()
            .with_names([name])
            .with_colors([rerun::Color::from_rgb(colour[0], colour[1], colour[2])]);
        if self.rec.log_static(path, &lines).is_err() {
            self.log_errors.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn p3(p: &Point) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Keeps only the characters an entity path chunk can hold without escaping.
fn chunk(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "_".into() } else { s }
}

const AXES: [&str; 3] = ["x", "y", "z"];
const AXIS_COLOURS: [[u8; 3]; 3] = [[214, 39, 40], [44, 160, 44], [31, 119, 180]];

fn open_sink(config: &Config) -> Result<RecordingStream, Error> {
    let builder = RecordingStreamBuilder::new("comanip");
    let rec = if config.save.is_empty() {
        builder.connect_grpc_opts(config.connect.clone())
    } else {
        builder.save(&config.save)
    };
    rec.map_err(|e| Error::Rerun(e.to_string()))
}

fn log_static_scene(s: &Shared) {
    for (path, names) in [
        ("plots/wrench", ["Fx", "Fy", "Fz"]),
        ("plots/force_reference", ["fr x", "fr y", "fr z"]),
        ("plots/mass", ["m x", "m y", "m z"]),
        ("plots/damping", ["d x", "d y", "d z"]),
        ("plots/velocity", ["vx", "vy", "vz"]),
    ] {
        for (i, axis) in AXES.iter().enumerate() {
            s.style(&format!("{path}/{axis}"), names[i], AXIS_COLOURS[i]);
        }
    }
    if s.rec
        .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
        .is_err()
    {
        s.log_errors.fetch_add(1, Ordering::Relaxed);
    }
    let tool = rerun::Boxes3D::from_half_sizes([[0.02f32, 0.02, 0.02]])
        .with_colors([rerun::Color::from_rgb(90, 90, 90)]);
    if s.rec.log_static("world/tool/body", &tool).is_err() {
        s.log_errors.fetch_add(1, Ordering::Relaxed);
    }
}

fn robot_state(s: &Shared, m: &RobotState) {
    let p = p3(&m.pose.position);
    *s.tool.lock().unwrap_or_else(PoisonError::into_inner) = p;
    let q = m.pose.orientation;
    let rotation = rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]);
    s.log(
        "world/tool",
        &rerun::Transform3D::from_translation_rotation(p, rotation),
    );
    for (i, v) in m.twist.linear.to_array().iter().enumerate() {
        s.scalar(&format!("plots/velocity/{}", AXES[i]), *v);
    }
}

fn wrench(s: &Shared, m: &WrenchStamped) {
    for (i, v) in m.wrench.force.to_array().iter().enumerate() {
        s.scalar(&format!("plots/wrench/{}", AXES[i]), *v);
    }
}

fn driver_status(s: &Shared, m: &DriverStatus) {
    let force_reference = m.force_reference.force.to_array();
    for (i, axis) in AXES.iter().enumerate() {
        s.scalar(&format!("plots/mass/{axis}"), m.mass[i]);
        s.scalar(&format!("plots/damping/{axis}"), m.damping[i]);
        s.scalar(&format!("plots/force_reference/{axis}"), force_reference[i]);
    }
    let mode = m.mode as u8;
    s.scalar("plots/driver_mode", f64::from(mode));
    let mut last = s.driver_mode.lock().unwrap_or_else(PoisonError::into_inner);
    if *last != Some(mode) {
        *last = Some(mode);
        let faults = if m.faults.is_empty() {
            String::new()
        } else {
            format!(" (faults: {})", m.faults.join(", "))
        };
        s.log(
            "log/driver",
            &rerun::TextLog::new(format!("driver mode {:?}{faults}", m.mode)),
        );
    }
}

fn belief(s: &Shared, m: &Belief) {
    for (i, (mode, p)) in m.modes.iter().zip(&m.probabilities).enumerate() {
        let path = format!("plots/belief/{}", chunk(mode));
        s.style(&path, mode, mode_colour(i));
        s.scalar(&path, *p);
    }
}

fn ergonomics(s: &Shared, m: &Ergonomics) {
    let arm = [p3(&m.shoulder), p3(&m.elbow), p3(&m.hand)];
    let colour = if m.reachable {
        rerun::Color::from_rgb(230, 160, 120)
    } else {
        rerun::Color::from_rgb(200, 40, 40)
    };
    s.log(
        "world/human/arm",
        &rerun::LineStrips3D::new([arm])
            .with_colors([colour])
            .with_radii([0.025f32]),
    );
    s.log(
        "world/human/joints",
        &rerun::Points3D::new(arm)
            .with_radii([0.04f32])
            .with_colors([colour]),
    );
    s.scalar("plots/ergonomic_cost", m.cost);
}

fn plan(s: &Shared, m: &ImpedancePlan) {
    s.scalar("plots/mpc/solve_time_ms", m.solve_time * 1e3);
    s.scalar("plots/mpc/status", f64::from(m.solver_status as u8));
    s.scalar("plots/mpc/sqp_iterations", f64::from(m.sqp_iterations));
    for (i, t) in m.trajectories.iter().enumerate() {
        let base = format!("world/plan/{}", chunk(&t.mode));
        let [r, g, b, a] = belief_colour(i, t.belief);
        let colour = rerun::Color::from_unmultiplied_rgba(r, g, b, a);
        let mean: Vec<[f32; 3]> = t.position.iter().map(p3).collect();
        s.log(
            &format!("{base}/mean"),
            &rerun::LineStrips3D::new([mean])
                .with_colors([colour])
                .with_radii([0.004f32]),
        );
        let every = s.config.ellipsoid_every;
        let centers: Vec<[f32; 3]> = t.position.iter().step_by(every).map(p3).collect();
        let halves: Vec<[f32; 3]> = t
            .position_variance
            .iter()
            .step_by(every)
            .map(|v| ellipsoid_half_size(v.to_array(), s.config.ellipsoid_sigma))
            .collect();
        let ghost = rerun::Color::from_unmultiplied_rgba(r, g, b, a / 3);
        s.log(
            &format!("{base}/covariance"),
            &rerun::Ellipsoids3D::from_centers_and_half_sizes(centers, halves).with_colors([ghost]),
        );
    }
}

fn truth(s: &Shared, m: &SimTruth) {
    let origin = *s.tool.lock().unwrap_or_else(PoisonError::into_inner);
    let f = m.contact_force.force.to_array();
    // 100 N draws as 0.25 m.
    let v = [f[0] as f32 * 2.5e-3, f[1] as f32 * 2.5e-3, f[2] as f32 * 2.5e-3];
    s.log(
        "world/environment/contact_force",
        &rerun::Arrows3D::from_vectors([v])
            .with_origins([origin])
            .with_colors([rerun::Color::from_rgb(200, 0, 200)]),
    );
    s.scalar("plots/contact/in_contact", if m.in_contact { 1.0 } else { 0.0 });
    s.log(
        "world/human/shoulder_truth",
        &rerun::Points3D::new([p3(&m.shoulder)]).with_radii([0.03f32]),
    );
}

/// Subscribes `stream` with a decimator of `rate_hz`, drawing each shown message with `draw`.
fn watch<M, F>(
    bus: &Bus,
    shared: &Arc<Shared>,
    stream: &streams::Stream<M>,
    rate_hz: f64,
    stamp: fn(&M) -> Time,
    draw: F,
) -> Result<Subscription, Error>
where
    M: comanip_protocol::Message,
    F: Fn(&Shared, &M) + Send + Sync + 'static,
{
    let s = shared.clone();
    let decimator = Mutex::new(Decimator::new(rate_hz));
    Ok(bus.subscribe(stream, move |r| {
        s.received.fetch_add(1, Ordering::Relaxed);
        let t = stamp(&r.message);
        if decimator
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .accept(t.as_nanos())
        {
            s.shown.fetch_add(1, Ordering::Relaxed);
            s.at(t);
            draw(&s, &r.message);
        }
    })?)
}

/// Drives a Rerun viewer (or an .rrd file, `config.save`) from the cell until `shutdown` or `duration`.
pub fn dashboard(
    bus: &Bus,
    config: &Config,
    shutdown: &Shutdown,
    duration: Option<Duration>,
) -> Result<DashboardReport, Error> {
    config.validate()?;
    let shared = Arc::new(Shared {
        rec: open_sink(config)?,
        config: config.clone(),
        received: AtomicU64::new(0),
        shown: AtomicU64::new(0),
        log_errors: AtomicU64::new(0),
        tool: Mutex::new([0.0; 3]),
        driver_mode: Mutex::new(None),
    });
    log_static_scene(&shared);
    let rate = config.max_rate_hz;
    let subscriptions = vec![
        watch(
            bus,
            &shared,
            &streams::ROBOT_STATE,
            rate,
            |m| m.header.stamp,
            robot_state,
        )?,
        watch(
            bus,
            &shared,
            &streams::SENSING_WRENCH,
            rate,
            |m| m.header.stamp,
            wrench,
        )?,
        watch(
            bus,
            &shared,
            &streams::DRIVER_STATUS,
            rate,
            |m| m.header.stamp,
            driver_status,
        )?,
        watch(
            bus,
            &shared,
            &streams::INTENT_BELIEF,
            rate,
            |m| m.header.stamp,
            belief,
        )?,
        watch(
            bus,
            &shared,
            &streams::ERGONOMICS_STATE,
            rate,
            |m| m.header.stamp,
            ergonomics,
        )?,
        watch(
            bus,
            &shared,
            &streams::PLANNER_PLAN,
            config.plan_rate_hz,
            |m| m.header.stamp,
            plan,
        )?,
        watch(bus, &shared, &streams::SIM_TRUTH, rate, |m| m.header.stamp, truth)?,
    ];
    let _alive = bus.declare_alive("dashboard")?;
    match duration {
        Some(d) => {
            shutdown.wait_timeout(d);
        }
        None => shutdown.wait(),
    }
    drop(subscriptions);
    if shared.rec.flush_with_timeout(Duration::from_secs(5)).is_err() {
        shared.log_errors.fetch_add(1, Ordering::Relaxed);
    }
    shared.rec.disconnect();
    Ok(DashboardReport {
        received: shared.received.load(Ordering::Relaxed),
        shown: shared.shown.load(Ordering::Relaxed),
        log_errors: shared.log_errors.load(Ordering::Relaxed),
    })
}

/// The dashboard as a service of the cell, until `shutdown`; prints its counts to stderr at the end.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    let report = dashboard(bus, config, shutdown, None)?;
    eprint!("{report}");
    Ok(())
}
