//! HDG Stokes solver (docs/method.md#hdg-stokes-step, validation.md#hdg-stokes-manufactured-solutions): manufactured-solution rates for k = 1, 2, 3
//! (steady; variable ρ and μ with the Backward-Euler term), the unsteady reference test, a
//! periodic channel, free slip, a traction-free hydrostatic column, pointwise divergence and
//! normal continuity, reuse of the symbolic factorisation, and typed errors.
//!
//! Run with `cargo test --release --test stokes`.

use pmflow::fem::{DgField, LagrangeTriangle, TraceKind};
use pmflow::mesh::{rectangle, Diagonal, Mesh, Side};
use pmflow::stokes::diagnostics::{
    boundary_normal_leak, divergence_l2, normal_jump_max, pressure_l2_error, velocity_l2_error,
};
use pmflow::stokes::manufactured::{
    solve_manufactured, ManufacturedProblem, ManufacturedResult, VariableCoefficients,
};
use pmflow::stokes::{
    constant_field, manufactured, BackwardEuler, BoundaryConditions, StokesCoefficients,
    StokesError, StokesInputs, StokesParameters, StokesSolution, StokesSolver, WallCondition,
};

const ROUND_OFF: f64 = 1e-12;

fn unit_square(n: usize, diagonal: Diagonal) -> Mesh {
    rectangle([[0.0, 0.0], [1.0, 1.0]], [n, n], diagonal, [false; 2]).unwrap()
}

/// Pointwise divergence-free, normal-continuous, no normal leak on strong walls (method.md#divergence-free-velocity, method.md#stokes-boundary-conditions).
/// The Rayleigh–Taylor channel: `[0, 1] × [0, height]`, crossed cells, periodic in x, no-slip
/// top and bottom.
fn periodic_channel(cells: [usize; 2], height: f64) -> (Mesh, BoundaryConditions) {
    let mesh = rectangle(
        [[0.0, 0.0], [1.0, height]],
        cells,
        Diagonal::Crossed,
        [true, false],
    )
    .unwrap();
    let bcs = BoundaryConditions::no_slip()
        .with_side(Side::Left, WallCondition::Periodic)
        .with_side(Side::Right, WallCondition::Periodic);
    (mesh, bcs)
}

/// Inputs of one Backward Euler step from `u*` = `us` under gravity (0, −1), no extra force.
fn falling_step<'a>(
    rho: &'a DgField,
    mu: &'a DgField,
    us: &'a DgField,
    dt: f64,
) -> StokesInputs<'a> {
    StokesInputs {
        density: rho,
        viscosity: mu,
        time_step: Some(BackwardEuler {
            dt,
            previous_velocity: us,
        }),
        gravity: [0.0, -1.0],
        force: None,
    }
}

/// `ρ` = 3 above the interface `y = interface(x)`, 1 below (DG P1), and `μ = ρ / 256`.
fn two_fluid(mesh: &Mesh, interface: impl Fn(f64) -> f64 + Sync) -> (DgField, DgField) {
    let rho = DgField::interpolate(mesh, &LagrangeTriangle::new(1), 1, |x, o| {
        o[0] = if x[1] > interface(x[0]) { 3.0 } else { 1.0 }
    });
    let mut mu = rho.clone();
    mu.values.iter_mut().for_each(|v| *v /= 256.0);
    (rho, mu)
}

fn assert_solenoidal(mesh: &Mesh, s: &StokesSolution, check_leak: bool, what: &str) {
    let div = divergence_l2(mesh, &s.velocity);
    let jump = normal_jump_max(mesh, &s.velocity);
    assert!(div <= ROUND_OFF, "{what}: ‖∇·u_h‖ = {div:e}");
    assert!(
        jump.quadrature <= ROUND_OFF,
        "{what}: jump (Gauss) = {:e}",
        jump.quadrature
    );
    assert!(
        jump.endpoints <= ROUND_OFF,
        "{what}: jump (ends) = {:e}",
        jump.endpoints
    );
    if check_leak {
        let leak = boundary_normal_leak(
            mesh,
            &s.velocity,
            &s.facet_velocity,
            &s.facet_velocity_space,
        );
        assert!(
            leak.max() <= ROUND_OFF,
            "{what}: boundary leak = {:e}",
            leak.max()
        );
    }
}

