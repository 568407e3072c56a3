//! The translating pulse (docs/validation.md#translating-pulse-table-1) on tetrahedra: the
//! same particle–projection loop as the 2D study (`flow::scalar::ScalarTransport::step`),
//! here through the library API on the triply periodic unit cube. `ψ = sin(2πx) sin(2πy)
//! sin(2πz)` translates with `a = (1, 1, 1)`; the particles move with RK3 (exact for a
//! constant velocity) and carry their initial values; each step the PDE-constrained
//! projection rebuilds `ψ_h`. Asserted: the eq. (14) residual of every step and the global
//! mass error at round-off, and the observed `L²` rates within 0.15 of `k + 1`.

use pmflow::fem::{CellTables, DgField, LagrangeTetrahedron};
use pmflow::linalg::ReusePolicy;
use pmflow::mesh::cuboid;
use pmflow::particles::{advect, seed, ButcherTableau, ConstantVelocity, Tracker};
use pmflow::projection::{
    Advection, ParticleView, PdeProjection, PdeProjectionInput, PdeProjectionParams,
};
use std::f64::consts::PI;

/// The pulse translated by `a t`, `a = (1, 1, 1)`.
fn exact(x: [f64; 3], t: f64) -> f64 {
    x.iter().map(|xi| (2.0 * PI * (xi - t)).sin()).product()
}

/// What one run to `t_end` measured.
struct Run {
    l2_error: f64,
    max_residual: f64,
    mass_error: f64,
    cells: usize,
    particles: usize,
    unknowns: usize,
    refactorisations: usize,
    seconds: f64,
    /// Seconds in the projections' assembly, factorisation and solves, summed over the steps.
    phases: [f64; 3],
}

/// `DG P_k` on `n³` cubes (6 tetrahedra each) with `lattice` particles per direction,
/// `steps` steps to `t_end`.
fn run(k: usize, n: usize, lattice: usize, steps: usize, t_end: f64) -> Run {
    let start = std::time::Instant::now();
    let mesh = cuboid([[0.0; 3], [1.0; 3]], [n; 3], [true; 3]).unwrap();
    let basis = LagrangeTetrahedron::new(k);
    let mut psi = DgField::interpolate(&mesh, &basis, 1, |x, o| o[0] = exact(x, 0.0));
    let tracker = Tracker::new(&mesh, &[]);
    let mut particles = seed::regular_lattice(&mesh, &tracker.locator, [lattice; 3]);
    let value = particles.add_property(1);
    {
        let (x, cells, v) = particles.split_property_mut(value);
        for p in 0..x.len() {
            let mut o = [0.0];
            psi.eval(&mesh, &basis, cells[p] as usize, x[p], &mut o);
            v[p] = o[0];
        }
    }
    let params = PdeProjectionParams {
        beta: 1e-6,
        zeta: 0.0,
        ordering: Default::default(),
        backend: Default::default(),
    };
    let mut projection = PdeProjection::new_tetrahedron(&mesh, k, params).unwrap();
    // the factorisation of the first step preconditions the later ones (the 3D factorisation
    // dominates the cost); conservation (eq. 14) holds for any facet vector
    projection.set_reuse(Some(ReusePolicy {
        rel_tol: 1e-12,
        max_iterations: 6,
        max_age: 50,
    }));
    let m0 = projection.integral(&psi)[0];
    let a = [1.0; 3];
    let dt = t_end / steps as f64;
    let mut max_residual: f64 = 0.0;
    let mut phases = [0.0; 3];
    let mut refactorisations = 0;
    for step in 1..=steps {
        advect(
            &mesh,
            &tracker,
            &mut particles,
            &ConstantVelocity(a),
            dt,
            &ButcherTableau::RK3,
        )
        .unwrap();
        particles.resort_on_schedule(step);
        let old = projection.cell_integrals(&psi);
        let out = projection
            .project(
                &mesh,
                &PdeProjectionInput {
                    particles: ParticleView {
                        x: &particles.x,
                        offsets: particles.offsets(),
                        order: particles.order(),
                        values: particles.property(value),
                        dim: 1,
                    },
                    dt,
                    old_integrals: &old,
                    advection: Advection::Constant(a),
                    cell_weight: None,
                    facet_weight: None,
                    dirichlet: None,
                },
            )
            .unwrap();
        assert_eq!(
            out.sparse_cells.0, 0,
            "cells with fewer than dim P_k particles"
        );
        max_residual = max_residual.max(out.local_residual);
        refactorisations += usize::from(projection.last_solve().refactored);
        let t = out.timings;
        phases[0] += t.assemble;
        phases[1] += t.factor;
        phases[2] += t.solve + t.back_substitute;
        psi = out.field;
    }
    let tables = CellTables::new(&basis, 2 * k + 6);
    Run {
        l2_error: psi.l2_error(&mesh, &tables, |x, o| o[0] = exact(x, t_end)),
        max_residual,
        mass_error: (projection.integral(&psi)[0] - m0).abs(),
        cells: mesh.num_cells(),
        particles: particles.len(),
        unknowns: projection.num_unknowns(),
        refactorisations,
        seconds: start.elapsed().as_secs_f64(),
        phases,
    }
}

