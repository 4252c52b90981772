//! Rerun live dashboard.
