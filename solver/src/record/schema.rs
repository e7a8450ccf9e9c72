//! `ros2msg` schema texts, as rosbag2 writes them into MCAP files.
//!
//! A schema is the `.msg` text of the type, then for every type it depends on
//! (depth first, each once) a line of 80 `=`, a line `MSG: pkg/Type` and that
//! type's `.msg` text. Readers (mcap-ros2-support, rosbags, Foxglove) parse
//! these to decode the CDR messages. The texts are those of ROS 2 Jazzy with the
//! comments left out.

/// 80 `=`: the separator line between the definitions of a schema.
pub const SEPARATOR: &str =
    "================================================================================";

pub const TIME: &str = "int32 sec\nuint32 nanosec\n";

pub const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";

pub const POINT_FIELD: &str = "uint8 INT8    = 1\n\
uint8 UINT8   = 2\n\
uint8 INT16   = 3\n\
uint8 UINT16  = 4\n\
uint8 INT32   = 5\n\
uint8 UINT32  = 6\n\
uint8 FLOAT32 = 7\n\
uint8 FLOAT64 = 8\n\
\n\
string name\n\
uint32 offset\n\
uint8  datatype\n\
uint32 count\n";

pub const POINT_CLOUD2: &str = "std_msgs/Header header\n\
\n\
uint32 height\n\
uint32 width\n\
\n\
PointField[] fields\n\
\n\
bool    is_bigendian\n\
uint32  point_step\n\
uint32  row_step\n\
uint8[] data\n\
\n\
bool is_dense\n";

pub const FLOAT64: &str = "float64 data\n";

pub const BOOL: &str = "bool data\n";

pub const CLOCK: &str = "builtin_interfaces/Time clock\n";

/// `main` followed by each `(pkg/Type, text)` dependency.
pub fn with_dependencies(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        if !s.ends_with('\n') {
            s.push('\n');
        }
        s.push_str(SEPARATOR);
        s.push('\n');
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::super::msgs::{Bool, Clock, Float64, PointCloud2, RosMessage};
    use super::*;

    #[test]
    fn separator_is_80() {
        assert_eq!(SEPARATOR.len(), 80);
        assert!(SEPARATOR.bytes().all(|b| b == b'='));
    }

    #[test]
    fn point_cloud_schema_has_every_dependency_once() {
        let s = PointCloud2::schema_text();
        assert!(s.starts_with("std_msgs/Header header\n"));
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "sensor_msgs/PointField",
        ] {
            let line = format!("{SEPARATOR}\nMSG: {dep}\n");
            assert_eq!(s.matches(&line).count(), 1, "{dep} in\n{s}");
        }
        assert_eq!(s.matches(SEPARATOR).count(), 3);
        assert!(s.contains("\nuint8[] data\n"));
        assert!(s.contains("\nuint32 nanosec\n"));
        assert!(s.contains("\nuint8 FLOAT32 = 7\n"));
    }

    #[test]
    fn simple_schemas() {
        assert_eq!(Float64::schema_text(), "float64 data\n");
        assert_eq!(Bool::schema_text(), "bool data\n");
        assert_eq!(Bool::TYPE_NAME, "std_msgs/msg/Bool");
        assert_eq!(
            Clock::schema_text(),
            format!("builtin_interfaces/Time clock\n{SEPARATOR}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
        );
        assert_eq!(PointCloud2::TYPE_NAME, "sensor_msgs/msg/PointCloud2");
    }
}
