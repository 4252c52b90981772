//! RIHS01 type hashes: the `RIHS01_<sha256>` ROS 2 (Jazzy and later) puts in every topic's key expression and
//! graph token, computed as rosidl computes it (REP 2011, `rosidl_generator_type_description`).
//!
//! A message's *type description* is its fields (constants and comments do not count) and the fields of every
//! type it refers to, transitively. Each field is a name and a type: a type id from
//! `type_description_interfaces/msg/FieldType` (primitive, plus 48 for a fixed array, 96 for a bounded and 144
//! for an unbounded sequence), an array capacity, a string capacity and the nested type's full name. The hash is
//! the SHA-256 of that description written as JSON the way Python's `json.dumps` writes it with the separators
//! `", "` and `": "`, default values left out, referenced types sorted by name:
//!
//! ```text
//! {"type_description": {"type_name": "geometry_msgs/msg/Vector3", "fields": [{"name": "x", "type": {"type_id": 11,
//! "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, ...]}, "referenced_type_descriptions": []}
//! ```
//!
//! The `.msg` text is read as rosidl reads it: `char` is `uint8` and `byte` an octet, a type without a package
//! is of the message's own package, and a message without fields gets rosidl's one `uint8`
//! `structure_needs_at_least_one_member`.

use std::collections::BTreeMap;
use std::fmt;

use sha2::{Digest, Sha256};
use thiserror::Error;

use crate::MsgDef;

/// A `.msg` definition that rosidl would not accept, or whose nested types are not among its dependencies.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TypeDescriptionError {
    /// A line is not `TYPE NAME [DEFAULT]` or `TYPE NAME=VALUE`.
    #[error("{type_name}, line {line}: {problem}")]
    Syntax {
        /// The message type, `pkg/msg/Type`.
        type_name: String,
        /// 1-based line number in its `.msg` text.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// A field's type is not one of the definition's dependencies ([`MsgDef::deps`], transitively).
    #[error("{type_name}: field `{field}` has type `{nested}`, which is not among its dependencies")]
    UnknownType {
        /// The message type.
        type_name: String,
        /// The field.
        field: String,
        /// Its full type name.
        nested: String,
    },
}

/// A RIHS01 type hash: the SHA-256 of a message's type description.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TypeHash(pub [u8; 32]);

impl TypeHash {
    /// The hash of `def` as rosidl computes it.
    pub fn of(def: &MsgDef) -> Result<Self, TypeDescriptionError> {
        let json = type_description_json(def)?;
        Ok(Self(Sha256::digest(json.as_bytes()).into()))
    }

    /// Reads `RIHS01_` followed by 64 lowercase hex digits.
    pub fn parse(text: &str) -> Option<Self> {
        let hex = text.strip_prefix("RIHS01_")?;
        if hex.len() != 64
            || !hex
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Self(out))
    }
}

impl fmt::Display for TypeHash {
    /// `RIHS01_<64 lowercase hex digits>`, as in key expressions and `ros2 topic info --verbose`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("RIHS01_")?;
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl fmt::Debug for TypeHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// One field of a type description (`type_description_interfaces/msg/Field` without its default value).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDescription {
    /// Field name.
    pub name: String,
    /// `FieldType` id: the primitive's id, plus 48 (fixed array), 96 (bounded sequence) or 144 (sequence).
    pub type_id: u8,
    /// Length of a fixed array, else 0.
    pub capacity: u64,
    /// Bound of a bounded string, else 0.
    pub string_capacity: u64,
    /// Full name `pkg/msg/Type` of a nested type, else empty.
    pub nested_type_name: String,
}

