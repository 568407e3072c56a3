//! Model steppers: the order of a time step lives here and nowhere else (docs/design.md#layers).
//!
//! * [`scalar`]: particle transport of a passive scalar with the PDE-constrained projection
//!   (the seed's translating pulse, docs/validation.md#translating-pulse-table-1).
//! * [`two_phase`]: the two-phase splitting step of docs/method.md#two-phase-time-step.

pub mod scalar;
pub mod two_phase;

use crate::particles::LocateError;
use crate::projection::ProjectionError;

/// The phases of a time step, for timing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Particle advection and re-sorting.
    Advect,
    /// Density (scalar) projection.
    ProjectDensity,
    /// Momentum projection.
    ProjectMomentum,
    /// Stokes local blocks and condensation.
    StokesAssemble,
    /// Stokes factorisation and solve.
    StokesSolve,
    /// The numeric factorisation inside [`Phase::StokesSolve`] (a part of it, not added to
    /// the step total).
    StokesFactorisation,
    /// End-of-step diagnostics (divergence and kinetic energy in the step; the interface
    /// extent of `app::diagnostics`, added by the run loop).
    Diagnostics,
    /// Particle velocity update.
    ParticleUpdate,
    /// Output.
    Output,
}

/// Accumulated wall-clock seconds per phase for the current step.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PhaseTimes {
    /// Advection.
    pub advect: f64,
    /// Density projection.
    pub project_density: f64,
    /// Momentum projection.
    pub project_momentum: f64,
    /// Stokes assembly.
    pub stokes_assemble: f64,
    /// Stokes factorisation + solve.
    pub stokes_solve: f64,
    /// Particle update.
    pub particle_update: f64,
    /// Output.
    pub output: f64,
    /// Stokes numeric factorisation (included in `stokes_solve`).
    #[serde(default)]
    pub stokes_factorisation: f64,
    /// End-of-step diagnostics.
    #[serde(default)]
    pub diagnostics: f64,
}

impl PhaseTimes {
    /// Adds `seconds` to `phase`.
    pub fn add(&mut self, phase: Phase, seconds: f64) {
        *match phase {
            Phase::Advect => &mut self.advect,
            Phase::ProjectDensity => &mut self.project_density,
            Phase::ProjectMomentum => &mut self.project_momentum,
            Phase::StokesAssemble => &mut self.stokes_assemble,
            Phase::StokesSolve => &mut self.stokes_solve,
            Phase::ParticleUpdate => &mut self.particle_update,
            Phase::Output => &mut self.output,
            Phase::StokesFactorisation => &mut self.stokes_factorisation,
            Phase::Diagnostics => &mut self.diagnostics,
        } += seconds;
    }
    /// Number of phases in [`PhaseTimes::to_array`].
    pub const COUNT: usize = 9;

    /// The phases in field order (advect … diagnostics), for storage.
    pub fn to_array(&self) -> [f64; Self::COUNT] {
        [
            self.advect,
            self.project_density,
            self.project_momentum,
            self.stokes_assemble,
            self.stokes_solve,
            self.particle_update,
            self.output,
            self.stokes_factorisation,
            self.diagnostics,
        ]
    }

    /// Inverse of [`PhaseTimes::to_array`].
    pub fn from_array(a: [f64; Self::COUNT]) -> Self {
        let [advect, project_density, project_momentum, stokes_assemble, stokes_solve, particle_update, output, stokes_factorisation, diagnostics] =
            a;
        PhaseTimes {
            advect,
            project_density,
            project_momentum,
            stokes_assemble,
            stokes_solve,
            particle_update,
            output,
            stokes_factorisation,
            diagnostics,
        }
    }

    /// Adds every phase of `other`.
    pub fn accumulate(&mut self, other: &PhaseTimes) {
        let (a, b) = (self.to_array(), other.to_array());
        *self = PhaseTimes::from_array(std::array::from_fn(|i| a[i] + b[i]));
    }

    /// Every phase divided by `n` (totals to per-step means).
    pub fn divided_by(&self, n: f64) -> PhaseTimes {
        PhaseTimes::from_array(self.to_array().map(|v| v / n))
    }

    /// Sum of all phases (`stokes_factorisation` is part of `stokes_solve`). Phases that run
    /// concurrently (the momentum projection and the Stokes matrix) are both counted.
    pub fn total(&self) -> f64 {
        self.advect
            + self.project_density
            + self.project_momentum
            + self.stokes_assemble
            + self.stokes_solve
            + self.particle_update
            + self.output
            + self.diagnostics
    }
}

/// A failed time step, with the step number.
#[derive(Debug, thiserror::Error)]
pub enum FlowError {
    /// A projection failed (too few particles, degenerate cell, solver).
    #[error("step {step}: {source}")]
    Projection {
        /// Step (1-based).
        step: usize,
        /// Cause.
        source: ProjectionError,
    },
    /// A particle was lost.
    #[error("step {step}: {source}")]
    Locate {
        /// Step (1-based).
        step: usize,
        /// Cause.
        source: LocateError,
    },
    /// Any other numerical failure (non-finite values, solver breakdown).
    #[error("step {step}: {message}")]
    Numerical {
        /// Step (1-based).
        step: usize,
        /// What happened, naming the cell where known.
        message: String,
    },
}
