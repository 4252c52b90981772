//! The bus's ROS 2 mode (`--ros-domain N`): a node in the ROS graph, and a graph token for each of its
//! publishers and subscriptions, as rmw_zenoh declares them ([`comanip_protocol::rmw`]).
//!
//! The node is `/comanip/<cell>/comanip_<zid>` (one per session, so several processes of a cell are distinct
//! nodes); its tokens live as long as the bus, each endpoint's as long as its publisher or subscription.

use std::sync::atomic::{AtomicU64, Ordering};

use comanip_protocol::rmw::{self, Endpoint, EndpointKind, Node};
use comanip_protocol::{StreamInfo, streams};
use zenoh::liveliness::LivelinessToken;
use zenoh::{Session, Wait};

use crate::BusError;

/// Ids of nodes and entities, unique in the process (and so within each of its sessions), as rmw_zenoh numbers
/// them within its context.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// The ROS side of a bus in ROS mode: its node and the node's token.
pub(crate) struct RosNode {
    node: Node,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode").field("node", &self.node).finish()
    }
}

fn declare(session: &Session, key: String, what: &'static str) -> Result<LivelinessToken, BusError> {
    session
        .liveliness()
        .declare_token(key.clone())
        .wait()
        .map_err(|e| BusError::Declare {
            what,
            key,
            reason: e.to_string(),
        })
}

impl RosNode {
    /// Declares the node of `session` in `cell` on `domain` (both checked).
    pub(crate) fn declare(session: &Session, cell: &str, domain: u32) -> Result<Self, BusError> {
        rmw::check_domain(domain)?;
        streams::check_ros_cell(cell)?;
        let zid = session.zid().to_string();
        let node = Node {
            domain,
            name: format!("comanip_{zid}"),
            zid,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            namespace: rmw::namespace(cell),
        };
        let token = declare(session, rmw::node_token(&node), "ROS node token")?;
        Ok(Self { node, _token: token })
    }

    /// The domain id.
    pub(crate) fn domain(&self) -> u32 {
        self.node.domain
    }

    /// The node.
    pub(crate) fn node(&self) -> &Node {
        &self.node
    }

    /// Declares the graph token of a publisher or subscription of `info` on the absolute ROS topic `topic`.
    pub(crate) fn endpoint(
        &self,
        session: &Session,
        topic: String,
        info: &StreamInfo,
        kind: EndpointKind,
    ) -> Result<LivelinessToken, BusError> {
        let type_hash = info.def.type_hash().map_err(streams::RosKeyError::from)?;
        let endpoint = Endpoint {
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            kind,
            topic,
            dds_type: info.def.dds_type_name(),
            type_hash: type_hash.to_string(),
            // Publishers that block rather than drop are rmw_zenoh's KEEP_ALL; the rest keep the last samples.
            qos: if info.qos.drop_when_congested {
                rmw::QOS_DEFAULT
            } else {
                rmw::QOS_KEEP_ALL
            }
            .to_owned(),
        };
        declare(
            session,
            rmw::endpoint_token(&self.node, &endpoint),
            "ROS graph token",
        )
    }
}
