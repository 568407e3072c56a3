//! The two-phase step on tetrahedra (library level): a small Rayleigh–Taylor box, periodic in
//! x and y, no slip at the bottom and top, heavy fluid above the interface
//! z = 2 + 0.05 (cos 2πx + cos 2πy). Every step conserves the mass to round-off, keeps the
//! Stokes velocity pointwise divergence-free and the density within the phases' range.

use pmflow::fem::{DgField, LagrangeTetrahedron, TraceKind};
use pmflow::flow::two_phase::{
    MeshState, ParticleSlots, ProjectionFlux, StokesDensity, TwoPhase, TwoPhaseParams, Viscosity,
};
use pmflow::flow::PhaseTimes;
use pmflow::mesh::{cuboid, Tetrahedron};
use pmflow::particles::{seed, ButcherTableau, PopulationBounds, Tracker};
use pmflow::projection::{project_bounded_l2, ParticleView, PdeProjectionParams};
use pmflow::stokes::{BoundaryConditions, StokesParameters, StokesSolver, WallCondition};
use std::f64::consts::PI;
use std::sync::Arc;

const RHO: (f64, f64) = (1.0, 3.0);

/// The Rayleigh–Taylor set-up on `n × n × 4n` cubes with `per_cell` particles per tetrahedron.
fn rayleigh_taylor(n: usize, per_cell: usize, zeta: f64) -> TwoPhase<3, Tetrahedron> {
    let (rho_light, rho_heavy) = RHO;
    let mesh = Arc::new(
        cuboid(
            [[0.0; 3], [1.0, 1.0, 4.0]],
            [n, n, 4 * n],
            [true, true, false],
        )
        .unwrap(),
    );
    let k = 1;
    let tracker = Tracker::new(&*mesh, &[]);
    let mut particles = seed::random_per_cell(&*mesh, per_cell, 1);
    let slots = ParticleSlots {
        rho: particles.add_property(1),
        velocity: particles.add_property(3),
        increment: particles.add_property(3),
    };
    let interface = |x: [f64; 3]| 2.0 + 0.05 * ((2.0 * PI * x[0]).cos() + (2.0 * PI * x[1]).cos());
    {
        let (x, _, rho) = particles.split_property_mut(slots.rho);
        for (p, r) in rho.iter_mut().enumerate() {
            *r = if x[p][2] > interface(x[p]) {
                rho_heavy
            } else {
                rho_light
            };
        }
    }
    let basis = LagrangeTetrahedron::new(k);
    let view = ParticleView {
        x: &particles.x,
        offsets: particles.offsets(),
        order: particles.order(),
        values: particles.property(slots.rho),
        dim: 1,
    };
    let rho0 = project_bounded_l2(&*mesh, &basis, &view, rho_light, rho_heavy).unwrap();
    let bcs = BoundaryConditions::none()
        .with("bottom", WallCondition::NoSlip)
        .with("top", WallCondition::NoSlip);
    let stokes = StokesSolver::new(
        &*mesh,
        StokesParameters::new(k).with_facet_velocity(TraceKind::Continuous),
        &bcs,
    )
    .unwrap();
    let facet_space = stokes.spaces().facet_velocity.clone();
    let nc = mesh.num_cells();
    let zero_v = DgField::zeros_for(nc, &basis, 3);
    let state = MeshState {
        rho_prev: rho0.clone(),
        rho: rho0,
        velocity: zero_v.clone(),
        facet_velocity: vec![0.0; 3 * facet_space.num_dofs],
        u_star: zero_v.clone(),
        du: zero_v.clone(),
        du_prev: zero_v,
        pressure: DgField::zeros_for(nc, &LagrangeTetrahedron::new(k - 1), 1),
    };
    let projection = |zeta| PdeProjectionParams {
        beta: 1e-6,
        zeta,
        ordering: Default::default(),
        backend: Default::default(),
    };
    let params = TwoPhaseParams {
        viscosity: Viscosity::Kinematic(1.0 / 256.0),
        inertia: true,
        gravity: [0.0, 0.0, -1.0],
        theta_p: 0.5,
        theta_l: 1.0,
        density_projection: projection(zeta),
        momentum_projection: projection(0.0),
        flux: ProjectionFlux::FacetVelocity,
        stokes_density: StokesDensity::New,
        tableau: ButcherTableau::RK3,
        momentum_fallback_l2: false,
        reuse: None,
        population: PopulationBounds::default(),
        population_seed: 1,
        density_bounds: [rho_light, rho_heavy],
    };
    TwoPhase::new(
        mesh.clone(),
        tracker,
        particles,
        slots,
        state,
        stokes,
        facet_space,
        params,
    )
    .unwrap()
}

