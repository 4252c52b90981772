//! comanip intent service.
