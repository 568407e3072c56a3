//! Projection checks of docs/method.md#pde-constrained-projection and method.md#unconstrained-projections (reference unit tests).

use pmflow::fem::{CellTables, DgField, LagrangeTriangle};
use pmflow::mesh::{rectangle, Diagonal, Mesh};
use pmflow::particles::{ParticleBoundary, Particles, Rng, Tracker};
use pmflow::projection::{
    cell_integrals, project_bounded_l2, project_l2, Advection, ParticleView, PdeProjection,
    PdeProjectionInput, PdeProjectionParams,
};

fn unit_square(n: usize) -> Mesh {
    rectangle(
        [[0.0, 0.0], [1.0, 1.0]],
        [n, n],
        Diagonal::Right,
        [false; 2],
    )
    .unwrap()
}

/// `count` uniformly random particles carrying `f(x)` (dim components), sorted by cell.
fn random_particles(
    mesh: &Mesh,
    count: usize,
    dim: usize,
    f: impl Fn([f64; 2], &mut [f64]),
) -> (Particles, pmflow::particles::PropertyId) {
    let tracker = Tracker::new(mesh, &[ParticleBoundary::Closed; 4]);
    let mut rng = Rng::new(10);
    let mut p = Particles::new(mesh.num_cells());
    let id = p.add_property(dim);
    for _ in 0..count {
        let x = [rng.uniform(), rng.uniform()];
        let c = tracker.locator.find(mesh, x).unwrap();
        p.push(x, c);
        let v = p.property_mut(id);
        let len = v.len();
        f(x, &mut v[len - dim..]);
    }
    p.sort_by_cell();
    (p, id)
}

fn view<'a>(p: &'a Particles, id: pmflow::particles::PropertyId) -> ParticleView<'a> {
    ParticleView {
        x: &p.x,
        offsets: p.offsets(),
        order: p.order(),
        values: p.property(id),
        dim: p.property_dim(id),
    }
}

#[test]
fn pde_projection_with_zero_velocity_reproduces_polynomials() {
    // method.md#pde-constrained-projection: a = 0, Δt = 1, ψ_h^n = interpolant of x² (k = 2) or y² (k = 3), 40×40 mesh,
    // 250 000 random particles with exact values: ‖ψ_h − ψ_h^n‖² < 1e-15 and ‖λ_h‖² < 1e-15.
    let mesh = unit_square(40);
    for (k, f) in [
        (2usize, (|x: [f64; 2]| x[0] * x[0]) as fn([f64; 2]) -> f64),
        (3, |x: [f64; 2]| x[1] * x[1]),
    ] {
        let basis = LagrangeTriangle::new(k);
        let old = DgField::interpolate(&mesh, &basis, 1, |x, o| o[0] = f(x));
        let (p, id) = random_particles(&mesh, 250_000, 1, |x, o| o[0] = f(x));
        let tables = CellTables::new(&basis, 2 * k);
        let integrals = cell_integrals(&mesh, &tables, &old);
        let mut proj = PdeProjection::new(
            &mesh,
            k,
            PdeProjectionParams {
                beta: 1e-6,
                zeta: 0.0,
                ordering: Default::default(),
                backend: Default::default(),
            },
        )
        .unwrap();
        let out = proj
            .project(
                &mesh,
                &PdeProjectionInput {
                    particles: view(&p, id),
                    dt: 1.0,
                    old_integrals: &integrals,
                    advection: Advection::Constant([0.0, 0.0]),
                    cell_weight: None,
                    facet_weight: None,
                    dirichlet: None,
                },
            )
            .unwrap();
        let err = out
            .field
            .l2_error(&mesh, &CellTables::new(&basis, 2 * k + 2), |x, o| {
                o[0] = f(x)
            });
        assert!(err * err < 1e-15, "k={k}: ‖ψ_h − ψ^n‖² = {:e}", err * err);
        let lam2: f64 = (0..mesh.num_cells())
            .map(|c| mesh.cell_geometry(c).area() * out.multiplier[c].powi(2))
            .sum();
        assert!(lam2 < 1e-15, "k={k}: ‖λ‖² = {lam2:e}");
        assert!(
            out.local_residual < 1e-12,
            "residual {:e}",
            out.local_residual
        );
    }
}

#[test]
fn l2_projection_reproduces_quadratics() {
    // method.md#cell-wise-l2-projection: P2 DG on 40×40, 250 000 random particles with x² (scalar) or (x², y²) (vector)
    let mesh = unit_square(40);
    let basis = LagrangeTriangle::new(2);
    let tables = CellTables::new(&basis, 6);
    let (p, id) = random_particles(&mesh, 250_000, 1, |x, o| o[0] = x[0] * x[0]);
    let f = project_l2(&mesh, &basis, &view(&p, id)).unwrap();
    let e = f.l2_error(&mesh, &tables, |x, o| o[0] = x[0] * x[0]);
    assert!(e * e < 1e-15, "scalar {:e}", e * e);
    let (p, id) = random_particles(&mesh, 250_000, 2, |x, o| {
        o[0] = x[0] * x[0];
        o[1] = x[1] * x[1];
    });
    let f = project_l2(&mesh, &basis, &view(&p, id)).unwrap();
    let e = f.l2_error(&mesh, &tables, |x, o| {
        o[0] = x[0] * x[0];
        o[1] = x[1] * x[1];
    });
    assert!(e * e < 1e-15, "vector {:e}", e * e);
}

