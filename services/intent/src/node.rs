//! The bus wrapper: robot/state and sensing/wrench in, intent/belief out, one belief per wrench sample.

use std::time::Duration;

use comanip_bus::{Bus, BusError, Shutdown};
use comanip_models::{GpError, ModelSet};
use comanip_protocol::msgs::Belief as BeliefMsg;
use comanip_protocol::ros::Header;
use comanip_protocol::streams;

use crate::config::{Config, ConfigError};
use crate::estimator::{EstimatorError, IntentEstimator, Skip, UpdateOutcome, pose_vector};

/// Why the intent service could not start.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The model file could not be loaded.
    #[error("intent model `{path}`: {source}")]
    Model {
        /// The model file.
        path: String,
        /// Why.
        source: GpError,
    },
    /// The models do not make a belief (no mode, bad dimensions).
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    /// Subscribing or publishing could not be set up.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// What the service did, returned by [`run_counted`] when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct IntentCounters {
    /// Wrench samples received.
    pub wrench_samples: u64,
    /// Samples that updated the belief.
    pub updates: u64,
    /// Samples below the force gate.
    pub below_gate: u64,
    /// Samples before any robot state.
    pub no_state: u64,
    /// Samples with a stale robot state.
    pub stale_state: u64,
    /// Samples where a model predicted a non-finite value.
    pub bad_prediction: u64,
    /// Beliefs published.
    pub published: u64,
    /// Beliefs the bus refused (invalid or put failed).
    pub publish_failures: u64,
}

/// Runs the intent service until `shutdown` is triggered (blocking; give it a thread).
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<(), Error> {
    run_counted(bus, config, shutdown).map(|_| ())
}

/// Like [`run`], returning the counters when it stops.
pub fn run_counted(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<IntentCounters, Error> {
    config.validate()?;
    let set = ModelSet::load(&config.model).map_err(|source| Error::Model {
        path: config.model.display().to_string(),
        source,
    })?;
    let mut estimator = IntentEstimator::from_model_set(
        &set,
        config.belief_settings(),
        config.include_model_noise,
        config.max_state_age_s,
    )?;
    let _alive = bus.declare_alive("intent")?;

    // Both streams queue; before each force sample every state received so far goes into the pose history, so
    // the sample is matched with the pose of its own instant even when the loop runs behind.
    let states = bus.channel(&streams::ROBOT_STATE, 4096)?;
    let wrenches = bus.channel(&streams::SENSING_WRENCH, 4096)?;
    let mut publisher = bus.publisher(&streams::INTENT_BELIEF)?;

    let n = estimator.modes();
    let mut msg = BeliefMsg {
        header: Header::new(Default::default(), set.frame()),
        modes: estimator.names().to_vec(),
        probabilities: vec![1.0 / n as f64; n],
        log_likelihoods: vec![0.0; n],
        updated: false,
    };
    let mut counters = IntentCounters::default();
    let timeout = Duration::from_secs_f64(config.poll_timeout_s);
    while !shutdown.is_triggered() {
        let Some(sample) = wrenches.recv_timeout(timeout) else {
            continue;
        };
        counters.wrench_samples += 1;
        while let Some(s) = states.try_recv() {
            estimator.observe_state(s.message.header.stamp.as_nanos(), &pose_vector(&s.message.pose));
        }
        let stamp = sample.message.header.stamp;
        let outcome = estimator.observe_wrench(stamp.as_nanos(), &sample.message.wrench.to_array());
        match outcome {
            UpdateOutcome::Updated => counters.updates += 1,
            UpdateOutcome::Skipped(Skip::BelowGate) => counters.below_gate += 1,
            UpdateOutcome::Skipped(Skip::NoState) => counters.no_state += 1,
            UpdateOutcome::Skipped(Skip::StaleState) => counters.stale_state += 1,
            UpdateOutcome::Skipped(Skip::BadPrediction) => counters.bad_prediction += 1,
        }
        msg.header.stamp = stamp;
        estimator.probabilities_into(&mut msg.probabilities);
        msg.log_likelihoods.copy_from_slice(estimator.log_likelihoods());
        msg.updated = outcome.updated();
        match publisher.put(&msg) {
            Ok(()) => counters.published += 1,
            Err(_) => counters.publish_failures += 1,
        }
    }
    Ok(counters)
}