fn rates(results: &[ManufacturedResult], sizes: &[usize]) -> (f64, f64) {
    let m = results.len() - 1;
    let h = (sizes[m] as f64 / sizes[m - 1] as f64).ln();
    (
        (results[m - 1].u_l2_error / results[m].u_l2_error).ln() / h,
        (results[m - 1].p_l2_error / results[m].p_l2_error).ln() / h,
    )
}

/// The variable-coefficient problem of `cases/stokes_mms.toml` (its defaults `dt`, `gravity`).
const VARIABLE: VariableCoefficients = VariableCoefficients {
    dt: 0.05,
    gravity: [0.0, -1.0],
};

fn convergence_study(kind: ManufacturedProblem, facet: TraceKind, sizes: &[usize]) {
    for k in 1..=3 {
        let mut results = Vec::new();
        for &n in sizes {
            let mesh = unit_square(n, Diagonal::Right);
            let params = StokesParameters::new(k).with_facet_velocity(facet);
            let r = solve_manufactured(&mesh, params, kind).unwrap();
            println!(
                "{kind:?} {facet:?} k={k} n={n:3}: ‖u−u_h‖ {:.3e} ‖p−p_h‖ {:.3e} ‖∇·u_h‖ {:.1e} jump {:.1e} leak {:.1e} res {:.1e}",
                r.u_l2_error, r.p_l2_error, r.div_u_l2, r.normal_jump_max, r.boundary_leak_max,
                r.statistics.relative_residual
            );
            assert!(
                r.div_u_l2 <= ROUND_OFF,
                "k {k} n {n}: ‖∇·u_h‖ = {:e}",
                r.div_u_l2
            );
            assert!(
                r.normal_jump_max <= ROUND_OFF,
                "k {k} n {n}: jump = {:e}",
                r.normal_jump_max
            );
            assert!(
                r.boundary_leak_max <= ROUND_OFF,
                "k {k} n {n}: leak = {:e}",
                r.boundary_leak_max
            );
            results.push(r);
        }
        let (ru, rp) = rates(&results, sizes);
        println!("{kind:?} {facet:?} k={k}: rates u {ru:.3} p {rp:.3}");
        assert!(
            ru >= k as f64 + 0.85,
            "{kind:?} {facet:?} k {k}: velocity rate {ru:.3}"
        );
        assert!(
            rp >= k as f64 - 0.15,
            "{kind:?} {facet:?} k {k}: pressure rate {rp:.3}"
        );
    }
}

#[test]
fn steady_rates_continuous_facet_velocity() {
    convergence_study(
        ManufacturedProblem::Steady,
        TraceKind::Continuous,
        &[4, 8, 16, 32],
    );
}

#[test]
fn steady_rates_discontinuous_facet_velocity() {
    convergence_study(
        ManufacturedProblem::Steady,
        TraceKind::Discontinuous,
        &[4, 8, 16, 32],
    );
}

#[test]
fn variable_density_and_viscosity_rates() {
    convergence_study(
        ManufacturedProblem::Variable(VARIABLE),
        TraceKind::Continuous,
        &[4, 8, 16, 32],
    );
}

#[test]
fn variable_density_and_viscosity_rates_discontinuous() {
    convergence_study(
        ManufacturedProblem::Variable(VARIABLE),
        TraceKind::Discontinuous,
        &[4, 8, 16, 32],
    );
}

