//! The ROS 2 message types of the run format, as serde structs, with their `ros2msg` and
//! `jsonschema` schema texts, CDR (`cdr-encoding`) and JSON codecs.

use serde::{Deserialize, Deserializer, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Time {
    /// Seconds since the epoch.
    #[serde(alias = "secs")]
    pub sec: i32,
    /// Nanoseconds within the second.
    #[serde(alias = "nsec", alias = "nsecs")]
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (`None` past 2038, where `sec` overflows `i32`).
    pub fn from_ns(ns: u64) -> Option<Time> {
        let sec = i32::try_from(ns / 1_000_000_000).ok()?;
        Some(Time {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        })
    }

    /// Nanoseconds since the epoch (`None` for negative times or `nanosec` ≥ 1e9).
    pub fn to_ns(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// A string that is checked (CDR: length and UTF-8) but not kept.
#[derive(Debug, Clone, Copy, Default)]
struct SkipStr;

impl<'de> Deserialize<'de> for SkipStr {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = SkipStr;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a string")
            }
            fn visit_str<E: serde::de::Error>(self, _: &str) -> Result<SkipStr, E> {
                Ok(SkipStr)
            }
        }
        d.deserialize_str(V)
    }
}

/// `std_msgs/msg/Header` (encoding side).
#[derive(Debug, Clone, Serialize)]
pub struct Header<'a> {
    /// Time stamp.
    pub stamp: Time,
    /// Frame id.
    pub frame_id: &'a str,
}

#[derive(Debug, Deserialize, Default)]
struct HeaderIn {
    #[serde(default)]
    stamp: Time,
    #[serde(default)]
    #[allow(dead_code)]
    frame_id: SkipStr,
}

