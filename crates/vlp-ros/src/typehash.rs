//! REP-2016 type hashes (`RIHS01_` + 64 hex digits) computed from `ros2msg`
//! definitions, as `rosidl_generator_type_description` computes them: the
//! type's description (its fields, and those of every type it uses,
//! sorted by name) as canonical JSON, then SHA-256.
//!
//! `rmw_zenoh` puts the hash in every topic and service key, and a C++
//! node only hears a publisher whose hash equals its own: a wrong hash is
//! silence, not an error. So the hash is computed from the same text that
//! [`crate::Message::DEFINITION`] gives rosbag2, and tested against the
//! hashes ROS 2 Jazzy installs.
//!
//! Only fields count: constants and default values do not change a hash.
//! A bare type name (`Pose pose`) is in the package of the section it
//! appears in. A type with no fields gets rosidl's placeholder member
//! `uint8 structure_needs_at_least_one_member`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

/// A definition that cannot be hashed; names the type and the line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TypeHashError {
    /// A line that is not `type name [default]` or a constant.
    #[error("{type_name}: line {line:?}: {reason}")]
    Line {
        /// The type whose section holds the line.
        type_name: String,
        /// The line.
        line: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A field's type has no `MSG:` section in the definition.
    #[error("{type_name}: uses {missing}, which the definition does not define")]
    Missing {
        /// The type with the field.
        type_name: String,
        /// The type it uses.
        missing: String,
    },
    /// A type name that is not `package/Type` or `package/msg/Type`.
    #[error("type name {0:?} is not package/Type or package/msg/Type")]
    Name(String),
}

// type_description_interfaces/msg/FieldType ids.
const NESTED: u8 = 1;
const UINT8: u8 = 3;
const STRING: u8 = 17;
const WSTRING: u8 = 18;
const BOUNDED_STRING: u8 = 21;
const BOUNDED_WSTRING: u8 = 22;
const ARRAY: u8 = 48;
const BOUNDED_SEQUENCE: u8 = 96;
const UNBOUNDED_SEQUENCE: u8 = 144;

fn primitive(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        // rosidl maps the .msg `char` to IDL uint8.
        "uint8" | "char" => UINT8,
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
        "string" => STRING,
        "wstring" => WSTRING,
        _ => return None,
    })
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct FieldType {
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct Field {
    name: String,
    field_type: FieldType,
}

/// One type's fields, by its full name (`package/msg/Type`).
type Types = BTreeMap<String, Vec<Field>>;

/// `package/Type` or `package/msg/Type` as `package/msg/Type`.
fn full_name(name: &str) -> Result<String, TypeHashError> {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [package, ty] if !package.is_empty() && !ty.is_empty() => Ok(format!("{package}/msg/{ty}")),
        [package, kind, ty] if !package.is_empty() && !kind.is_empty() && !ty.is_empty() => Ok(name.to_owned()),
        _ => Err(TypeHashError::Name(name.to_owned())),
    }
}

fn package_of(full: &str) -> &str {
    full.split('/').next().unwrap_or_default()
}