/// validation.md#hdg-stokes-manufactured-solutions unsteady unit test: 15 × 15, k = 1, ν = 1, Δt = 0.025, 20 steps, u = sin t U,
/// p = sin t P; force at t^{n+1} in step 1 and at t^{n+1} − Δt/2 afterwards.
#[test]
fn unsteady_reference_test() {
    let mesh = unit_square(15, Diagonal::Right);
    let params = StokesParameters::new(1).with_facet_velocity(TraceKind::Discontinuous);
    let mut solver = StokesSolver::new(&mesh, params, &BoundaryConditions::no_slip()).unwrap();
    let one = constant_field(&mesh, 1.0);
    let dt = 0.025;
    let mut u = DgField::zeros(mesh.num_cells(), 1, 2);
    let mut t = 0.0;
    let mut last = None;
    for step in 1..=20 {
        let t_new = t + dt;
        let t_force = if step == 1 { t_new } else { t_new - 0.5 * dt };
        let force = move |x: [f64; 2]| manufactured::unsteady_force(t_force, x);
        let s = solver
            .solve(
                &mesh,
                &StokesInputs {
                    density: &one,
                    viscosity: &one,
                    time_step: Some(BackwardEuler {
                        dt,
                        previous_velocity: &u,
                    }),
                    gravity: [0.0, 0.0],
                    force: Some(&force),
                },
            )
            .unwrap();
        assert_solenoidal(&mesh, &s, true, &format!("step {step}"));
        assert_eq!(s.statistics.factorisations, step);
        t = t_new;
        u = s.velocity.clone();
        last = Some(s);
    }
    let s = last.unwrap();
    let eu = velocity_l2_error(&mesh, &s.velocity, |x| {
        let v = manufactured::velocity(x);
        [t.sin() * v[0], t.sin() * v[1]]
    });
    let ep = pressure_l2_error(&mesh, &s.pressure, |x| t.sin() * manufactured::pressure(x));
    println!("unsteady: t = {t}, ‖u−u_h‖ = {eu:.3e}, ‖p−p_h‖ = {ep:.3e}");
    assert!((t - 0.5).abs() < 1e-12);
    assert!(eu < 1.5e-4, "‖u − u_h‖ = {eu:e}");
    assert!(ep < 1e-2, "‖p − p_h‖ = {ep:e}");
}

/// Periodic in x, no-slip at y = 0, 1, body force (f, 0): u = (f/(2μ) y(1 − y), 0), p = const,
/// which lies in the k = 2 space: reproduced to round-off.
#[test]
fn periodic_channel_parabola() {
    for (diagonal, facet) in [
        (Diagonal::Right, TraceKind::Continuous),
        (Diagonal::Crossed, TraceKind::Continuous),
        (Diagonal::LeftRight, TraceKind::Discontinuous),
    ] {
        let mesh = rectangle([[0.0, 0.0], [2.0, 1.0]], [6, 4], diagonal, [true, false]).unwrap();
        let bcs = BoundaryConditions::no_slip()
            .with_side(Side::Left, WallCondition::Periodic)
            .with_side(Side::Right, WallCondition::Periodic);
        let params = StokesParameters::new(2).with_facet_velocity(facet);
        let mut solver = StokesSolver::new(&mesh, params, &bcs).unwrap();
        let (mu, f) = (0.3, 1.7);
        let mu_field = constant_field(&mesh, mu);
        let rho = constant_field(&mesh, 2.0);
        // drive with gravity: ρ g = (f, 0)
        let s = solver
            .solve(
                &mesh,
                &StokesInputs {
                    density: &rho,
                    viscosity: &mu_field,
                    time_step: None,
                    gravity: [f / 2.0, 0.0],
                    force: None,
                },
            )
            .unwrap();
        let exact = |x: [f64; 2]| [f / (2.0 * mu) * x[1] * (1.0 - x[1]), 0.0];
        let eu = velocity_l2_error(&mesh, &s.velocity, exact);
        let ep = pressure_l2_error(&mesh, &s.pressure, |_| 0.0);
        // facet velocity: nodal values of the parabola
        let mut eub = 0.0f64;
        for (f_idx, facet_data) in mesh.facets.iter().enumerate() {
            let dofs = s.facet_velocity_space.facet_dofs(f_idx);
            let [a, b] = facet_data.vertices;
            let (pa, pb) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
            for (r, &d) in dofs.iter().enumerate() {
                let t = r as f64 / 2.0;
                let x = [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])];
                let e = exact(x);
                let d = d as usize;
                eub = eub.max((s.facet_velocity[2 * d] - e[0]).abs());
                eub = eub.max((s.facet_velocity[2 * d + 1] - e[1]).abs());
            }
        }
        println!("channel {diagonal:?} {facet:?}: ‖u−u_h‖ {eu:.2e}, ‖p−p_h‖ {ep:.2e}, max|ū−u| {eub:.2e}");
        assert!(eu <= 1e-10, "{diagonal:?}: ‖u − u_h‖ = {eu:e}");
        assert!(ep <= 1e-10, "{diagonal:?}: ‖p − p_h‖ = {ep:e}");
        assert!(eub <= 1e-10, "{diagonal:?}: facet velocity error {eub:e}");
        assert_solenoidal(&mesh, &s, true, "channel");
        assert!(s.statistics.pinned_pressure.is_some());
    }
}