#[test]
fn bounded_l2_projection_respects_bounds_on_slotted_disk() {
    // method.md#bounded-l2-projection: slotted disk (radius 0.15, centre (0.5, 0.5), slot half-width 0.05, depth 0),
    // −1 inside, −3 outside, k = 1, 2: all dofs in [−3 − 1e-12, −1 + 1e-12].
    let mesh = unit_square(40);
    let disk = |x: [f64; 2]| {
        let r = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)).sqrt();
        let in_slot = (x[0] - 0.5).abs() < 0.05 && x[1] >= 0.5;
        if r < 0.15 && !in_slot {
            -1.0
        } else {
            -3.0
        }
    };
    let (p, id) = random_particles(&mesh, 250_000, 1, |x, o| o[0] = disk(x));
    for k in [1, 2] {
        let basis = LagrangeTriangle::new(k);
        let f = project_bounded_l2(&mesh, &basis, &view(&p, id), -3.0, -1.0).unwrap();
        let (lo, hi) = f.min_max();
        assert!(
            lo >= -3.0 - 1e-12 && hi <= -1.0 + 1e-12,
            "k={k}: [{lo}, {hi}]"
        );
        // and the unbounded fit does overshoot (so the bound is doing work)
        let g = project_l2(&mesh, &basis, &view(&p, id)).unwrap();
        let (glo, ghi) = g.min_max();
        assert!(
            glo < -3.0 - 1e-3 || ghi > -1.0 + 1e-3,
            "k={k}: plain fit [{glo}, {ghi}]"
        );
    }
}

#[test]
fn too_few_particles_is_reported_with_the_cell() {
    let mesh = unit_square(4);
    let basis = LagrangeTriangle::new(1);
    let (p, id) = random_particles(&mesh, 20, 1, |_, o| o[0] = 1.0);
    let err = project_l2(&mesh, &basis, &view(&p, id)).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("cell") && msg.contains("needs at least 3"),
        "{msg}"
    );
}

/// Cells holding fewer than dim P_k particles (the seed's Rayleigh–Taylor run has a few after
/// t ≈ 3 at 60 × 240) still get a conservative PDE projection: the mass constraint, ζ and the
/// facet penalty β make the local system nonsingular, as in the reference. An empty cell is
/// an error naming the cell.
#[test]
fn pde_projection_accepts_sparse_cells_and_rejects_empty_ones() {
    let mesh = unit_square(8);
    let (all, id) = random_particles(&mesh, 128 * 20, 1, |x, o| o[0] = 1.0 + x[0] * x[1]);
    let keep_in = |sparse: &[(usize, usize)]| {
        let mut p = Particles::new(mesh.num_cells());
        let q = p.add_property(1);
        let offsets = all.offsets();
        for c in 0..mesh.num_cells() {
            let limit = sparse
                .iter()
                .find(|(cell, _)| *cell == c)
                .map_or(usize::MAX, |(_, n)| *n);
            for i in (offsets[c] as usize..offsets[c + 1] as usize).take(limit) {
                p.push(all.x[i], c);
                let v = p.property_mut(q);
                let len = v.len();
                v[len - 1] = all.property(id)[i];
            }
        }
        p.sort_by_cell();
        (p, q)
    };
    for (k, zeta) in [(1usize, 0.0), (1, 20.0), (2, 0.0)] {
        let basis = LagrangeTriangle::new(k);
        let old = DgField::interpolate(&mesh, &basis, 1, |x, o| o[0] = 1.0 + x[0] * x[1]);
        let integrals = cell_integrals(&mesh, &CellTables::new(&basis, 2 * k), &old);
        let mut proj = PdeProjection::new(
            &mesh,
            k,
            PdeProjectionParams {
                beta: 1e-6,
                zeta,
                ordering: Default::default(),
                backend: Default::default(),
            },
        )
        .unwrap();
        let mut run = |p: &Particles, q| {
            proj.project(
                &mesh,
                &PdeProjectionInput {
                    particles: view(p, q),
                    dt: 0.01,
                    old_integrals: &integrals,
                    advection: Advection::Constant([0.3, 0.1]),
                    cell_weight: None,
                    facet_weight: None,
                    dirichlet: None,
                },
            )
        };
        // cells 17, 40 and 99 keep 2, 1 and 2 particles (fewer than dim P_k = 3 or 6)
        let (p, q) = keep_in(&[(17, 2), (40, 1), (99, 2)]);
        assert_eq!(
            p.offsets()[41] - p.offsets()[40],
            1,
            "cell 40 keeps one particle"
        );
        let out = run(&p, q).unwrap_or_else(|e| panic!("k={k}, ζ={zeta}: {e}"));
        assert!(out.field.first_non_finite_cell().is_none());
        assert!(
            out.local_residual <= 1e-13,
            "k={k}, ζ={zeta}: eq. (14) residual {:e}",
            out.local_residual
        );
        let (p, q) = keep_in(&[(17, 2), (63, 0)]);
        match run(&p, q) {
            Err(pmflow::projection::ProjectionError::EmptyCell { cell }) => assert_eq!(cell, 63),
            other => panic!(
                "expected EmptyCell, got {:?}",
                other.map(|o| o.local_residual)
            ),
        }
    }
}

/// The `[solver] ordering` of the case reaches the projection's factorisation: AMD and nested
/// dissection give factors of different size.
#[test]
fn projection_honours_the_ordering() {
    let mesh = unit_square(40);
    let nnz = |ordering| {
        let params = PdeProjectionParams {
            beta: 1e-6,
            zeta: 20.0,
            ordering,
            backend: Default::default(),
        };
        PdeProjection::new(&mesh, 1, params).unwrap().factor_nnz()
    };
    let (nd, amd) = (
        nnz(pmflow::linalg::Ordering::NestedDissection),
        nnz(pmflow::linalg::Ordering::Amd),
    );
    assert_ne!(nd, amd, "factor entries: nested dissection {nd}, AMD {amd}");
}
