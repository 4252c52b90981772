//! Tests only: `tests/hiroz_node.rs` runs hiroz, an independent implementation of ROS 2 on Zenoh
//! (rmw_zenoh-compatible), as a plain ROS 2 node against a comanip cell in ROS 2 mode.