fn parse_field(type_name: &str, line: &str) -> Result<Option<Field>, TypeHashError> {
    let bad = |reason: &str| TypeHashError::Line {
        type_name: type_name.to_owned(),
        line: line.to_owned(),
        reason: reason.to_owned(),
    };
    let code = line.split('#').next().unwrap_or_default().trim();
    if code.is_empty() {
        return Ok(None);
    }
    let mut tokens = code.split_whitespace();
    let (Some(ty), Some(name)) = (tokens.next(), tokens.next()) else {
        return Err(bad("a field is `type name`"));
    };
    // A constant (`uint8 ARROW=0`, `int32 X = 1`) is not part of the hash.
    if name.contains('=') || tokens.next().is_some_and(|t| t.starts_with('=')) {
        return Ok(None);
    }
    let (base, array) = match ty.find('[') {
        Some(i) => {
            let inner = ty[i..]
                .strip_prefix('[')
                .and_then(|s| s.strip_suffix(']'))
                .ok_or_else(|| bad("an array is T[], T[N] or T[<=N]"))?;
            let size = |s: &str| s.parse::<u64>().map_err(|_| bad("an array size is a whole number"));
            let array = if inner.is_empty() {
                (UNBOUNDED_SEQUENCE, 0)
            } else if let Some(n) = inner.strip_prefix("<=") {
                (BOUNDED_SEQUENCE, size(n)?)
            } else {
                (ARRAY, size(inner)?)
            };
            (&ty[..i], Some(array))
        }
        None => (ty, None),
    };
    let mut field_type = if let Some((s, n)) = base.split_once("<=") {
        let id = match s {
            "string" => BOUNDED_STRING,
            "wstring" => BOUNDED_WSTRING,
            _ => return Err(bad("only strings have a bound")),
        };
        FieldType {
            type_id: id,
            capacity: 0,
            string_capacity: n.parse().map_err(|_| bad("a string bound is a whole number"))?,
            nested_type_name: String::new(),
        }
    } else if let Some(id) = primitive(base) {
        FieldType {
            type_id: id,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: String::new(),
        }
    } else {
        let nested = if base.contains('/') {
            full_name(base)?
        } else {
            format!("{}/msg/{base}", package_of(type_name))
        };
        FieldType {
            type_id: NESTED,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: nested,
        }
    };
    if let Some((offset, capacity)) = array {
        field_type.type_id += offset;
        field_type.capacity = capacity;
    }
    Ok(Some(Field {
        name: name.to_owned(),
        field_type,
    }))
}

/// The types of a definition: the first section is `type_name`, each later
/// one starts with `MSG: package/Type`.
fn parse(type_name: &str, definition: &str) -> Result<Types, TypeHashError> {
    let mut types = Types::new();
    let mut current = full_name(type_name)?;
    let mut fields = Vec::new();
    for line in definition.lines() {
        let trimmed = line.trim();
        if trimmed.len() >= 3 && trimmed.bytes().all(|b| b == b'=') {
            continue;
        }
        if let Some(name) = trimmed.strip_prefix("MSG:") {
            types.insert(
                std::mem::replace(&mut current, full_name(name.trim())?),
                std::mem::take(&mut fields),
            );
            continue;
        }
        if let Some(f) = parse_field(&current, line)? {
            fields.push(f);
        }
    }
    types.insert(current, fields);
    Ok(types)
}

/// The hash of a type, given the types it may use.
fn hash_of(top: &str, types: &Types) -> Result<String, TypeHashError> {
    // The closure of the types `top` uses, found breadth-first.
    let mut used = BTreeMap::new();
    let mut queue = vec![top.to_owned()];
    while let Some(name) = queue.pop() {
        let fields = types.get(&name).ok_or_else(|| TypeHashError::Missing {
            type_name: top.to_owned(),
            missing: name.clone(),
        })?;
        for f in fields {
            let n = &f.field_type.nested_type_name;
            if !n.is_empty() && n != top && !used.contains_key(n) && !queue.contains(n) {
                queue.push(n.clone());
            }
        }
        if name != top {
            used.insert(name, fields);
        }
    }
    let top_fields = types.get(top).ok_or_else(|| TypeHashError::Missing {
        type_name: top.to_owned(),
        missing: top.to_owned(),
    })?;
    let mut json = String::from("{\"type_description\": ");
    write_type(&mut json, top, top_fields);
    json.push_str(", \"referenced_type_descriptions\": [");
    // BTreeMap: sorted by name, as rosidl sorts them.
    for (i, (name, fields)) in used.iter().enumerate() {
        if i > 0 {
            json.push_str(", ");
        }
        write_type(&mut json, name, fields);
    }
    json.push_str("]}");
    let mut out = String::with_capacity(71);
    out.push_str("RIHS01_");
    for b in Sha256::digest(json.as_bytes()) {
        let _ = write!(out, "{b:02x}");
    }
    Ok(out)
}

fn placeholder() -> Field {
    Field {
        name: "structure_needs_at_least_one_member".to_owned(),
        field_type: FieldType {
            type_id: UINT8,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: String::new(),
        },
    }
}

