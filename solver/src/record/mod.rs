//! ROS 2 message types (serde, CDR) and the MCAP recorder shared by the CLI, the
//! FMU and the node (issue 4). Being written.