/// Free slip on all walls: U = (sin πx cos πy, −cos πx sin πy) is divergence-free with U·n = 0
/// and zero shear stress (ε_xy ≡ 0) on the sides of the unit square; with P = x(1 − x) and
/// constant μ the force is f = −μΔU + ∇P = 2π²μ U + ∇P.
#[test]
fn free_slip_strong_and_penalty() {
    use std::f64::consts::PI;
    let exact = |x: [f64; 2]| {
        [
            (PI * x[0]).sin() * (PI * x[1]).cos(),
            -(PI * x[0]).cos() * (PI * x[1]).sin(),
        ]
    };
    let mu = 1.0;
    let force = move |x: [f64; 2]| {
        let u = exact(x);
        let dp = manufactured::pressure_gradient(x);
        [
            2.0 * PI * PI * mu * u[0] + dp[0],
            2.0 * PI * PI * mu * u[1] + dp[1],
        ]
    };
    for (condition, strong) in [
        (WallCondition::FreeSlip, true),
        (WallCondition::FreeSlipPenalty, false),
    ] {
        for k in 1..=2 {
            let mut errors = Vec::new();
            let sizes = [8, 16];
            for &n in &sizes {
                let mesh = unit_square(n, Diagonal::Crossed);
                let bcs = BoundaryConditions {
                    default: Some(condition),
                    by_name: Vec::new(),
                    ..BoundaryConditions::no_slip()
                };
                let mut solver = StokesSolver::new(&mesh, StokesParameters::new(k), &bcs).unwrap();
                let one = constant_field(&mesh, mu);
                let s = solver
                    .solve(
                        &mesh,
                        &StokesInputs {
                            density: &one,
                            viscosity: &one,
                            time_step: None,
                            gravity: [0.0, 0.0],
                            force: Some(&force),
                        },
                    )
                    .unwrap();
                // strong: ū·n = 0 exactly, so u_h·n = 0 to round-off; penalty: O(1/P_fs)
                assert_solenoidal(&mesh, &s, strong, &format!("{condition:?} k {k} n {n}"));
                if !strong {
                    let leak = boundary_normal_leak(
                        &mesh,
                        &s.velocity,
                        &s.facet_velocity,
                        &s.facet_velocity_space,
                    );
                    assert!(leak.max() < 1e-8, "penalty leak {:e}", leak.max());
                }
                let eu = velocity_l2_error(&mesh, &s.velocity, exact);
                let ep = pressure_l2_error(&mesh, &s.pressure, manufactured::pressure);
                println!(
                    "{condition:?} k={k} n={n}: ‖u−u_h‖ {eu:.3e} ‖p−p_h‖ {ep:.3e} residual {:.1e} (refined {})",
                    s.statistics.relative_residual, s.statistics.refinement_steps
                );
                errors.push((eu, ep));
            }
            let ru = (errors[0].0 / errors[1].0).log2();
            let rp = (errors[0].1 / errors[1].1).log2();
            println!("{condition:?} k={k}: rates u {ru:.2} p {rp:.2}");
            assert!(
                ru >= k as f64 + 0.85,
                "{condition:?} k {k}: velocity rate {ru}"
            );
            assert!(
                rp >= k as f64 - 0.15,
                "{condition:?} k {k}: pressure rate {rp}"
            );
        }
    }
}

/// Traction-free top, no-slip elsewhere, gravity (0, −1), ρ = 1: the hydrostatic state u = 0,
/// p = 1 − y (p = 0 at the free top) is in the k = 2 space; the pressure level is fixed by the
/// boundary, so no dof is pinned and no shift applied.
#[test]
fn traction_free_hydrostatic_column() {
    let mesh = unit_square(5, Diagonal::LeftRight);
    let bcs = BoundaryConditions::no_slip().with_side(Side::Top, WallCondition::TractionFree);
    let mut solver = StokesSolver::new(&mesh, StokesParameters::new(2), &bcs).unwrap();
    let one = constant_field(&mesh, 1.0);
    let s = solver
        .solve(
            &mesh,
            &StokesInputs {
                density: &one,
                viscosity: &one,
                time_step: None,
                gravity: [0.0, -1.0],
                force: None,
            },
        )
        .unwrap();
    assert!(s.statistics.pinned_pressure.is_none());
    assert_eq!(s.statistics.pressure_shift, 0.0);
    let umax = s.velocity.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let basis = LagrangeTriangle::new(1);
    let exact = DgField::interpolate(&mesh, &basis, 1, |x, o| o[0] = 1.0 - x[1]);
    let pmax = s
        .pressure
        .values
        .iter()
        .zip(&exact.values)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!("hydrostatic: max|u_h| {umax:.2e}, max|p_h − (1−y)| {pmax:.2e}");
    assert!(umax < 1e-12, "max |u_h| = {umax:e}");
    assert!(pmax < 1e-12, "max |p_h − (1 − y)| = {pmax:e}");
    assert_solenoidal(&mesh, &s, false, "hydrostatic");
}

