//! pmflow
