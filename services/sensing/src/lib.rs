//! comanip sensing service.