/// The second solve with new coefficient values reuses the symbolic analysis and gives the same
/// answer as a fresh solver; the result does not depend on the number of threads.
#[test]
fn second_solve_reuses_symbolic_analysis() {
    let (mesh, bcs) = periodic_channel([6, 12], 2.0);
    let (rho_a, mu_a) = two_fluid(&mesh, |_| 1.0);
    let (rho_b, mu_b) = two_fluid(&mesh, |x| 1.0 + 0.1 * (6.0 * x).cos());
    let us = DgField::zeros(mesh.num_cells(), 1, 2);
    let (ra, ma) = (&rho_a, &mu_a);
    let (rb, mb) = (&rho_b, &mu_b);
    let solve = |solver: &mut StokesSolver, rho: &DgField, mu: &DgField| {
        solver
            .solve(&mesh, &falling_step(rho, mu, &us, 1e-3))
            .unwrap()
    };
    let mut solver = StokesSolver::new(&mesh, StokesParameters::new(1), &bcs).unwrap();
    let first = solve(&mut solver, ra, ma);
    let second = solve(&mut solver, rb, mb);
    assert_eq!(first.statistics.factorisations, 1);
    assert_eq!(second.statistics.factorisations, 2);
    assert_eq!(
        first.statistics.factor_nonzeros,
        second.statistics.factor_nonzeros
    );
    let mut fresh = StokesSolver::new(&mesh, StokesParameters::new(1), &bcs).unwrap();
    let reference = solve(&mut fresh, rb, mb);
    let diff = second
        .velocity
        .values
        .iter()
        .zip(&reference.velocity.values)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let scale = reference
        .velocity
        .values
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 1e-6, "the density contrast drives a flow");
    assert!(
        diff <= 1e-12 * scale,
        "reused vs fresh: {diff:e} (scale {scale:e})"
    );
    assert_solenoidal(&mesh, &second, true, "reuse");
    // one thread vs the default pool: bit-identical assembly, identical answer
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let serial = pool.install(|| {
        let mut s = StokesSolver::new(&mesh, StokesParameters::new(1), &bcs).unwrap();
        solve(&mut s, rb, mb)
    });
    let diff = serial
        .velocity
        .values
        .iter()
        .zip(&reference.velocity.values)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff <= 1e-12 * scale, "serial vs parallel: {diff:e}");
}