/// `sensor_msgs/msg/JointState` (encoding side).
#[derive(Debug, Clone, Serialize)]
pub struct JointState<'a> {
    /// Header with stamp.
    pub header: Header<'a>,
    /// Joint names.
    pub name: Vec<&'a str>,
    /// Positions, rad.
    pub position: Vec<f64>,
    /// Velocities, rad/s.
    pub velocity: Vec<f64>,
    /// Efforts, N·m.
    pub effort: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct JointStateIn {
    #[serde(default)]
    header: HeaderIn,
    #[serde(default)]
    #[allow(dead_code)]
    name: Vec<SkipStr>,
    #[serde(default)]
    position: Vec<f64>,
    #[serde(default)]
    velocity: Vec<f64>,
    #[serde(default)]
    #[allow(dead_code)]
    effort: Vec<f64>,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, Default)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N·m.
    pub torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped` (encoding side).
#[derive(Debug, Clone, Serialize)]
pub struct WrenchStamped<'a> {
    /// Header with stamp.
    pub header: Header<'a>,
    /// The wrench.
    pub wrench: Wrench,
}

#[derive(Debug, Deserialize)]
struct WrenchStampedIn {
    #[serde(default)]
    header: HeaderIn,
    wrench: Wrench,
}

/// `std_msgs/msg/Float64`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, Serialize)]
pub struct MultiArrayDimension<'a> {
    /// Label.
    pub label: &'a str,
    /// Size.
    pub size: u32,
    /// Stride.
    pub stride: u32,
}

#[derive(Debug, Deserialize)]
struct MultiArrayDimensionIn {
    #[allow(dead_code)]
    label: SkipStr,
    #[allow(dead_code)]
    size: u32,
    #[allow(dead_code)]
    stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, Serialize)]
pub struct MultiArrayLayout<'a> {
    /// Dimensions.
    pub dim: Vec<MultiArrayDimension<'a>>,
    /// Offset of the first element.
    pub data_offset: u32,
}

#[derive(Debug, Deserialize)]
struct MultiArrayLayoutIn {
    #[allow(dead_code)]
    dim: Vec<MultiArrayDimensionIn>,
    #[allow(dead_code)]
    data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Debug, Clone, Serialize)]
pub struct Float64MultiArray<'a> {
    /// Layout.
    pub layout: MultiArrayLayout<'a>,
    /// Values.
    pub data: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct Float64MultiArrayIn {
    #[serde(default = "empty_layout")]
    #[allow(dead_code)]
    layout: MultiArrayLayoutIn,
    data: Vec<f64>,
}

fn empty_layout() -> MultiArrayLayoutIn {
    MultiArrayLayoutIn {
        dim: Vec::new(),
        data_offset: 0,
    }
}

/// The message types the reader understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MsgType {
    /// `sensor_msgs/msg/JointState`.
    JointState,
    /// `std_msgs/msg/Float64`.
    Float64,
    /// `std_msgs/msg/Float64MultiArray`.
    Float64MultiArray,
    /// `geometry_msgs/msg/WrenchStamped`.
    WrenchStamped,
}

impl MsgType {
    /// Full ROS 2 name.
    pub fn ros_name(self) -> &'static str {
        match self {
            MsgType::JointState => "sensor_msgs/msg/JointState",
            MsgType::Float64 => "std_msgs/msg/Float64",
            MsgType::Float64MultiArray => "std_msgs/msg/Float64MultiArray",
            MsgType::WrenchStamped => "geometry_msgs/msg/WrenchStamped",
        }
    }

    /// From a schema name (`pkg/msg/Type`, or the ROS 1 style `pkg/Type`).
    pub fn from_schema_name(name: &str) -> Option<MsgType> {
        let norm = name.replace("/msg/", "/");
        [
            MsgType::JointState,
            MsgType::Float64,
            MsgType::Float64MultiArray,
            MsgType::WrenchStamped,
        ]
        .into_iter()
        .find(|t| t.ros_name().replace("/msg/", "/") == norm)
    }

    /// The `ros2msg` schema text, with dependencies as rosbag2 concatenates them.
    pub fn ros2msg(self) -> String {
        const SEP: &str =
            "================================================================================\n";
        let time = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
        let header = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
        let vec3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";
        match self {
            MsgType::JointState => format!(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n{SEP}{header}{SEP}{time}"
            ),
            MsgType::Float64 => "float64 data\n".to_string(),
            MsgType::Float64MultiArray => format!(
                "MultiArrayLayout layout\nfloat64[] data\n{SEP}MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset\n{SEP}MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n"
            ),
            MsgType::WrenchStamped => format!(
                "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n{SEP}{header}{SEP}{time}{SEP}MSG: geometry_msgs/Wrench\ngeometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n{SEP}{vec3}"
            ),
        }
    }

    /// A JSON Schema (`jsonschema` encoding) for the JSON form of the message.
    pub fn jsonschema(self) -> String {
        let num = serde_json::json!({"type": "number"});
        let arr = serde_json::json!({"type": "array", "items": {"type": "number"}});
        let time = serde_json::json!({"type": "object", "properties": {
            "sec": {"type": "integer"}, "nanosec": {"type": "integer"}}});
        let header = serde_json::json!({"type": "object", "properties": {
            "stamp": time, "frame_id": {"type": "string"}}});
        let vec3 =
            serde_json::json!({"type": "object", "properties": {"x": num, "y": num, "z": num}});
        let props = match self {
            MsgType::JointState => serde_json::json!({
                "header": header, "name": {"type": "array", "items": {"type": "string"}},
                "position": arr, "velocity": arr, "effort": arr}),
            MsgType::Float64 => serde_json::json!({"data": num}),
            MsgType::Float64MultiArray => serde_json::json!({
                "layout": {"type": "object"}, "data": arr}),
            MsgType::WrenchStamped => serde_json::json!({
                "header": header,
                "wrench": {"type": "object", "properties": {"force": vec3, "torque": vec3}}}),
        };
        serde_json::json!({"title": self.ros_name(), "type": "object", "properties": props})
            .to_string()
    }
}

/// Message encodings of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// ROS 2 CDR (channel `cdr`, schema `ros2msg`).
    Cdr,
    /// JSON (channel `json`, schema `jsonschema`).
    Json,
}

/// The values a message contributes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Decoded {
    /// `header.stamp` in ns, for types with a header.
    pub stamp_ns: Option<u64>,
    /// Main value: `data`, `data[0]`, `wrench.force.x`, or `position[0]`.
    pub value: Option<f64>,
    /// Second value: `velocity[0]` of a JointState.
    pub value2: Option<f64>,
}

fn cdr_body(data: &[u8]) -> Result<(&[u8], bool), String> {
    if data.len() < 4 {
        return Err(format!(
            "{} bytes, shorter than the 4-byte CDR encapsulation header",
            data.len()
        ));
    }
    match (data[0], data[1]) {
        (0x00, 0x01) => Ok((&data[4..], true)),
        (0x00, 0x00) => Ok((&data[4..], false)),
        (a, b) => Err(format!(
            "CDR representation {a:#04x}{b:02x} is not plain CDR (LE 0x0001 or BE 0x0000)"
        )),
    }
}

fn de<'a, T: Deserialize<'a>>(enc: Encoding, data: &'a [u8]) -> Result<T, String> {
    match enc {
        Encoding::Cdr => {
            let (body, le) = cdr_body(data)?;
            let r = if le {
                cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body)
            } else {
                cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body)
            };
            r.map(|(v, _)| v).map_err(|e| e.to_string())
        }
        Encoding::Json => serde_json::from_slice(data).map_err(|e| e.to_string()),
    }
}

fn stamp(h: &HeaderIn) -> Result<Option<u64>, String> {
    // A zero stamp means "not set" in ROS; fall back to log time then.
    if h.stamp.sec == 0 && h.stamp.nanosec == 0 {
        return Ok(None);
    }
    h.stamp.to_ns().map(Some).ok_or_else(|| {
        format!(
            "invalid header stamp {}.{:09}",
            h.stamp.sec, h.stamp.nanosec
        )
    })
}

/// Decode one message of `ty` in `enc`.
pub fn decode(ty: MsgType, enc: Encoding, data: &[u8]) -> Result<Decoded, String> {
    Ok(match ty {
        MsgType::JointState => {
            let m: JointStateIn = de(enc, data)?;
            Decoded {
                stamp_ns: stamp(&m.header)?,
                value: m.position.first().copied(),
                value2: m.velocity.first().copied(),
            }
        }
        MsgType::Float64 => {
            let m: Float64 = de(enc, data)?;
            Decoded {
                stamp_ns: None,
                value: Some(m.data),
                value2: None,
            }
        }
        MsgType::Float64MultiArray => {
            let m: Float64MultiArrayIn = de(enc, data)?;
            let first = m.data.first().copied().ok_or("`data` is empty")?;
            Decoded {
                stamp_ns: None,
                value: Some(first),
                value2: None,
            }
        }
        MsgType::WrenchStamped => {
            let m: WrenchStampedIn = de(enc, data)?;
            Decoded {
                stamp_ns: stamp(&m.header)?,
                value: Some(m.wrench.force.x),
                value2: None,
            }
        }
    })
}

/// Encode a message as rosbag2 does: 4-byte CDR_LE encapsulation header, then the body.
pub fn encode_cdr<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg)
        .expect("CDR serialization of plain structs cannot fail");
    out.extend_from_slice(&body);
    out
}

/// Encode a message as JSON.
pub fn encode_json<T: Serialize>(msg: &T) -> Vec<u8> {
    serde_json::to_vec(msg).expect("JSON serialization of plain structs cannot fail")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CDR bytes of a `std_msgs/Float64` with data = 1.5, written out by hand from the CDR
    /// rules (encapsulation 00 01 00 00, then an 8-byte LE double at offset 0 of the body).
    #[test]
    fn float64_cdr_matches_hand_encoding() {
        let bytes = encode_cdr(&Float64 { data: 1.5 });
        let mut expect = vec![0u8, 1, 0, 0];
        expect.extend_from_slice(&1.5f64.to_le_bytes());
        assert_eq!(bytes, expect);
        let d = decode(MsgType::Float64, Encoding::Cdr, &bytes).unwrap();
        assert_eq!(d.value, Some(1.5));
    }

    /// JointState with one joint, laid out by hand: the f64 sequences need padding to 8.
    #[test]
    fn joint_state_cdr_layout_by_hand() {
        let m = JointState {
            header: Header {
                stamp: Time { sec: 7, nanosec: 9 },
                frame_id: "",
            },
            name: vec!["j"],
            position: vec![0.25],
            velocity: vec![-2.0],
            effort: vec![],
        };
        let b = encode_cdr(&m);
        let mut e: Vec<u8> = vec![0, 1, 0, 0];
        e.extend(7i32.to_le_bytes()); // sec            body 0..4
        e.extend(9u32.to_le_bytes()); // nanosec        4..8
        e.extend(1u32.to_le_bytes()); // frame_id len   8..12 (just the NUL)
        e.push(0); //                                   12
        e.extend([0, 0, 0]); // pad to 16
        e.extend(1u32.to_le_bytes()); // name count     16..20
        e.extend(2u32.to_le_bytes()); // "j\0"          20..24
        e.extend([b'j', 0]); //                         24..26
        e.extend([0, 0]); // pad to 28
        e.extend(1u32.to_le_bytes()); // position count 28..32
        e.extend(0.25f64.to_le_bytes()); //             32..40 (already 8-aligned)
        e.extend(1u32.to_le_bytes()); // velocity count 40..44
        e.extend([0, 0, 0, 0]); // pad to 48
        e.extend((-2.0f64).to_le_bytes()); //           48..56
        e.extend(0u32.to_le_bytes()); // effort count   56..60
        assert_eq!(b, e);
        let d = decode(MsgType::JointState, Encoding::Cdr, &b).unwrap();
        assert_eq!(d.stamp_ns, Some(7_000_000_009));
        assert_eq!(d.value, Some(0.25));
        assert_eq!(d.value2, Some(-2.0));
    }

    #[test]
    fn json_joint_state_without_velocity() {
        let d = decode(
            MsgType::JointState,
            Encoding::Json,
            br#"{"header":{"stamp":{"sec":1,"nanosec":5},"frame_id":"x"},"name":["a"],"position":[3.0]}"#,
        )
        .unwrap();
        assert_eq!(d.stamp_ns, Some(1_000_000_005));
        assert_eq!(d.value, Some(3.0));
        assert_eq!(d.value2, None);
    }

    #[test]
    fn truncated_cdr_is_an_error_not_a_panic() {
        let b = encode_cdr(&Float64 { data: 1.0 });
        for n in 0..b.len() {
            assert!(decode(MsgType::Float64, Encoding::Cdr, &b[..n]).is_err());
        }
    }
}