#[test]
fn rayleigh_taylor_steps_on_tetrahedra_conserve_mass_and_stay_divergence_free() {
    // ζ ∫∇ψ·∇ψ weighs against the particle term Σ_p ψ(x_p)² like h^{D−2} times shape
    // constants: on this mesh (cubes of 1/6, 6 tetrahedra each) the 2D default ζ = 20 is
    // about 13 times weaker relative to the particles than on the 2D meshes, and the first
    // step overshoots to [0.13, 4.08]; ζ = 300 gives the 2D balance (docs/method.md#the-regularisation-zeta)
    let mut sim = rayleigh_taylor(6, 24, 300.0);
    let m0 = sim.mass();
    let mut times = PhaseTimes::default();
    let mut energy = 0.0;
    for _ in 0..8 {
        let r = sim.step(0.01, &mut times).unwrap();
        let drift = (r.mass - m0).abs() / m0;
        println!(
            "step {}: mass drift {drift:.1e}, eq. (14) {:.1e}, div {:.1e}, rho [{:.4}, {:.4}], energy {:.3e}",
            r.step, r.local_mass_residual, r.div_u_max, r.rho_min, r.rho_max, r.kinetic_energy
        );
        assert!(drift <= 1e-13, "step {}: mass drift {drift:e}", r.step);
        assert!(
            r.local_mass_residual <= 1e-12,
            "step {}: eq. (14) {:e}",
            r.step,
            r.local_mass_residual
        );
        assert!(
            r.div_u_max <= 1e-10,
            "step {}: div {:e}",
            r.step,
            r.div_u_max
        );
        assert!(
            r.rho_min >= 0.9 && r.rho_max <= 3.1,
            "step {}: rho [{}, {}]",
            r.step,
            r.rho_min,
            r.rho_max
        );
        // the heavy fluid starts to fall: the kinetic energy grows
        assert!(
            r.kinetic_energy > energy,
            "step {}: energy {}",
            r.step,
            r.kinetic_energy
        );
        energy = r.kinetic_energy;
    }
}

/// Cost of a step on the 3D issue's benchmark meshes (`PMFLOW_3D_CUBES=n`, default 8: 8 × 8 × 32
/// cubes, 20 particles per tetrahedron): prints the phase split of three steps.
#[test]
#[ignore = "a measurement, minutes in release"]
fn rayleigh_taylor_step_cost_on_tetrahedra() {
    let n: usize = std::env::var("PMFLOW_3D_CUBES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let t = std::time::Instant::now();
    let mut sim = rayleigh_taylor(n, 20, 20.0 * 6.0 * n as f64 / 8.0);
    println!(
        "{n}x{n}x{} cubes: {} tetrahedra, {} particles, unknowns {:?}, factor entries {:?}, set-up {:.1} s",
        4 * n,
        sim.mesh.num_cells(),
        sim.particles.len(),
        sim.unknowns(),
        sim.factor_nonzeros(),
        t.elapsed().as_secs_f64()
    );
    for _ in 0..3 {
        let mut times = PhaseTimes::default();
        let t = std::time::Instant::now();
        let r = sim.step(0.01, &mut times).unwrap();
        println!(
            "step {}: {:.2} s (advect {:.2}, density {:.2}, momentum {:.2}, Stokes assembly {:.2}, Stokes solve {:.2} of which factorisation {:.2}, update {:.2}, diagnostics {:.2}); div {:.1e}",
            r.step,
            t.elapsed().as_secs_f64(),
            times.advect,
            times.project_density,
            times.project_momentum,
            times.stokes_assemble,
            times.stokes_solve,
            times.stokes_factorisation,
            times.particle_update,
            times.diagnostics,
            r.div_u_max
        );
    }
}
