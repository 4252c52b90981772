//! The ROS 2 graph as rmw_zenoh (the Zenoh RMW of ROS 2 Jazzy and later) writes it: names, liveliness tokens and
//! the QoS text in them. Pure formatting; the bus declares the tokens ([`crate::streams`] builds the topic keys).
//!
//! A node, publisher or subscription is visible to `ros2 node list` / `ros2 topic list` while its liveliness
//! token is declared (rmw_zenoh_cpp, `liveliness_utils.cpp`):
//!
//! ```text
//! @ros2_lv/<domain>/<zid>/<node id>/<entity id>/NN/<enclave>/<namespace>/<node>
//! @ros2_lv/<domain>/<zid>/<node id>/<entity id>/MP|MS/<enclave>/<namespace>/<node>/<topic>/<type>/<hash>/<qos>
//! ```
//!
//! where every `/` inside a name is written `%` (the enclave `/` and an empty namespace are `%`), the type is the
//! DDS name `pkg::msg::dds_::Type_` and the QoS text leaves out what equals rmw's default profile.
//!
//! ```
//! use comanip_protocol::rmw::{self, Node};
//! let node = Node {
//!     domain: 0,
//!     zid: "a1b2".into(),
//!     id: 0,
//!     namespace: rmw::namespace("cell1"),
//!     name: "comanip".into(),
//! };
//! assert_eq!(rmw::node_token(&node), "@ros2_lv/0/a1b2/0/0/NN/%/%comanip%cell1/comanip");
//! ```

use thiserror::Error;

/// First chunk of every graph token.
pub const ADMIN_SPACE: &str = "@ros2_lv";
/// Largest ROS domain id (the DDS port mapping that ROS 2 keeps for every RMW allows 0 to 232).
pub const MAX_DOMAIN_ID: u32 = 232;
/// rmw_zenoh's QoS text of rmw's default profile (reliable, volatile, keep last 10, no deadline, lifespan or
/// lease): every field left out.
pub const QOS_DEFAULT: &str = "::,:,:,:,,";
/// The QoS text of the default profile with history KEEP_ALL (rmw's enum value 2): for streams whose publisher
/// blocks rather than drops.
pub const QOS_KEEP_ALL: &str = "::2,:,:,:,,";

/// A name that ROS 2 refuses as a namespace token or node name.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "{what} `{name}` is no valid ROS 2 name (needed with --ros-domain): use ASCII letters, digits and `_`, \
     not starting with a digit"
)]
pub struct BadRosName {
    /// What the name is for ("cell name", "node name").
    pub what: &'static str,
    /// The name.
    pub name: String,
}

/// A domain id outside `0..=MAX_DOMAIN_ID`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("ROS domain id {0} is outside 0..={MAX_DOMAIN_ID} (--ros-domain, COMANIP_ROS_DOMAIN)")]
pub struct BadDomain(pub u32);

/// Checks `domain` against ROS 2's range.
pub fn check_domain(domain: u32) -> Result<(), BadDomain> {
    if domain <= MAX_DOMAIN_ID {
        Ok(())
    } else {
        Err(BadDomain(domain))
    }
}

/// Checks that `name` is one token of a ROS 2 name (rmw's `rmw_validate_namespace` and
/// `rmw_validate_node_name`: ASCII letters, digits and `_`, not starting with a digit, at most 255 bytes).
pub fn check_name(what: &'static str, name: &str) -> Result<(), BadRosName> {
    let ok = !name.is_empty()
        && name.len() <= 255
        && !name.as_bytes()[0].is_ascii_digit()
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(BadRosName {
            what,
            name: name.to_owned(),
        })
    }
}

/// The ROS namespace of a cell's nodes, `/comanip/<cell>`.
pub fn namespace(cell: &str) -> String {
    format!("/{}/{cell}", crate::streams::PREFIX)
}

/// A name with every `/` written `%`, as in graph tokens.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// A ROS node as the graph sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Node {
    /// ROS domain id.
    pub domain: u32,
    /// The zenoh session id, as zenoh prints it.
    pub zid: String,
    /// The node's id within its session.
    pub id: u64,
    /// Absolute namespace, such as `/comanip/cell1`.
    pub namespace: String,
    /// Node name.
    pub name: String,
}

/// What a graph entity below a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndpointKind {
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl EndpointKind {
    fn code(self) -> &'static str {
        match self {
            EndpointKind::Publisher => "MP",
            EndpointKind::Subscription => "MS",
        }
    }
}

/// A publisher or subscription of a node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// Its id within the session (unique among the session's nodes and entities).
    pub id: u64,
    /// Publisher or subscription.
    pub kind: EndpointKind,
    /// Absolute topic name, such as `/comanip/cell1/ft/raw`.
    pub topic: String,
    /// DDS type name, `pkg::msg::dds_::Type_`.
    pub dds_type: String,
    /// `RIHS01_...`.
    pub type_hash: String,
    /// rmw_zenoh's QoS text ([`QOS_DEFAULT`], [`QOS_KEEP_ALL`]).
    pub qos: String,
}

fn node_prefix(node: &Node, entity_id: u64, code: &str) -> String {
    let namespace = if node.namespace == "/" {
        "%".to_owned()
    } else {
        mangle(&node.namespace)
    };
    // The enclave is rcl's default, `/`.
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{code}/%/{namespace}/{}",
        node.domain,
        node.zid,
        node.id,
        mangle(&node.name)
    )
}

