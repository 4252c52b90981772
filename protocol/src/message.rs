//! The [`Message`] trait and the `.msg` definitions behind every schema.

use serde::{Serialize, de::DeserializeOwned};

use crate::Validate;
use crate::type_hash::{TypeDescriptionError, TypeHash};

/// One ROS 2 message definition: its full name and `.msg` text, and the definitions its fields use.
#[derive(Debug)]
pub struct MsgDef {
    /// Full type name, `pkg/msg/Type`.
    pub name: &'static str,
    /// The `.msg` text exactly as in the package's `msg/Type.msg`.
    pub text: &'static str,
    /// Definitions of the non-primitive field types, direct dependencies only.
    pub deps: &'static [&'static MsgDef],
}

impl MsgDef {
    /// The DDS type name, `pkg::msg::dds_::Type_`.
    pub fn dds_type_name(&self) -> String {
        let mut parts = self.name.split('/');
        let pkg = parts.next().unwrap_or_default();
        let ty = parts.nth(1).unwrap_or_default();
        format!("{pkg}::msg::dds_::{ty}_")
    }

    /// The RIHS01 type hash rosidl computes for this definition ([`crate::type_hash`]).
    pub fn type_hash(&self) -> Result<TypeHash, TypeDescriptionError> {
        TypeHash::of(self)
    }
}

/// A message that travels on a comanip stream.
pub trait Message:
    Serialize + DeserializeOwned + Validate + Clone + std::fmt::Debug + Send + Sync + 'static
{
    /// The definition of this message type.
    const DEF: &'static MsgDef;

    /// Full ROS 2 type name, `pkg/msg/Type`.
    fn type_name() -> &'static str {
        Self::DEF.name
    }

    /// The DDS type name ROS 2 uses on the wire (and rmw_zenoh in its key expressions),
    /// `pkg::msg::dds_::Type_`.
    fn dds_type_name() -> String {
        Self::DEF.dds_type_name()
    }

    /// The RIHS01 type hash rosidl computes for this type ([`crate::type_hash`]).
    fn type_hash() -> Result<TypeHash, TypeDescriptionError> {
        TypeHash::of(Self::DEF)
    }

    /// The schema in the `ros2msg` format (MCAP's ros2msg encoding): see [`schema_text`].
    fn schema_text() -> String {
        schema_text(Self::DEF)
    }
}

/// The `ros2msg` schema text of a definition: its own `.msg` text, then for every dependency (transitively, each
/// once, depth first) a line of 80 `=`, a line `MSG: pkg/msg/Type` and that type's text. This is what rosbag2
/// writes into MCAP schemas, and Foxglove needs every non-primitive dependency in it.
pub fn schema_text(def: &MsgDef) -> String {
    let mut out = String::from(def.text.trim_end());
    out.push('\n');
    let mut seen: Vec<&'static str> = vec![def.name];
    let mut stack: Vec<&'static MsgDef> = def.deps.iter().rev().copied().collect();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep.name) {
            continue;
        }
        seen.push(dep.name);
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(dep.name);
        out.push('\n');
        out.push_str(dep.text.trim_end());
        out.push('\n');
        stack.extend(dep.deps.iter().rev().copied());
    }
    out
}