/// `prepare` (matrix and factorisation from ρ, μ, Δt) — or its two stages `assemble_matrix`
/// and `factor_matrix` — then `solve_prepared` (load) is the same computation as `solve`, bit
/// for bit; a load without its matrix, or with another Δt, is refused.
#[test]
fn prepared_matrix_then_load_equals_one_solve() {
    let (mesh, bcs) = periodic_channel([6, 12], 2.0);
    let (rho, mu) = two_fluid(&mesh, |x| 1.0 + 0.1 * (6.0 * x).cos());
    let basis = LagrangeTriangle::new(1);
    let us = DgField::interpolate(&mesh, &basis, 2, |x, o| {
        o[0] = (3.0 * x[1]).sin();
        o[1] = 0.2 * x[0];
    });
    let inputs = |dt: f64| falling_step(&rho, &mu, &us, dt);
    let mut one = StokesSolver::new(&mesh, StokesParameters::new(1), &bcs).unwrap();
    let reference = one.solve(&mesh, &inputs(1e-3)).unwrap();
    let mut split = StokesSolver::new(&mesh, StokesParameters::new(1), &bcs).unwrap();
    assert!(matches!(
        split.solve_prepared(&mesh, &inputs(1e-3)),
        Err(StokesError::NotPrepared)
    ));
    let coefficients = |dt: f64| StokesCoefficients {
        density: &rho,
        viscosity: &mu,
        dt: Some(dt),
    };
    split.prepare(&mesh, &coefficients(2e-3)).unwrap();
    assert!(matches!(
        split.solve_prepared(&mesh, &inputs(1e-3)),
        Err(StokesError::NotPrepared)
    ));
    split.prepare(&mesh, &coefficients(1e-3)).unwrap();
    let out = split.solve_prepared(&mesh, &inputs(1e-3)).unwrap();
    assert_eq!(out.velocity.values, reference.velocity.values);
    assert_eq!(out.pressure.values, reference.pressure.values);
    assert_eq!(out.facet_velocity, reference.facet_velocity);
    // the prepared matrix is used once
    assert!(matches!(
        split.solve_prepared(&mesh, &inputs(1e-3)),
        Err(StokesError::NotPrepared)
    ));
    // the staged preparation (assembly, then factorisation) is the same computation; a load
    // after the assembly alone factorises on demand
    assert!(matches!(
        split.factor_matrix(),
        Err(StokesError::NotPrepared)
    ));
    split.assemble_matrix(&mesh, &coefficients(1e-3)).unwrap();
    split.factor_matrix().unwrap();
    let staged = split.solve_prepared(&mesh, &inputs(1e-3)).unwrap();
    assert_eq!(staged.velocity.values, reference.velocity.values);
    assert_eq!(staged.facet_velocity, reference.facet_velocity);
    split.assemble_matrix(&mesh, &coefficients(1e-3)).unwrap();
    let lazy = split.solve_prepared(&mesh, &inputs(1e-3)).unwrap();
    assert_eq!(lazy.velocity.values, reference.velocity.values);
    assert_eq!(lazy.pressure.values, reference.pressure.values);
}

#[test]
fn errors_are_typed() {
    let mesh = unit_square(3, Diagonal::Right);
    let mut solver = StokesSolver::new(
        &mesh,
        StokesParameters::new(1),
        &BoundaryConditions::no_slip(),
    )
    .unwrap();
    let one = constant_field(&mesh, 1.0);
    let mut zero_mu = constant_field(&mesh, 1.0);
    zero_mu.values[4] = 0.0;
    let steady = |rho: &DgField, mu: &DgField, solver: &mut StokesSolver, mesh: &Mesh| {
        solver.solve(
            mesh,
            &StokesInputs {
                density: rho,
                viscosity: mu,
                time_step: None,
                gravity: [0.0, -1.0],
                force: None,
            },
        )
    };
    // μ = 0 in cell 4: the steady local block is singular there
    match steady(&one, &zero_mu, &mut solver, &mesh) {
        Err(StokesError::LocalSolve { cell: 4, .. }) => {}
        other => panic!("expected LocalSolve in cell 4, got {:?}", other.map(|_| ())),
    }
    let vector = DgField::zeros(mesh.num_cells(), 1, 2);
    assert!(matches!(
        steady(&vector, &one, &mut solver, &mesh),
        Err(StokesError::FieldShape {
            field: "density",
            ..
        })
    ));
    let mut nan = constant_field(&mesh, 1.0);
    nan.values[7] = f64::NAN;
    assert!(matches!(
        steady(&one, &nan, &mut solver, &mesh),
        Err(StokesError::NonFinite { cell: 7, .. })
    ));
    let other = unit_square(4, Diagonal::Right);
    let one4 = constant_field(&other, 1.0);
    assert!(matches!(
        steady(&one4, &one4, &mut solver, &other),
        Err(StokesError::MeshMismatch { .. })
    ));
    assert!(matches!(
        StokesSolver::new(
            &mesh,
            StokesParameters::new(4),
            &BoundaryConditions::no_slip()
        ),
        Err(StokesError::UnsupportedDegree(4))
    ));
    // still usable after errors
    assert!(steady(&one, &one, &mut solver, &mesh).is_ok());
}

