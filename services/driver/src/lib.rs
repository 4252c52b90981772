//! comanip driver service.