/// The liveliness token of `node`.
pub fn node_token(node: &Node) -> String {
    node_prefix(node, node.id, "NN")
}

/// The liveliness token of `endpoint` of `node`.
pub fn endpoint_token(node: &Node, endpoint: &Endpoint) -> String {
    format!(
        "{}/{}/{}/{}/{}",
        node_prefix(node, endpoint.id, endpoint.kind.code()),
        mangle(&endpoint.topic),
        mangle(&endpoint.dds_type),
        endpoint.type_hash,
        endpoint.qos
    )
}

/// A graph token read back: its node and, for a publisher or subscription, the endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GraphEntity {
    /// The node.
    pub node: Node,
    /// The endpoint, `None` for the node's own token.
    pub endpoint: Option<Endpoint>,
}

/// Reads a node, publisher or subscription token (services and clients, `SS`/`SC`, give `None`, as does
/// anything that is not rmw_zenoh's format).
pub fn parse_token(key: &str) -> Option<GraphEntity> {
    let parts: Vec<&str> = key.split('/').collect();
    if parts.len() < 9 || parts[0] != ADMIN_SPACE || parts.iter().any(|p| p.is_empty()) {
        return None;
    }
    let demangle = |s: &str| s.replace('%', "/");
    let node = Node {
        domain: parts[1].parse().ok()?,
        zid: parts[2].to_owned(),
        id: parts[3].parse().ok()?,
        namespace: demangle(parts[7]),
        name: demangle(parts[8]),
    };
    let id: u64 = parts[4].parse().ok()?;
    let kind = match parts[5] {
        "NN" => return (parts.len() == 9).then_some(GraphEntity { node, endpoint: None }),
        "MP" => EndpointKind::Publisher,
        "MS" => EndpointKind::Subscription,
        _ => return None,
    };
    if parts.len() < 13 {
        return None;
    }
    Some(GraphEntity {
        node,
        endpoint: Some(Endpoint {
            id,
            kind,
            topic: demangle(parts[9]),
            dds_type: demangle(parts[10]),
            type_hash: parts[11].to_owned(),
            qos: parts[12].to_owned(),
        }),
    })
}

/// The ROS type name (`pkg/msg/Type`) of a DDS type name (`pkg::msg::dds_::Type_`), as `ros2 topic list -t`
/// shows it; `None` for any other form.
pub fn ros_type_name(dds_type: &str) -> Option<String> {
    let (pkg, rest) = dds_type.split_once("::msg::dds_::")?;
    let ty = rest.strip_suffix('_')?;
    (!pkg.is_empty() && !ty.is_empty()).then(|| format!("{pkg}/msg/{ty}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> Node {
        Node {
            domain: 3,
            zid: "f00d".into(),
            id: 2,
            namespace: namespace("cell1"),
            name: "comanip_f00d".into(),
        }
    }

    #[test]
    fn tokens_have_rmw_zenohs_shape_and_read_back() {
        let endpoint = Endpoint {
            id: 5,
            kind: EndpointKind::Publisher,
            topic: "/comanip/cell1/ft/raw".into(),
            dds_type: "geometry_msgs::msg::dds_::WrenchStamped_".into(),
            type_hash: format!("RIHS01_{}", "0".repeat(64)),
            qos: QOS_DEFAULT.into(),
        };
        let token = endpoint_token(&node(), &endpoint);
        assert_eq!(
            token,
            format!(
                "@ros2_lv/3/f00d/2/5/MP/%/%comanip%cell1/comanip_f00d/%comanip%cell1%ft%raw/\
                 geometry_msgs::msg::dds_::WrenchStamped_/RIHS01_{}/::,:,:,:,,",
                "0".repeat(64)
            )
        );
        assert_eq!(
            parse_token(&token),
            Some(GraphEntity {
                node: node(),
                endpoint: Some(endpoint)
            })
        );
        let n = node_token(&node());
        assert_eq!(n, "@ros2_lv/3/f00d/2/2/NN/%/%comanip%cell1/comanip_f00d");
        assert_eq!(
            parse_token(&n),
            Some(GraphEntity {
                node: node(),
                endpoint: None
            })
        );
        assert_eq!(parse_token("@ros2_lv/3/f00d/2/2/SS/%/%/n/%srv/t/h/q"), None);
        assert_eq!(parse_token("comanip/cell1/@alive/driver"), None);
    }

    #[test]
    fn names_follow_ros_rules() {
        assert!(check_name("cell name", "cell_1").is_ok());
        for bad in ["", "cell-1", "1cell", "a/b", "ce ll", "é"] {
            let err = check_name("cell name", bad).unwrap_err();
            assert!(err.to_string().contains("no valid ROS 2 name"), "{bad}: {err}");
        }
        assert!(check_domain(232).is_ok());
        assert_eq!(
            check_domain(233).unwrap_err().to_string(),
            "ROS domain id 233 is outside 0..=232 (--ros-domain, COMANIP_ROS_DOMAIN)"
        );
        assert_eq!(
            ros_type_name("geometry_msgs::msg::dds_::WrenchStamped_").as_deref(),
            Some("geometry_msgs/msg/WrenchStamped")
        );
        assert_eq!(ros_type_name("WrenchStamped"), None);
    }
}
