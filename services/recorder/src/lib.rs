//! MCAP recorder, replay, info and plots.
