//! Liveliness: a token per running service, and a watcher of services appearing and vanishing.

use std::time::Duration;

use comanip_protocol::streams;
use zenoh::Wait;
use zenoh::sample::SampleKind;

use crate::{Bus, BusError};

/// Keeps a service's liveliness token `comanip/<cell>/@alive/<service>` declared; it vanishes when this is
/// dropped, when the process dies, or when its session's lease expires.
pub struct AliveToken {
    _token: zenoh::liveliness::LivelinessToken,
    key: String,
}

impl std::fmt::Debug for AliveToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AliveToken").field("key", &self.key).finish()
    }
}

impl AliveToken {
    /// The token's key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// A service appeared or vanished.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ServiceEvent {
    /// The service's token appeared (or was there when the watcher started).
    Appeared(String),
    /// The service's token vanished.
    Vanished(String),
}

/// Keeps a liveliness watcher alive.
pub struct ServiceWatcher {
    _inner: zenoh::pubsub::Subscriber<()>,
}

impl std::fmt::Debug for ServiceWatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ServiceWatcher")
    }
}

fn service_name(key: &str) -> String {
    key.rsplit('/').next().unwrap_or(key).to_owned()
}

impl Bus {
    /// Declares that `service` is running in this cell.
    pub fn declare_alive(&self, service: &str) -> Result<AliveToken, BusError> {
        let key = streams::alive_key(self.cell(), service)?;
        let token = self
            .session()
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(|e| BusError::Declare {
                what: "liveliness token",
                key: key.clone(),
                reason: e.to_string(),
            })?;
        Ok(AliveToken { _token: token, key })
    }

    /// Calls `callback` for every service of this cell already alive and then for each that appears or vanishes.
    pub fn watch_services<F>(&self, callback: F) -> Result<ServiceWatcher, BusError>
    where
        F: Fn(ServiceEvent) + Send + Sync + 'static,
    {
        let pattern = streams::alive_pattern(self.cell())?;
        let inner = self
            .session()
            .liveliness()
            .declare_subscriber(pattern.clone())
            .history(true)
            .callback(move |sample| {
                let name = service_name(sample.key_expr().as_str());
                callback(match sample.kind() {
                    SampleKind::Put => ServiceEvent::Appeared(name),
                    SampleKind::Delete => ServiceEvent::Vanished(name),
                })
            })
            .wait()
            .map_err(|e| BusError::Declare {
                what: "liveliness subscriber",
                key: pattern,
                reason: e.to_string(),
            })?;
        Ok(ServiceWatcher { _inner: inner })
    }

    /// The services of this cell alive now (a liveliness query, waiting at most `timeout` for answers), sorted.
    pub fn alive_services(&self, timeout: Duration) -> Result<Vec<String>, BusError> {
        let pattern = streams::alive_pattern(self.cell())?;
        let replies = self
            .session()
            .liveliness()
            .get(pattern.clone())
            .timeout(timeout)
            .wait()
            .map_err(|e| BusError::Declare {
                what: "liveliness query",
                key: pattern,
                reason: e.to_string(),
            })?;
        let mut names = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                names.push(service_name(sample.key_expr().as_str()));
            }
        }
        names.sort();
        names.dedup();
        Ok(names)
    }
}