/// `cases/stokes_mms.toml` parses and its study (n = 4…32, k = 1, 2, 3) gives the asserted
/// rates through the same `app::stokes_study::run` the CLI calls, for both problem kinds.
#[test]
fn case_file_convergence_study() {
    use pmflow::app::stokes_study::{
        format_table, run, ConvergenceConfig, ConvergenceRow, ProblemKind, StudyError,
    };
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/stokes_mms.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let mut config: ConvergenceConfig = toml::from_str(&text).unwrap();
    for kind in [ProblemKind::Steady, ProblemKind::Variable] {
        config.problem.kind = kind;
        let rows = run(&config, |_| {}).unwrap();
        println!("{kind:?}\n{}", format_table(&rows));
        assert_eq!(rows.len(), 3 * 4);
        assert_eq!(
            ConvergenceRow::COLUMNS.join(","),
            "k,cells,u_l2_error,u_rate,p_l2_error,p_rate,div_u_l2,normal_jump_max,wall_s"
        );
        for row in &rows {
            assert_eq!(row.to_csv_line().split(',').count(), 9);
            assert!(row.div_u_l2 <= ROUND_OFF && row.normal_jump_max <= ROUND_OFF);
        }
        for k in 1..=3 {
            let last = rows.iter().rfind(|r| r.k == k).unwrap();
            assert_eq!(last.cells, 2 * 32 * 32);
            assert!(
                last.u_rate.unwrap() >= k as f64 + 0.85,
                "{kind:?} k {k}: {:?}",
                last.u_rate
            );
            assert!(
                last.p_rate.unwrap() >= k as f64 - 0.15,
                "{kind:?} k {k}: {:?}",
                last.p_rate
            );
        }
    }
    config.mesh.domain = [[0.0, 0.0], [2.0, 1.0]];
    assert!(matches!(run(&config, |_| {}), Err(StudyError::Config(_))));
}

/// Nested dissection on the crossed, x-periodic mesh of the Rayleigh–Taylor case (where dofs on
/// one line share coordinates and a careless median split gives ragged separators) needs fewer
/// factor entries than AMD, and the solve with it matches the AMD solve.
#[test]
fn nested_dissection_beats_amd_on_the_crossed_periodic_mesh() {
    use pmflow::linalg::{
        nested_dissection, Factorization, Ordering, ScatterPlan, SymmetricSolver,
    };
    use pmflow::stokes::StokesSpaces;
    let (mesh, bcs) = periodic_channel([24, 96], 4.0);
    let spaces = StokesSpaces::new(&mesh, 1, TraceKind::Continuous).unwrap();
    let plan = ScatterPlan::build(
        spaces.num_condensed_dofs(),
        spaces.condensed_local_dim(),
        &spaces.condensed_cell_dofs(&mesh),
    );
    let order = nested_dissection(&plan, &mesh.cell_centroids());
    let mut sorted = order.clone();
    sorted.sort_unstable();
    assert!(
        sorted.iter().enumerate().all(|(i, &d)| i == d),
        "a permutation"
    );
    let nd =
        SymmetricSolver::analyse_ordered(&plan, Factorization::Cholesky, Some(&order)).unwrap();
    let amd = SymmetricSolver::analyse(&plan, Factorization::Cholesky).unwrap();
    assert!(
        (nd.factor_nnz() as f64) < 0.95 * amd.factor_nnz() as f64,
        "nested dissection {} vs AMD {} factor entries",
        nd.factor_nnz(),
        amd.factor_nnz()
    );
    // same answer with either ordering
    let (rho, mu) = two_fluid(&mesh, |x| 2.0 + 0.1 * (std::f64::consts::TAU * x).cos());
    let us = DgField::zeros(mesh.num_cells(), 1, 2);
    let solve = |ordering: Ordering| {
        let mut p = StokesParameters::new(1);
        p.ordering = ordering;
        StokesSolver::new(&mesh, p, &bcs)
            .unwrap()
            .solve(&mesh, &falling_step(&rho, &mu, &us, 1e-3))
            .unwrap()
    };
    let (a, b) = (solve(Ordering::NestedDissection), solve(Ordering::Amd));
    let scale = b.velocity.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a
        .velocity
        .values
        .iter()
        .zip(&b.velocity.values)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    // different elimination orders round differently: the two answers agree to the
    // conditioning of the condensed system times its relative residual (≈ 1e-14), measured
    // 2.1e-10 relative here, so 1e-8 still catches any wrong permutation (an O(1) error)
    assert!(
        scale > 1e-6 && diff <= 1e-8 * scale,
        "ND vs AMD: {diff:e} (scale {scale:e})"
    );
    assert!(a.statistics.relative_residual <= 1e-12 && b.statistics.relative_residual <= 1e-12);
    assert_solenoidal(&mesh, &a, true, "nested dissection");
}
