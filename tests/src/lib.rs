//! Helpers shared by the end-to-end tests: locating and spawning the `comanip` binary.
