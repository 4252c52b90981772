//! comanip intent service: which goal is the person pursuing? The recursive belief of the paper's section 3.4
//! (eq. 12, corrected) over the modes of the GP force models.
//!
//! - Subscribes [`streams::ROBOT_STATE`](comanip_protocol::streams::ROBOT_STATE) (the tool pose) and
//!   [`streams::SENSING_WRENCH`](comanip_protocol::streams::SENSING_WRENCH) (the compensated wrench).
//! - Publishes [`streams::INTENT_BELIEF`](comanip_protocol::streams::INTENT_BELIEF): one
//!   [`Belief`](comanip_protocol::msgs::Belief) per wrench sample, stamped with the wrench's time.
//!
//! [`IntentEstimator`] is the algorithm with no I/O: for each force sample it predicts every mode's force model at
//! the tool pose of the sample's instant (from a short history of robot states) and feeds the predictions to [`comanip_models::Belief::update`] (Gaussian likelihood with
//! the model's variance plus noise, log space, 3 N gate, floor). It allocates nothing per sample. [`run`] is the
//! bus wrapper; [`Config`] its settings (the file `services/intent/intent.toml` holds the defaults).
//! `examples/belief_replay.rs` replays a run's MCAP log through the estimator with other settings, offline.
//!
//! Conventions: the force models predict the force the human and the environment exert ON the tool, in the frame
//! of the model file (the base frame); sensing publishes exactly that force (the control frame, whose axes are the
//! base frame's at the tool point), so the measured force is compared with the prediction as it is, with no sign
//! change. The pose fed to a 6-D model is the position followed by the rotation vector of the orientation.
#![deny(missing_docs)]

mod config;
mod estimator;
mod node;

pub use config::{Config, ConfigError};
pub use estimator::{EstimatorError, IntentEstimator, POSE_HISTORY, Skip, UpdateOutcome, pose_vector};
pub use node::{Error, IntentCounters, run, run_counted};
