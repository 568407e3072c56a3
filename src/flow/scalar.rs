//! Scalar transport `∂_t ψ + ∇·(a ψ) = 0` by particles and the PDE-constrained projection:
//! each step advects the particles (their values never change) and rebuilds `ψ_h^{n+1}` from
//! them, constrained by the cell-wise conservation law with `ψ* = ψ_h^n` (docs/method.md#pde-constrained-projection).

use super::{FlowError, Phase, PhaseTimes};
use crate::fem::{DgField, LagrangeCell};
use crate::mesh::{Mesh, Triangle};
use crate::particles::{advect, ButcherTableau, ConstantVelocity, Particles, PropertyId, Tracker};
use crate::projection::{
    Advection, ParticleView, PdeProjection, PdeProjectionInput, PdeProjectionParams,
};
use std::time::Instant;

/// State of a scalar transport run with a constant advective velocity on a mesh of dimension
/// `D` with cells `C` (triangles by default).
pub struct ScalarTransport<const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// The mesh (shared with the case that loaded it, so a Gmsh mesh is held once).
    pub mesh: std::sync::Arc<Mesh<D, C>>,
    /// Particle tracking.
    pub tracker: Tracker<D>,
    /// The particles.
    pub particles: Particles<D>,
    /// Particle property holding `ψ_p`.
    pub value: PropertyId,
    /// Mesh field `ψ_h^n`.
    pub psi: DgField,
    /// Facet field `ψ̄_h^n` of the last projection (empty before the first step).
    pub psi_bar: Vec<f64>,
    /// The projection (tables, pattern, symbolic factorisation).
    pub projection: PdeProjection<D, C>,
    /// Advective velocity `a`.
    pub velocity: [f64; D],
    /// Time integrator.
    pub tableau: ButcherTableau,
    /// Completed steps.
    pub step: usize,
    /// Current time.
    pub time: f64,
}

/// What one step produced.
#[derive(Clone, Copy, Debug)]
pub struct ScalarStepReport {
    /// Step number (1-based).
    pub step: usize,
    /// Time after the step.
    pub time: f64,
    /// `∫_Ω ψ_h^{n+1}`.
    pub mass: f64,
    /// Seed eq. (14).
    pub local_residual: f64,
    /// Flux through the non-periodic boundary over the step, `Δt ∮ (a·n) ψ̄`.
    pub boundary_flux: f64,
    /// Smallest nodal value of `ψ_h^{n+1}`.
    pub psi_min: f64,
    /// Largest nodal value.
    pub psi_max: f64,
    /// Number of particles.
    pub particles: usize,
    /// Phase timings of this step.
    pub times: PhaseTimes,
}

impl ScalarTransport {
    /// Sets up the run on a triangle mesh: `psi` is `ψ_h^0`, `particles` carry `ψ_p` in
    /// property `value`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mesh: std::sync::Arc<Mesh>,
        tracker: Tracker,
        particles: Particles,
        value: PropertyId,
        psi: DgField,
        params: PdeProjectionParams,
        velocity: [f64; 2],
        tableau: ButcherTableau,
    ) -> Result<Self, FlowError> {
        let projection = PdeProjection::new(&mesh, psi.degree, params)
            .map_err(|source| FlowError::Projection { step: 0, source })?;
        Ok(Self::with_projection(
            mesh, tracker, particles, value, psi, projection, velocity, tableau,
        ))
    }
}

impl<const D: usize, C: LagrangeCell<D>> ScalarTransport<D, C> {
    /// Sets up the run with a projection built for `mesh` and the degree of `psi`
    /// (`PdeProjection::new` on triangles, `PdeProjection::new_tetrahedron` on tetrahedra).
    #[allow(clippy::too_many_arguments)]
    pub fn with_projection(
        mesh: std::sync::Arc<Mesh<D, C>>,
        tracker: Tracker<D>,
        particles: Particles<D>,
        value: PropertyId,
        psi: DgField,
        projection: PdeProjection<D, C>,
        velocity: [f64; D],
        tableau: ButcherTableau,
    ) -> Self {
        ScalarTransport {
            mesh,
            tracker,
            particles,
            value,
            psi,
            psi_bar: Vec::new(),
            projection,
            velocity,
            tableau,
            step: 0,
            time: 0.0,
        }
    }

    /// `∫_Ω ψ_h`.
    pub fn mass(&self) -> f64 {
        self.projection.integral(&self.psi)[0]
    }

    /// One step `n → n+1`: advect, then project.
    pub fn step(&mut self, dt: f64) -> Result<ScalarStepReport, FlowError> {
        let step = self.step + 1;
        let mut times = PhaseTimes::default();
        let t = Instant::now();
        advect(
            &self.mesh,
            &self.tracker,
            &mut self.particles,
            &ConstantVelocity(self.velocity),
            dt,
            &self.tableau,
        )
        .map_err(|source| FlowError::Locate { step, source })?;
        self.particles.resort_on_schedule(step);
        times.add(Phase::Advect, t.elapsed().as_secs_f64());
        let t = Instant::now();
        let old = self.projection.cell_integrals(&self.psi);
        let out = self
            .projection
            .project(
                &self.mesh,
                &PdeProjectionInput {
                    particles: ParticleView {
                        x: &self.particles.x,
                        offsets: self.particles.offsets(),
                        order: self.particles.order(),
                        values: self.particles.property(self.value),
                        dim: 1,
                    },
                    dt,
                    old_integrals: &old,
                    advection: Advection::Constant(self.velocity),
                    cell_weight: None,
                    facet_weight: None,
                    dirichlet: None,
                },
            )
            .map_err(|source| FlowError::Projection { step, source })?;
        times.add(Phase::ProjectDensity, t.elapsed().as_secs_f64());
        self.psi = out.field;
        self.psi_bar = out.facet_values;
        self.step = step;
        self.time += dt;
        let (psi_min, psi_max) = self.psi.min_max();
        Ok(ScalarStepReport {
            step,
            time: self.time,
            mass: out.weighted_integral[0],
            local_residual: out.local_residual,
            boundary_flux: dt * out.boundary_flux[0],
            psi_min,
            psi_max,
            particles: self.particles.len(),
            times,
        })
    }
}
