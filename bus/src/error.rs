//! The bus's error type.

use thiserror::Error;

/// What can go wrong on the bus. Decode failures of received samples are not errors: they are counted in
/// [`crate::SubscriberStats`] and the sample is dropped.
#[derive(Debug, Error)]
pub enum BusError {
    /// The zenoh configuration is invalid; names the key or file.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// The session could not be opened (for example a listen endpoint is taken).
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
    /// A cell or service name is not a plain key chunk.
    #[error(transparent)]
    BadName(#[from] comanip_protocol::streams::BadCellName),
    /// The ROS 2 mode cannot name a stream: the cell name is no ROS 2 name, the domain is out of range.
    #[error(transparent)]
    Ros(#[from] comanip_protocol::streams::RosKeyError),
    /// The ROS domain id is out of range.
    #[error(transparent)]
    RosDomain(#[from] comanip_protocol::rmw::BadDomain),
    /// Declaring a publisher, subscriber or token failed.
    #[error("cannot declare {what} on `{key}`: {reason}")]
    Declare {
        /// Publisher, subscriber, token, ...
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// The message failed validation and was not sent.
    #[error("not sent: {0}")]
    Invalid(#[from] comanip_protocol::ValidationError),
    /// Zenoh refused the sample.
    #[error("publishing on `{key}` failed: {reason}")]
    Put {
        /// Key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
}
