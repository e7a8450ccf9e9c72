//! ROS 2 message types as serde structs, their CDR encoding, and their schemas.
//!
//! The structs mirror the ROS 2 `.msg` definitions field by field, so the
//! plain-CDR (XCDR1) little-endian encoding of [`cdr_encoding`] produces the
//! bytes a ROS 2 node (rmw_cyclonedds, rmw_fastrtps) puts on the wire. The same
//! crate (and version) serializes in RustDDS, so what the node publishes and what
//! [`super::Recorder`] writes are the same bytes.
//!
//! A serialized ROS 2 message is the 4-byte encapsulation header
//! `00 01 00 00` (CDR, little endian, no options) followed by the CDR body:
//! [`encode_cdr`] returns both, [`decode_cdr`] reads both.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

use super::schema;
use super::RecordError;
use crate::simulation::ParticleState;

/// The 4-byte CDR encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A ROS 2 message type: its name and its `ros2msg` schema text.
pub trait RosMessage: Serialize {
    /// ROS 2 type name, `pkg/msg/Type` (the MCAP schema name).
    const TYPE_NAME: &'static str;
    /// The `.msg` text followed by the texts of every dependency (see
    /// [`super::schema`]).
    fn schema_text() -> String;
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From seconds (simulated time). Negative or non-finite times clamp to 0;
    /// times past `i32::MAX` s clamp there.
    pub fn from_secs_f64(t: f64) -> Time {
        Time::from_nanos(secs_to_nanos(t))
    }

    /// From nanoseconds.
    pub fn from_nanos(ns: u64) -> Time {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        let nanosec = (ns % 1_000_000_000) as u32;
        Time { sec, nanosec }
    }

    /// Nanoseconds since 0 (negative times give 0).
    pub fn as_nanos(&self) -> u64 {
        if self.sec < 0 {
            0
        } else {
            self.sec as u64 * 1_000_000_000 + self.nanosec as u64
        }
    }
}