/// `FieldType` ids of the primitive `.msg` types (`type_description_interfaces/msg/FieldType`).
fn primitive_id(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        // rosidl's .msg to IDL conversion maps `char` to uint8 and `byte` to octet.
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

const NESTED_TYPE: u8 = 1;
const ARRAY: u8 = 48;
const BOUNDED_SEQUENCE: u8 = 96;
const UNBOUNDED_SEQUENCE: u8 = 144;

fn is_identifier(s: &str) -> bool {
    let mut bytes = s.bytes();
    bytes.next().is_some_and(|b| b.is_ascii_alphabetic())
        && bytes.all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

/// The fields of `def`'s own `.msg` text (not of its dependencies), as rosidl describes them.
pub fn fields(def: &MsgDef) -> Result<Vec<FieldDescription>, TypeDescriptionError> {
    let package = def.name.split('/').next().unwrap_or_default();
    let mut out = Vec::new();
    for (i, raw) in def.text.lines().enumerate() {
        let syntax = |problem: String| TypeDescriptionError::Syntax {
            type_name: def.name.to_owned(),
            line: i + 1,
            problem,
        };
        let line = strip_comment(raw).trim();
        if line.is_empty() {
            continue;
        }
        let (type_token, rest) = line
            .split_once(char::is_whitespace)
            .ok_or_else(|| syntax(format!("`{line}` has a type but no name")))?;
        let rest = rest.trim_start();
        // A constant (`uint8 MODE_IDLE=0`) is no field and takes no part in the description.
        if rest.contains('=') {
            continue;
        }
        let name = rest.split_whitespace().next().unwrap_or_default();
        if !is_identifier(name) {
            return Err(syntax(format!("`{name}` is not a field name")));
        }
        out.push(field_type(type_token, package).map_err(syntax).map(|mut f| {
            f.name = name.to_owned();
            f
        })?);
    }
    if out.is_empty() {
        out.push(FieldDescription {
            name: "structure_needs_at_least_one_member".into(),
            type_id: 3,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: String::new(),
        });
    }
    Ok(out)
}

/// The line up to a `#` that is not inside a quoted default value.
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    for (i, c) in line.char_indices() {
        match (c, quote) {
            ('"' | '\'', None) => quote = Some(c),
            (c, Some(q)) if c == q => quote = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

fn bound(text: &str, what: &str) -> Result<u64, String> {
    text.parse::<u64>()
        .ok()
        .filter(|&n| n > 0)
        .ok_or_else(|| format!("{what} `{text}` is not a positive integer"))
}

/// The type of a field written `type_token` in a message of `package` (its name left empty).
fn field_type(type_token: &str, package: &str) -> Result<FieldDescription, String> {
    let (base, array) = match type_token.split_once('[') {
        Some((base, rest)) => {
            let inner = rest
                .strip_suffix(']')
                .ok_or_else(|| format!("`{type_token}`: unclosed `[`"))?;
            let array = if inner.is_empty() {
                (UNBOUNDED_SEQUENCE, 0)
            } else if let Some(max) = inner.strip_prefix("<=") {
                // rosidl's description gives a bounded sequence no capacity; only fixed arrays carry one.
                bound(max, "sequence bound")?;
                (BOUNDED_SEQUENCE, 0)
            } else {
                (ARRAY, bound(inner, "array length")?)
            };
            (base, Some(array))
        }
        None => (type_token, None),
    };
    let (mut type_id, string_capacity, nested_type_name) = if let Some((s, max)) = base.split_once("<=") {
        // FIELD_TYPE_BOUNDED_STRING, FIELD_TYPE_BOUNDED_WSTRING.
        let id = match s {
            "string" => 21,
            "wstring" => 22,
            _ => return Err(format!("`{base}`: only strings take a bound")),
        };
        (id, bound(max, "string bound")?, String::new())
    } else if let Some(id) = primitive_id(base) {
        (id, 0, String::new())
    } else {
        let (pkg, ty) = base.split_once('/').unwrap_or((package, base));
        if !is_identifier(pkg) || !is_identifier(ty) {
            return Err(format!("`{base}` is not a type"));
        }
        (NESTED_TYPE, 0, format!("{pkg}/msg/{ty}"))
    };
    let mut capacity = 0;
    if let Some((offset, n)) = array {
        type_id += offset;
        capacity = n;
    }
    Ok(FieldDescription {
        name: String::new(),
        type_id,
        capacity,
        string_capacity,
        nested_type_name,
    })
}

/// Every definition `def` depends on, transitively, by name, `def` itself included.
fn definitions(def: &MsgDef) -> BTreeMap<&'static str, &MsgDef> {
    let mut map = BTreeMap::new();
    let mut stack = vec![def];
    while let Some(d) = stack.pop() {
        if map.insert(d.name, d).is_none() {
            stack.extend(d.deps.iter().copied());
        }
    }
    map
}

fn push_json_string(out: &mut String, s: &str) {
    // Field and type names are ASCII identifiers (checked when parsed), so nothing needs escaping.
    out.push('"');
    out.push_str(s);
    out.push('"');
}

fn push_individual(out: &mut String, type_name: &str, fields: &[FieldDescription]) {
    out.push_str("{\"type_name\": ");
    push_json_string(out, type_name);
    out.push_str(", \"fields\": [");
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        push_json_string(out, &f.name);
        out.push_str(&format!(
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            f.type_id, f.capacity, f.string_capacity
        ));
        push_json_string(out, &f.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The JSON text whose SHA-256 is `def`'s RIHS01 hash (see the module documentation).
pub fn type_description_json(def: &MsgDef) -> Result<String, TypeDescriptionError> {
    let known = definitions(def);
    let mut described: BTreeMap<&str, Vec<FieldDescription>> = BTreeMap::new();
    let mut pending = vec![def.name];
    while let Some(name) = pending.pop() {
        if described.contains_key(name) {
            continue;
        }
        let Some(d) = known.get(name) else {
            // Only reached for names pushed below, which are checked first.
            continue;
        };
        let f = fields(d)?;
        for field in &f {
            if field.nested_type_name.is_empty() {
                continue;
            }
            match known.get_key_value(field.nested_type_name.as_str()) {
                Some((&nested, _)) => pending.push(nested),
                None => {
                    return Err(TypeDescriptionError::UnknownType {
                        type_name: d.name.to_owned(),
                        field: field.name.clone(),
                        nested: field.nested_type_name.clone(),
                    });
                }
            }
        }
        described.insert(name, f);
    }
    let mut out = String::with_capacity(1024);
    out.push_str("{\"type_description\": ");
    push_individual(
        &mut out,
        def.name,
        described.get(def.name).map_or(&[][..], |f| f.as_slice()),
    );
    out.push_str(", \"referenced_type_descriptions\": [");
    // BTreeMap iterates in byte order of the names, which is Python's `sorted` on ASCII strings.
    let referenced = described.iter().filter(|(name, _)| **name != def.name);
    for (i, (name, f)) in referenced.enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        push_individual(&mut out, name, f);
    }
    out.push_str("]}");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    static PLAIN: MsgDef = MsgDef {
        name: "pkg/msg/Plain",
        text: "# comment\nuint8 A=1\nstring B=\"x#y\"\nfloat64[6] mass\nstring<=8[<=3] names # trailing\n\
               char c\nbyte b\nOther other\nother_pkg/Thing[] things\n",
        deps: &[],
    };

    #[test]
    fn fields_follow_rosidl() {
        let f = fields(&PLAIN).unwrap();
        let summary: Vec<_> = f
            .iter()
            .map(|f| {
                (
                    f.name.as_str(),
                    f.type_id,
                    f.capacity,
                    f.string_capacity,
                    f.nested_type_name.as_str(),
                )
            })
            .collect();
        assert_eq!(
            summary,
            vec![
                ("mass", 59, 6, 0, ""),
                ("names", 117, 0, 8, ""),
                ("c", 3, 0, 0, ""),
                ("b", 16, 0, 0, ""),
                ("other", 1, 0, 0, "pkg/msg/Other"),
                ("things", 145, 0, 0, "other_pkg/msg/Thing"),
            ]
        );
        // Its nested types are not among its (empty) dependencies.
        assert!(matches!(
            type_description_json(&PLAIN),
            Err(TypeDescriptionError::UnknownType { .. })
        ));
    }

    #[test]
    fn an_empty_message_gets_rosidls_placeholder_field() {
        static EMPTY: MsgDef = MsgDef {
            name: "pkg/msg/Empty",
            text: "# nothing\n",
            deps: &[],
        };
        assert_eq!(
            type_description_json(&EMPTY).unwrap(),
            "{\"type_description\": {\"type_name\": \"pkg/msg/Empty\", \"fields\": [{\"name\": \
             \"structure_needs_at_least_one_member\", \"type\": {\"type_id\": 3, \"capacity\": 0, \
             \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \"referenced_type_descriptions\": []}"
        );
    }

    #[test]
    fn bad_lines_are_errors_naming_the_line() {
        for text in [
            "float64",
            "float64[ x",
            "float64[0] x",
            "9type x",
            "float64 9x",
            "int32<=4 x",
        ] {
            let def = MsgDef {
                name: "pkg/msg/Bad",
                text,
                deps: &[],
            };
            let err = fields(&def).unwrap_err();
            assert!(
                err.to_string().starts_with("pkg/msg/Bad, line 1:"),
                "{text}: {err}"
            );
        }
    }

    #[test]
    fn the_hash_text_round_trips() {
        let hash = TypeHash([0xab; 32]);
        let text = hash.to_string();
        assert_eq!(text.len(), 7 + 64);
        assert_eq!(TypeHash::parse(&text), Some(hash));
        assert_eq!(TypeHash::parse(&text[1..]), None);
        assert_eq!(TypeHash::parse(&text.to_uppercase()), None);
    }
}