fn write_type(out: &mut String, name: &str, fields: &[Field]) {
    out.push_str("{\"type_name\": ");
    write_str(out, name);
    out.push_str(", \"fields\": [");
    let holder = [placeholder()];
    let fields = if fields.is_empty() { &holder[..] } else { fields };
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let t = &f.field_type;
        out.push_str("{\"name\": ");
        write_str(out, &f.name);
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            t.type_id, t.capacity, t.string_capacity
        );
        write_str(out, &t.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// A JSON string as Python's `json.dumps(ensure_ascii=True)` writes it.
fn write_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c.is_ascii() && (c as u32) >= 0x20 => out.push(c),
            c => {
                let mut units = [0u16; 2];
                for u in c.encode_utf16(&mut units) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
        }
    }
    out.push('"');
}

/// The REP-2016 hash of message `type_name` (`package/msg/Type`) from its
/// `ros2msg` definition with the definitions of the types it uses.
pub fn message_hash(type_name: &str, definition: &str) -> Result<String, TypeHashError> {
    let types = parse(type_name, definition)?;
    hash_of(&full_name(type_name)?, &types)
}

/// `builtin_interfaces/Time` and `service_msgs/ServiceEventInfo` (Jazzy),
/// which every service's event type uses.
const SERVICE_EVENT_INFO: &str = "uint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n\
================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