/// Seconds to whole nanoseconds (rounded); negative or NaN give 0.
pub fn secs_to_nanos(t: f64) -> u64 {
    if t.is_nan() || t <= 0.0 {
        0
    } else {
        let ns = (t * 1e9).round();
        if ns >= u64::MAX as f64 {
            u64::MAX
        } else {
            ns as u64
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/msg/PointField`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

impl PointField {
    pub const INT8: u8 = 1;
    pub const UINT8: u8 = 2;
    pub const INT16: u8 = 3;
    pub const UINT16: u8 = 4;
    pub const INT32: u8 = 5;
    pub const UINT32: u8 = 6;
    pub const FLOAT32: u8 = 7;
    pub const FLOAT64: u8 = 8;

    fn new(name: &str, offset: u32, datatype: u8) -> PointField {
        PointField {
            name: name.to_string(),
            offset,
            datatype,
            count: 1,
        }
    }
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    /// `uint8[]`: a CDR sequence (u32 length, then the bytes).
    #[serde(with = "cdr_bytes")]
    pub data: Vec<u8>,
    pub is_dense: bool,
}

/// Bytes per particle point: `x y z vx vy vz pressure` (FLOAT32) + `unyielded` (UINT8), packed.
pub const PARTICLE_POINT_STEP: u32 = 29;
/// Bytes per wall point: `x y z` (FLOAT32).
pub const WALL_POINT_STEP: u32 = 12;

impl PointCloud2 {
    /// The fields of a particle cloud: `x y z vx vy vz pressure` FLOAT32 at
    /// offsets 0..28 and `unyielded` UINT8 at 28 (point_step 29, packed).
    pub fn particle_fields() -> Vec<PointField> {
        let mut f: Vec<PointField> = ["x", "y", "z", "vx", "vy", "vz", "pressure"]
            .iter()
            .enumerate()
            .map(|(k, n)| PointField::new(n, 4 * k as u32, PointField::FLOAT32))
            .collect();
        f.push(PointField::new("unyielded", 28, PointField::UINT8));
        f
    }

    /// One point per particle (little endian, height 1, dense). Positions in m,
    /// velocities in m/s, pressure in Pa, `unyielded` 0 or 1.
    pub fn from_particles(particles: &[ParticleState], frame_id: &str, stamp: Time) -> PointCloud2 {
        let mut data = Vec::with_capacity(particles.len() * PARTICLE_POINT_STEP as usize);
        for p in particles {
            for v in p.position.iter().chain(p.velocity.iter()) {
                data.extend_from_slice(&(*v as f32).to_le_bytes());
            }
            data.extend_from_slice(&(p.pressure as f32).to_le_bytes());
            data.push(u8::from(p.unyielded));
        }
        Self::cloud(
            frame_id,
            stamp,
            particles.len(),
            Self::particle_fields(),
            PARTICLE_POINT_STEP,
            data,
        )
    }

    /// The fields of a wall cloud: `x y z` FLOAT32 (point_step 12).
    pub fn position_fields() -> Vec<PointField> {
        ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(k, n)| PointField::new(n, 4 * k as u32, PointField::FLOAT32))
            .collect()
    }

    /// One `x y z` point per position (the wall and dummy particles).
    pub fn from_positions(positions: &[[f64; 3]], frame_id: &str, stamp: Time) -> PointCloud2 {
        let mut data = Vec::with_capacity(positions.len() * WALL_POINT_STEP as usize);
        for p in positions {
            for v in p {
                data.extend_from_slice(&(*v as f32).to_le_bytes());
            }
        }
        Self::cloud(
            frame_id,
            stamp,
            positions.len(),
            Self::position_fields(),
            WALL_POINT_STEP,
            data,
        )
    }

    fn cloud(
        frame_id: &str,
        stamp: Time,
        n: usize,
        fields: Vec<PointField>,
        point_step: u32,
        data: Vec<u8>,
    ) -> PointCloud2 {
        PointCloud2 {
            header: Header {
                stamp,
                frame_id: frame_id.to_string(),
            },
            height: 1,
            width: n as u32,
            fields,
            is_bigendian: false,
            point_step,
            row_step: point_step.saturating_mul(n as u32),
            data,
            is_dense: true,
        }
    }
}

/// `std_msgs/msg/Float64`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Float64 {
    pub data: f64,
}

/// `std_msgs/msg/Bool`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Bool {
    pub data: bool,
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

impl RosMessage for Time {
    const TYPE_NAME: &'static str = "builtin_interfaces/msg/Time";
    fn schema_text() -> String {
        schema::TIME.to_string()
    }
}
impl RosMessage for Header {
    const TYPE_NAME: &'static str = "std_msgs/msg/Header";
    fn schema_text() -> String {
        schema::with_dependencies(schema::HEADER, &[("builtin_interfaces/Time", schema::TIME)])
    }
}
impl RosMessage for PointCloud2 {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/PointCloud2";
    fn schema_text() -> String {
        schema::with_dependencies(
            schema::POINT_CLOUD2,
            &[
                ("std_msgs/Header", schema::HEADER),
                ("builtin_interfaces/Time", schema::TIME),
                ("sensor_msgs/PointField", schema::POINT_FIELD),
            ],
        )
    }
}
impl RosMessage for Float64 {
    const TYPE_NAME: &'static str = "std_msgs/msg/Float64";
    fn schema_text() -> String {
        schema::FLOAT64.to_string()
    }
}
impl RosMessage for Bool {
    const TYPE_NAME: &'static str = "std_msgs/msg/Bool";
    fn schema_text() -> String {
        schema::BOOL.to_string()
    }
}
impl RosMessage for Clock {
    const TYPE_NAME: &'static str = "rosgraph_msgs/msg/Clock";
    fn schema_text() -> String {
        schema::with_dependencies(schema::CLOCK, &[("builtin_interfaces/Time", schema::TIME)])
    }
}

/// The DDS type name ROS 2 uses for a type name `pkg/msg/Type`:
/// `pkg::msg::dds_::Type_`.
pub fn dds_type_name(ros_type_name: &str) -> String {
    let mut parts: Vec<&str> = ros_type_name.split('/').collect();
    let last = parts.pop().unwrap_or_default();
    format!("{}::dds_::{}_", parts.join("::"), last)
}

/// The serialized message: `00 01 00 00` and the little-endian CDR body.
pub fn encode_cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, RecordError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, msg)
        .map_err(|e| RecordError::Cdr(e.to_string()))?;
    Ok(out)
}

/// The CDR body alone (no encapsulation header), as RustDDS wants it.
pub fn encode_cdr_body<T: Serialize>(msg: &T) -> Result<Vec<u8>, RecordError> {
    cdr_encoding::to_vec::<T, LittleEndian>(msg).map_err(|e| RecordError::Cdr(e.to_string()))
}

/// Decode a serialized message (encapsulation header + body), little or big endian.
pub fn decode_cdr<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, RecordError> {
    if bytes.len() < 4 {
        return Err(RecordError::Cdr(format!(
            "message of {} bytes is shorter than the 4-byte encapsulation header",
            bytes.len()
        )));
    }
    let body = &bytes[4..];
    let r = match (bytes[0], bytes[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => {
            return Err(RecordError::Cdr(format!(
                "unsupported encapsulation {a:02x} {b:02x} (want plain CDR 00 01 or 00 00)"
            )))
        }
    };
    r.map(|(v, _)| v)
        .map_err(|e| RecordError::Cdr(e.to_string()))
}

/// An already CDR-encoded message body that serializes to exactly its bytes.
///
/// With a CDR serializer that starts at offset 0 (RustDDS writes the
/// encapsulation header separately), publishing `RawCdrBody(encode_cdr(&m)?[4..])`
/// puts the same bytes on the wire as publishing `m`. Only meaningful for the
/// CDR serializer of [`cdr_encoding`]; the node uses it to publish the bytes it
/// also records, and `replay` to republish recorded messages unchanged.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RawCdrBody(pub Vec<u8>);

impl RawCdrBody {
    /// From a serialized message (header + body); `None` unless the header is
    /// little-endian plain CDR (`00 01`), the only encapsulation RustDDS writes.
    pub fn from_serialized(bytes: &[u8]) -> Option<RawCdrBody> {
        if bytes.len() >= 4 && bytes[0] == 0x00 && bytes[1] == 0x01 {
            Some(RawCdrBody(bytes[4..].to_vec()))
        } else {
            None
        }
    }
}

impl Serialize for RawCdrBody {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        // A CDR tuple has no length prefix and u8 needs no alignment: the bytes go out as they are.
        let mut t = serializer.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// `uint8[]` as one CDR sequence: `serialize_bytes` of cdr-encoding 0.11 writes
/// the u32 length (aligned) and then the bytes, in one call.
mod cdr_bytes {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    struct V;
    impl<'de> serde::de::Visitor<'de> for V {
        type Value = Vec<u8>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a byte sequence")
        }
        fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }
        fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
            let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
            while let Some(b) = seq.next_element::<u8>()? {
                out.push(b);
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        d.deserialize_byte_buf(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float64_bytes() {
        let b = encode_cdr(&Float64 { data: 1.5 }).unwrap();
        assert_eq!(b, vec![0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0xf8, 0x3f]);
        let d: Float64 = decode_cdr(&b).unwrap();
        assert_eq!(d.data, 1.5);
    }

    #[test]
    fn bool_bytes() {
        for (v, byte) in [(false, 0u8), (true, 1u8)] {
            let b = encode_cdr(&Bool { data: v }).unwrap();
            assert_eq!(b, vec![0, 1, 0, 0, byte]);
            assert_eq!(decode_cdr::<Bool>(&b).unwrap().data, v);
        }
    }

    #[test]
    fn clock_bytes() {
        let b = encode_cdr(&Clock {
            clock: Time::from_secs_f64(2.25),
        })
        .unwrap();
        // sec = 2 (i32), nanosec = 250_000_000 = 0x0EE6B280 (u32)
        assert_eq!(b, vec![0, 1, 0, 0, 2, 0, 0, 0, 0x80, 0xb2, 0xe6, 0x0e]);
    }

    /// A one-point cloud, computed by hand from the CDR rules (alignment is
    /// relative to the start of the body, after the 4-byte header).
    #[test]
    fn point_cloud_bytes_by_hand() {
        let p = ParticleState {
            id: 0,
            position: [1.0, 2.0, 0.0],
            velocity: [0.5, 0.0, 0.0],
            pressure: 100.0,
            unyielded: true,
            shear_rate: 0.0,
        };
        let msg =
            PointCloud2::from_positions(&[[1.0, 2.0, 0.0]], "ab", Time { sec: 3, nanosec: 4 });
        let b = encode_cdr(&msg).unwrap();
        let mut e: Vec<u8> = vec![0, 1, 0, 0];
        // body offset 0: stamp sec, nanosec
        e.extend([3, 0, 0, 0, 4, 0, 0, 0]);
        // 8: frame_id "ab": len 3 (with NUL), bytes, NUL
        e.extend([3, 0, 0, 0, b'a', b'b', 0]);
        // 15: pad to 16, height = 1
        e.push(0);
        e.extend([1, 0, 0, 0]);
        // 20: width = 1
        e.extend([1, 0, 0, 0]);
        // 24: fields: 3 elements
        e.extend([3, 0, 0, 0]);
        for (k, n) in [b'x', b'y', b'z'].iter().enumerate() {
            // name: len 2, "x\0"
            e.extend([2, 0, 0, 0, *n, 0]);
            // pad to 4, offset
            e.extend([0, 0]);
            e.extend([(4 * k) as u8, 0, 0, 0]);
            // datatype 7, pad 3, count 1
            e.extend([7, 0, 0, 0]);
            e.extend([1, 0, 0, 0]);
            let _ = k;
        }
        // is_bigendian false
        e.push(0);
        // pad 3, point_step 12, row_step 12
        e.extend([0, 0, 0]);
        e.extend([12, 0, 0, 0, 12, 0, 0, 0]);
        // data: len 12, then floats 1.0, 2.0, 0.0
        e.extend([12, 0, 0, 0]);
        e.extend(1.0f32.to_le_bytes());
        e.extend(2.0f32.to_le_bytes());
        e.extend(0.0f32.to_le_bytes());
        // is_dense true
        e.push(1);
        assert_eq!(b, e);
        let d: PointCloud2 = decode_cdr(&b).unwrap();
        assert_eq!(d, msg);

        // And a particle point: 29 bytes, unyielded last.
        let c = PointCloud2::from_particles(&[p], "concrete", Time::default());
        assert_eq!(c.point_step, 29);
        assert_eq!(c.data.len(), 29);
        assert_eq!(&c.data[0..4], &1.0f32.to_le_bytes());
        assert_eq!(&c.data[12..16], &0.5f32.to_le_bytes());
        assert_eq!(&c.data[24..28], &100.0f32.to_le_bytes());
        assert_eq!(c.data[28], 1);
        assert_eq!(c.fields.len(), 8);
        assert_eq!(c.fields[7].datatype, PointField::UINT8);
    }

    #[test]
    fn raw_body_serializes_verbatim() {
        let msg = PointCloud2::from_positions(
            &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
            "w",
            Time { sec: 1, nanosec: 2 },
        );
        let full = encode_cdr(&msg).unwrap();
        let raw = RawCdrBody::from_serialized(&full).unwrap();
        assert_eq!(encode_cdr_body(&raw).unwrap(), full[4..].to_vec());
        assert_eq!(encode_cdr_body(&msg).unwrap(), full[4..].to_vec());
        assert!(RawCdrBody::from_serialized(&[0, 0, 0, 0]).is_none());
    }

    #[test]
    fn decode_rejects_garbage_without_panic() {
        assert!(decode_cdr::<Float64>(&[]).is_err());
        assert!(decode_cdr::<Float64>(&[0, 1, 0, 0, 1, 2]).is_err());
        assert!(decode_cdr::<Float64>(&[9, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]).is_err());
        assert!(decode_cdr::<PointCloud2>(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]).is_err());
        let be = [0u8, 0, 0, 0, 0x3f, 0xf8, 0, 0, 0, 0, 0, 0];
        assert_eq!(decode_cdr::<Float64>(&be).unwrap().data, 1.5);
    }

    #[test]
    fn time_conversions() {
        assert_eq!(
            Time::from_secs_f64(1.5),
            Time {
                sec: 1,
                nanosec: 500_000_000
            }
        );
        assert_eq!(Time::from_secs_f64(-1.0), Time::default());
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
        assert_eq!(
            Time::from_secs_f64(0.999_999_999_9).as_nanos(),
            1_000_000_000
        );
        assert_eq!(
            dds_type_name("sensor_msgs/msg/PointCloud2"),
            "sensor_msgs::msg::dds_::PointCloud2_"
        );
    }
}