/// Three refinements `n, 2n, 4n` of degree `k` (lattice `c n` points per direction, `Δt ∝ h`):
/// conservation at round-off at every level, the last rate within 0.15 of `k + 1`. With
/// `a Δt` a whole number of lattice spacings (`t_end / steps0 = m / (c n)`), the periodic
/// lattice moves onto itself every step, so no cell runs short of particles.
fn study(k: usize, n0: usize, c: usize, steps0: usize, t_end: f64) {
    let mut prev: Option<f64> = None;
    for level in 0..3 {
        let s = 1 << level;
        let r = run(k, n0 * s, c * n0 * s, steps0 * s, t_end);
        let rate = prev.map_or(f64::NAN, |e| (e / r.l2_error).log2());
        println!(
            "k {k} n {:>2}: {:>6} cells, {:>7} particles, {:>6} unknowns, error {:.3e}, rate {rate:.3}, \
             residual {:.1e}, mass error {:.1e}, {:.2} s (assembly {:.2}, factor {:.2} ({} times), solve {:.2})",
            n0 * s,
            r.cells,
            r.particles,
            r.unknowns,
            r.l2_error,
            r.max_residual,
            r.mass_error,
            r.seconds,
            r.phases[0],
            r.phases[1],
            r.refactorisations,
            r.phases[2]
        );
        assert!(
            r.max_residual <= 1e-13,
            "k {k} level {level}: residual {:e}",
            r.max_residual
        );
        assert!(
            r.mass_error <= 1e-14,
            "k {k} level {level}: mass error {:e}",
            r.mass_error
        );
        if level == 2 {
            let want = (k + 1) as f64;
            assert!((rate - want).abs() <= 0.15, "k {k}: rate {rate} vs {want}");
        }
        prev = Some(r.l2_error);
    }
}

/// k = 1 on 4³, 8³, 16³ cubes to `t = 1` (4, 8, 16 steps; ≈ 16 s in release on two cores).
#[test]
fn translating_pulse_on_tetrahedra_k1() {
    study(1, 4, 4, 4, 1.0);
}

/// k = 2 on 3³, 6³, 12³ cubes to `t = 4/15` (1, 2, 4 steps; ≈ 30 s: the 3D factorisations
/// dominate, and the stale factor does not precondition these steps well enough).
#[test]
fn translating_pulse_on_tetrahedra_k2() {
    study(2, 3, 5, 1, 4.0 / 15.0);
}

/// k = 2 to `t = 1` (5, 10, 20 steps; ≈ 2.5 min in release on two cores):
/// `cargo test --release --test pulse_3d -- --ignored`.
#[test]
#[ignore]
fn translating_pulse_on_tetrahedra_k2_to_t_1() {
    study(2, 3, 5, 5, 1.0);
}