/// The REP-2016 hash of service `service` (`package/srv/Name`): `request`
/// and `response` are the two halves of the `.srv` (each a `ros2msg`
/// definition with the types it uses). As rosidl does, the service is
/// described as a type with `request_message`, `response_message` and
/// `event_message` fields, the event holding `service_msgs/ServiceEventInfo`
/// and at most one request and one response.
pub fn service_hash(service: &str, request: &str, response: &str) -> Result<String, TypeHashError> {
    if service.split('/').count() != 3 {
        return Err(TypeHashError::Name(service.to_owned()));
    }
    let (req, resp, event) = (
        format!("{service}_Request"),
        format!("{service}_Response"),
        format!("{service}_Event"),
    );
    let mut types = parse(&req, request)?;
    types.extend(parse(&resp, response)?);
    types.extend(parse("service_msgs/msg/ServiceEventInfo", SERVICE_EVENT_INFO)?);
    let nested = |name: &str, ty: &str, id: u8, capacity: u64| Field {
        name: name.to_owned(),
        field_type: FieldType {
            type_id: id,
            capacity,
            string_capacity: 0,
            nested_type_name: ty.to_owned(),
        },
    };
    types.insert(
        event.clone(),
        vec![
            nested("info", "service_msgs/msg/ServiceEventInfo", NESTED, 0),
            nested("request", &req, NESTED + BOUNDED_SEQUENCE, 1),
            nested("response", &resp, NESTED + BOUNDED_SEQUENCE, 1),
        ],
    );
    types.insert(
        service.to_owned(),
        vec![
            nested("request_message", &req, NESTED, 0),
            nested("response_message", &resp, NESTED, 0),
            nested("event_message", &event, NESTED, 0),
        ],
    );
    hash_of(service, &types)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use crate::Message;
    use crate::msg;

    // The hashes ROS 2 Jazzy installs in share/<package>/msg/<Type>.json,
    // as published by third parties (rmw_zenoh interop tables).
    #[test]
    fn jazzy_hashes_of_the_types_vlp_uses() {
        let cases = [
            (
                msg::Image::TYPE,
                msg::Image::DEFINITION,
                "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
            ),
            (
                msg::CompressedImage::TYPE,
                msg::CompressedImage::DEFINITION,
                "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
            ),
            (
                msg::TfMessage::TYPE,
                msg::TfMessage::DEFINITION,
                "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
            ),
            (
                msg::Path::TYPE,
                msg::Path::DEFINITION,
                "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
            ),
            (
                msg::StringMsg::TYPE,
                msg::StringMsg::DEFINITION,
                "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
            ),
            (
                msg::CameraInfo::TYPE,
                msg::CameraInfo::DEFINITION,
                "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
            ),
            (
                msg::DiagnosticArray::TYPE,
                msg::DiagnosticArray::DEFINITION,
                "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
            ),
            (
                "builtin_interfaces/msg/Time",
                "int32 sec\nuint32 nanosec\n",
                "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ),
            // Only the first 8 bytes of PoseStamped's are published; these
            // three are as rosbags 0.11.9's `hash_rihs01` computes them.
            (
                msg::PoseStamped::TYPE,
                msg::PoseStamped::DEFINITION,
                "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
            ),
            (
                msg::PoseWithCovarianceStamped::TYPE,
                msg::PoseWithCovarianceStamped::DEFINITION,
                "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
            ),
            (
                msg::MarkerArray::TYPE,
                msg::MarkerArray::DEFINITION,
                "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
            ),
            (
                msg::Odometry::TYPE,
                msg::Odometry::DEFINITION,
                "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
            ),
            // As rosbags 0.11.9's `hash_rihs01` computes it for Jazzy.
            (
                msg::Imu::TYPE,
                msg::Imu::DEFINITION,
                "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
            ),
        ];
        for (ty, def, want) in cases {
            assert_eq!(message_hash(ty, def).unwrap(), want, "{ty}");
        }
    }

    #[test]
    fn odometry_with_a_covariance_and_its_twist() {
        // nav_msgs/Odometry, written out here: PoseWithCovariance as vlp's
        // pose message uses it, and TwistWithCovariance.
        let pose = msg::PoseWithCovarianceStamped::DEFINITION;
        let (_, rest) = pose.split_once("MSG: std_msgs/Header").unwrap();
        let def = format!(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
             geometry_msgs/TwistWithCovariance twist\n{sep}\nMSG: std_msgs/Header{rest}{sep}\n\
             MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n{sep}\n\
             MSG: geometry_msgs/Twist\nVector3  linear\nVector3  angular\n{sep}\n\
             MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
            sep = "=".repeat(80)
        );
        assert_eq!(
            message_hash("nav_msgs/msg/Odometry", &def).unwrap(),
            "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
        );
    }

    #[test]
    fn a_jazzy_service_hash() {
        // example_interfaces/srv/AddTwoInts, as rmw_zenoh keys it in Jazzy.
        assert_eq!(
            service_hash("example_interfaces/srv/AddTwoInts", "int64 a\nint64 b\n", "int64 sum\n").unwrap(),
            "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
        );
        // vlp's own service, an empty request: as rosbags 0.11.9 hashes the
        // same description (with `char` as uint8, as rosidl has it).
        assert_eq!(
            service_hash(msg::get_pose::TYPE, msg::get_pose::REQUEST, msg::get_pose::RESPONSE).unwrap(),
            "RIHS01_a2ca3e5553cccf796a61345769665df184becbac2bb7ec0b5904437a02c7712a"
        );
    }

    #[test]
    fn constants_defaults_and_comments_do_not_count() {
        let plain = message_hash("p/msg/T", "float64 x\nstring s\n").unwrap();
        let dressed = message_hash(
            "p/msg/T",
            "# a comment\nuint8 KIND=3\nint32 N = 4\nfloat64 x 1.5  # metres\nstring s \"a b\"\n",
        )
        .unwrap();
        assert_eq!(plain, dressed);
        assert_ne!(plain, message_hash("p/msg/T", "float64 y\nstring s\n").unwrap());
        assert_ne!(plain, message_hash("p/msg/T", "float32 x\nstring s\n").unwrap());
        assert_ne!(plain, message_hash("p/msg/T", "float64[2] x\nstring s\n").unwrap());
        assert_ne!(plain, message_hash("p/msg/T", "float64 x\nstring<=5 s\n").unwrap());
    }

    #[test]
    fn bad_definitions_name_the_type_and_line() {
        let e = message_hash("p/msg/T", "Other o\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "p/msg/T: uses p/msg/Other, which the definition does not define"
        );
        let e = message_hash("p/msg/T", "float64[x] v\n").unwrap_err();
        assert!(e.to_string().contains("\"float64[x] v\""), "{e}");
        assert!(message_hash("p/msg/T", "float64\n").is_err());
        assert!(matches!(message_hash("T", "float64 x\n"), Err(TypeHashError::Name(_))));
    }
}
