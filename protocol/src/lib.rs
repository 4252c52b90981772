//! comanip's wire protocol: every message, its ROS 2 .msg schema, CDR encoding and every key expression.
