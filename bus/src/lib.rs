//! Typed Zenoh publish/subscribe for comanip streams, connection flags, liveliness.
