//! pmflow

pub mod io;
