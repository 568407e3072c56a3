//! Lagrangian particles: structure-of-arrays storage grouped by host cell, seeding, location
//! and Runge–Kutta advection (docs/method.md#particles, method.md#particle-tracking).

pub mod advect;
pub mod locate;
pub mod population;
pub mod rng;
pub mod seed;
pub mod store;

pub use advect::{
    advect, AdvectReport, AffineVelocity, ButcherTableau, CellVelocity, ConstantVelocity,
    DgVelocity, VelocityField,
};
pub use locate::{CellLocator, LocateError, ParticleBoundary, Tracker};
pub use population::{control_population, PopulationBounds, PopulationReport};
pub use rng::Rng;
pub use store::{Particles, PropertyId};

#[cfg(test)]
mod tests_3d;
