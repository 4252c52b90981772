//! The bus wrapper: robot/state and sensing/wrench in, ergonomics/state out at the configured rate.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use comanip_bus::{Bus, BusError, Shutdown};
use comanip_protocol::msgs::Ergonomics;
use comanip_protocol::ros::{Header, Point};
use comanip_protocol::streams;

use crate::config::{Config, ConfigError};
use crate::evaluator::{ArmEvaluator, Decimator};

/// A force on the tool (N) and its stamp, ns.
type StampedForce = (u64, [f64; 3]);

/// Why the ergonomics service could not start.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Subscribing or publishing could not be set up.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// What the service did, returned by [`run_counted`] when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ErgonomicsCounters {
    /// Robot states received.
    pub states: u64,
    /// Messages published.
    pub published: u64,
    /// Published with the tool out of reach.
    pub out_of_reach: u64,
    /// Published with zero force because no wrench or only a stale one was at hand.
    pub stale_wrench: u64,
    /// Messages the bus refused.
    pub publish_failures: u64,
}

/// Runs the ergonomics service until `shutdown` is triggered (blocking; give it a thread).
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    run_counted(bus, config, shutdown).map(|_| ())
}

/// Like [`run`], returning the counters when it stops.
pub fn run_counted(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<ErgonomicsCounters, Error> {
    config.validate()?;
    let evaluator = ArmEvaluator::new(config.arm(), config.torque_weights);
    let mut decimator = Decimator::new(config.rate_hz);
    let max_age_ns = (config.max_wrench_age_s * 1e9) as u64;
    let _alive = bus.declare_alive("ergonomics")?;

    let latest_force: Arc<Mutex<Option<StampedForce>>> = Arc::new(Mutex::new(None));
    let slot = latest_force.clone();
    let _wrench = bus.subscribe(&streams::SENSING_WRENCH, move |s| {
        let stamp = s.message.header.stamp.as_nanos();
        let f = s.message.wrench.force.to_array();
        *slot.lock().unwrap_or_else(PoisonError::into_inner) = Some((stamp, f));
    })?;
    let states = bus.channel(&streams::ROBOT_STATE, 4096)?;
    let mut publisher = bus.publisher(&streams::ERGONOMICS_STATE)?;

    let mut msg = Ergonomics {
        header: Header::new(Default::default(), "base"),
        ..Ergonomics::default()
    };
    let mut counters = ErgonomicsCounters::default();
    let timeout = Duration::from_secs_f64(config.poll_timeout_s);
    while !shutdown.is_triggered() {
        let Some(sample) = states.recv_timeout(timeout) else {
            continue;
        };
        counters.states += 1;
        let stamp = sample.message.header.stamp;
        if !decimator.due(stamp.as_nanos()) {
            continue;
        }
        let force = match *latest_force.lock().unwrap_or_else(PoisonError::into_inner) {
            // A wrench newer than the state is fine: the state waited in the queue while the wrench slot moved on.
            Some((t, f)) if stamp.as_nanos().saturating_sub(t) <= max_age_ns => f,
            _ => {
                counters.stale_wrench += 1;
                [0.0; 3]
            }
        };
        let tool = sample.message.pose.position.to_array();
        let s = evaluator.evaluate(&tool, &force);
        msg.header.stamp = stamp;
        msg.joint_angles = s.joint_angles;
        msg.joint_torques = s.joint_torques;
        msg.manipulability = s.manipulability;
        msg.cost = s.cost;
        msg.shoulder = Point::from_array(s.shoulder);
        msg.elbow = Point::from_array(s.elbow);
        msg.hand = Point::from_array(s.hand);
        msg.reachable = s.reachable;
        if !s.reachable {
            counters.out_of_reach += 1;
        }
        match publisher.put(&msg) {
            Ok(()) => counters.published += 1,
            Err(_) => counters.publish_failures += 1,
        }
    }
    Ok(counters)
}
