//! Explicit Runge–Kutta particle advection through a frozen velocity field
//! (docs/method.md#runge-kutta-advection). Every stage position is a displacement from `x^n`, tracked through the
//! mesh (so each stage reflects independently at closed walls, method.md#particle-boundaries).

use super::locate::{LocateError, TrackResult, Tracker};
use super::store::Particles;
use crate::fem::{CellBasis, DgField, LagrangeTriangle};
use crate::mesh::{Mesh, ReferenceCell, Triangle};
use rayon::prelude::*;

/// An explicit Runge–Kutta method as data.
#[derive(Clone, Copy, Debug)]
pub struct ButcherTableau {
    /// Strictly lower-triangular stage coefficients, row `s` has `s` entries.
    pub a: &'static [&'static [f64]],
    /// Weights.
    pub b: &'static [f64],
    /// Nodes (informative: the velocity is frozen).
    pub c: &'static [f64],
}

impl ButcherTableau {
    /// Forward Euler.
    pub const EULER: ButcherTableau = ButcherTableau {
        a: &[&[]],
        b: &[1.0],
        c: &[0.0],
    };
    /// Heun's second-order method.
    pub const RK2: ButcherTableau = ButcherTableau {
        a: &[&[], &[1.0]],
        b: &[0.5, 0.5],
        c: &[0.0, 1.0],
    };
    /// Ralston's third-order method (used for all two-phase runs).
    pub const RK3: ButcherTableau = ButcherTableau {
        a: &[&[], &[0.5], &[0.0, 0.75]],
        b: &[2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0],
        c: &[0.0, 0.5, 0.75],
    };
    /// Number of stages.
    pub fn stages(&self) -> usize {
        self.b.len()
    }
}

/// A velocity field in dimension `D` that can be evaluated in a given host cell.
pub trait VelocityField<const D: usize = 2>: Sync {
    /// Velocity at `x` using the representation of cell `cell`.
    fn velocity(&self, cell: usize, x: [f64; D]) -> [f64; D];
}

/// A spatially constant velocity.
#[derive(Clone, Copy, Debug)]
pub struct ConstantVelocity<const D: usize = 2>(pub [f64; D]);

impl<const D: usize> VelocityField<D> for ConstantVelocity<D> {
    #[inline]
    fn velocity(&self, _cell: usize, _x: [f64; D]) -> [f64; D] {
        self.0
    }
}

/// A `[DG P_k]^D` velocity evaluated with the host cell's polynomial (docs/method.md#particles).
pub struct DgVelocity<
    'a,
    const D: usize = 2,
    C: ReferenceCell<D> = Triangle,
    B: CellBasis<D> = LagrangeTriangle,
> {
    /// The mesh.
    pub mesh: &'a Mesh<D, C>,
    /// The cell basis of the field.
    pub basis: &'a B,
    /// The field (`D` components).
    pub field: &'a DgField,
}

impl<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>> VelocityField<D>
    for DgVelocity<'_, D, C, B>
{
    #[inline]
    fn velocity(&self, cell: usize, x: [f64; D]) -> [f64; D] {
        let mut u = [0.0; D];
        self.field.eval(self.mesh, self.basis, cell, x, &mut u);
        u
    }
}

/// A `[DG P1]²` velocity stored per cell as the affine map `u(x) = a + G (x − x₀)`: the same
/// field as [`DgVelocity`] for `k = 1` (to round-off), evaluated with six multiply-adds from
/// one 64-byte record per cell instead of a reference-coordinate map and a basis evaluation.
pub struct AffineVelocity {
    /// Per cell: `x₀`, `a`, `G` (row-major).
    cells: Vec<[f64; 8]>,
}

impl AffineVelocity {
    /// The affine form of a degree-1, two-component DG field on a triangle mesh; `None` for
    /// other fields and other dimensions.
    pub fn new<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
        mesh: &Mesh<D, C>,
        basis: &B,
        field: &DgField,
    ) -> Option<Self> {
        if D != 2 || basis.degree() != 1 || field.degree != 1 || field.components != 2 {
            return None;
        }
        let mut cells = vec![[0.0; 8]; mesh.num_cells()];
        cells.par_iter_mut().enumerate().for_each(|(c, out)| {
            let g = mesh.cell_geometry(c);
            let at = |xi: [f64; 2]| {
                let mut u = [0.0; 2];
                field.eval_reference(basis, c, std::array::from_fn(|i| xi[i]), &mut u);
                u
            };
            // u = a + D ξ with ξ = J⁻¹ (x − x₀): G = D J⁻¹
            let a = at([0.0, 0.0]);
            let (u1, u2) = (at([1.0, 0.0]), at([0.0, 1.0]));
            let d = [[u1[0] - a[0], u2[0] - a[0]], [u1[1] - a[1], u2[1] - a[1]]];
            let ji = g.jinv;
            *out = [
                g.x0[0],
                g.x0[1],
                a[0],
                a[1],
                d[0][0] * ji[0][0] + d[0][1] * ji[1][0],
                d[0][0] * ji[0][1] + d[0][1] * ji[1][1],
                d[1][0] * ji[0][0] + d[1][1] * ji[1][0],
                d[1][0] * ji[0][1] + d[1][1] * ji[1][1],
            ];
        });
        Some(AffineVelocity { cells })
    }
}

impl VelocityField for AffineVelocity {
    #[inline]
    fn velocity(&self, cell: usize, x: [f64; 2]) -> [f64; 2] {
        let [x0, y0, a0, a1, g00, g01, g10, g11] = self.cells[cell];
        let (dx, dy) = (x[0] - x0, x[1] - y0);
        [a0 + g00 * dx + g01 * dy, a1 + g10 * dx + g11 * dy]
    }
}

/// A `[DG P_k]^D` field evaluated the fastest available way: through its affine form for
/// `k = 1` on triangles ([`AffineVelocity`]), with the host cell's nodal basis otherwise
/// ([`DgVelocity`]).
pub enum CellVelocity<
    'a,
    const D: usize = 2,
    C: ReferenceCell<D> = Triangle,
    B: CellBasis<D> = LagrangeTriangle,
> {
    /// `k = 1` on triangles (`D = 2`).
    Affine(AffineVelocity),
    /// Any degree, any dimension.
    Nodal(DgVelocity<'a, D, C, B>),
}

impl<'a, const D: usize, C: ReferenceCell<D>, B: CellBasis<D>> CellVelocity<'a, D, C, B> {
    /// The evaluator of `field` (basis `basis`) on `mesh`.
    pub fn new(mesh: &'a Mesh<D, C>, basis: &'a B, field: &'a DgField) -> Self {
        match AffineVelocity::new(mesh, basis, field) {
            Some(affine) => CellVelocity::Affine(affine),
            None => CellVelocity::Nodal(DgVelocity { mesh, basis, field }),
        }
    }
}

impl<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>> VelocityField<D>
    for CellVelocity<'_, D, C, B>
{
    #[inline]
    fn velocity(&self, cell: usize, x: [f64; D]) -> [f64; D] {
        match self {
            // built only for D = 2
            CellVelocity::Affine(v) => {
                let u = v.velocity(cell, [x[0], x[1]]);
                std::array::from_fn(|i| u[i])
            }
            CellVelocity::Nodal(v) => v.velocity(cell, x),
        }
    }
}

/// Outcome of an advection step.
#[derive(Clone, Copy, Debug, Default)]
pub struct AdvectReport {
    /// Particles removed through open boundaries.
    pub escaped: usize,
}

/// Advects all particles over `dt` with `tableau` through `velocity` (in any dimension `D`),
/// tracking host cells, then
/// removes escaped particles and regroups them by cell ([`Particles::group_by_cell`]: an index,
/// no particle data moves; time loops re-sort the arrays now and then for locality,
/// [`Particles::resort_on_schedule`]).
///
/// # Errors
/// A particle whose path cannot be tracked and whose end point lies outside the mesh.
pub fn advect<const D: usize, C: ReferenceCell<D>, V: VelocityField<D>>(
    mesh: &Mesh<D, C>,
    tracker: &Tracker<D>,
    particles: &mut Particles<D>,
    velocity: &V,
    dt: f64,
    tableau: &ButcherTableau,
) -> Result<AdvectReport, LocateError> {
    let ns = tableau.stages();
    let mut escaped = vec![false; particles.len()];
    let (xs, cells) = particles.positions_mut();
    xs.par_iter_mut()
        .zip(cells.par_iter_mut())
        .zip(escaped.par_iter_mut())
        .enumerate()
        .try_for_each(|(p, ((x, cell), gone))| {
            let x0 = *x;
            let c0 = *cell as usize;
            let lost = |d: [f64; D]| LocateError {
                particle: p,
                position: (0..D).map(|a| x0[a] + d[a]).collect(),
            };
            let mut k = [[0.0f64; D]; 4];
            let mut c_stage = c0;
            let mut x_stage = x0;
            for s in 0..ns {
                if s > 0 {
                    let mut disp = [0.0; D];
                    for (j, a) in tableau.a[s].iter().enumerate() {
                        for (dd, kk) in disp.iter_mut().zip(&k[j]) {
                            *dd += dt * a * kk;
                        }
                    }
                    match tracker.track(mesh, c0, x0, disp) {
                        TrackResult::Inside { cell, x } => {
                            c_stage = cell;
                            x_stage = x;
                        }
                        TrackResult::Escaped => {
                            *gone = true;
                            return Ok(());
                        }
                        TrackResult::Lost => return Err(lost(disp)),
                    }
                }
                k[s] = velocity.velocity(c_stage, x_stage);
            }
            let mut disp = [0.0; D];
            for (j, b) in tableau.b.iter().enumerate() {
                for (dd, kk) in disp.iter_mut().zip(&k[j]) {
                    *dd += dt * b * kk;
                }
            }
            match tracker.track(mesh, c0, x0, disp) {
                TrackResult::Inside { cell: c, x: xe } => {
                    *x = xe;
                    *cell = c as u32;
                    Ok(())
                }
                TrackResult::Escaped => {
                    *gone = true;
                    Ok(())
                }
                TrackResult::Lost => Err(lost(disp)),
            }
        })?;
    let n_escaped = escaped.iter().filter(|e| **e).count();
    if n_escaped > 0 {
        particles.remove(&escaped);
    }
    particles.group_by_cell();
    Ok(AdvectReport { escaped: n_escaped })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_velocity_equals_the_dg_field() {
        let mesh = crate::mesh::rectangle(
            [[0.0, 0.0], [1.0, 2.0]],
            [5, 7],
            crate::mesh::Diagonal::Crossed,
            [false; 2],
        )
        .unwrap();
        let basis = LagrangeTriangle::new(1);
        // a discontinuous field: each cell its own affine function
        let mut field = DgField::interpolate(&mesh, &basis, 2, |x, out| {
            out[0] = (3.0 * x[0] + x[1]).sin();
            out[1] = (x[0] - 2.0 * x[1]).cos();
        });
        field
            .values
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v += 0.1 * (i % 7) as f64);
        let dg = DgVelocity {
            mesh: &mesh,
            basis: &basis,
            field: &field,
        };
        let affine = AffineVelocity::new(&mesh, &basis, &field).unwrap();
        for c in 0..mesh.num_cells() {
            for xi in [[0.2, 0.3], [0.0, 0.0], [0.7, 0.1], [-0.1, 0.5]] {
                let x = mesh.cell_geometry(c).to_physical(xi);
                let (u, v) = (dg.velocity(c, x), affine.velocity(c, x));
                for k in 0..2 {
                    assert!(
                        (u[k] - v[k]).abs() <= 1e-14 * (1.0 + u[k].abs()),
                        "cell {c}: {u:?} vs {v:?}"
                    );
                }
            }
        }
        assert!(AffineVelocity::new(&mesh, &LagrangeTriangle::new(2), &field).is_none());
    }
    use crate::mesh::{rectangle, Diagonal};
    use crate::particles::locate::ParticleBoundary;

    fn rotation_error(tableau: &ButcherTableau, dt: f64) -> f64 {
        // docs/method.md#runge-kutta-advection: u = π(−(y−0.5), x−0.5) represented exactly in DG P1
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [10, 10],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let basis = LagrangeTriangle::new(1);
        let pi = std::f64::consts::PI;
        let field = DgField::interpolate(&mesh, &basis, 2, |x, out| {
            out[0] = -pi * (x[1] - 0.5);
            out[1] = pi * (x[0] - 0.5);
        });
        let vel = DgVelocity {
            mesh: &mesh,
            basis: &basis,
            field: &field,
        };
        let tracker = Tracker::new(&mesh, &[ParticleBoundary::Closed; 4]);
        let mut p = Particles::new(mesh.num_cells());
        let x0 = [0.25, 0.25];
        p.push(x0, tracker.locator.find(&mesh, x0).unwrap());
        let steps = (2.0 / dt).round() as usize;
        for _ in 0..steps {
            advect(&mesh, &tracker, &mut p, &vel, dt, tableau).unwrap();
        }
        // after t = 2 the particle is back at its start
        ((p.x[0][0] - x0[0]).powi(2) + (p.x[0][1] - x0[1]).powi(2)).sqrt()
    }

    #[test]
    fn rk_orders() {
        for (tab, min_rate) in [
            (ButcherTableau::EULER, 0.9),
            (ButcherTableau::RK2, 1.95),
            (ButcherTableau::RK3, 2.9),
        ] {
            let dts = [0.08, 0.04, 0.02, 0.01, 0.005];
            let errs: Vec<f64> = dts.iter().map(|dt| rotation_error(&tab, *dt)).collect();
            let best = errs
                .windows(2)
                .map(|w| (w[0] / w[1]).log2())
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                best > min_rate,
                "stages {} errors {errs:?} best rate {best}",
                tab.stages()
            );
        }
    }

    #[test]
    fn periodic_translation_recovers_positions() {
        // docs/method.md#particle-boundaries: u = (1, 1), dt = 0.05, t = 1 on the bi-periodic unit square
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [8, 8],
            Diagonal::Right,
            [true, true],
        )
        .unwrap();
        let tracker = Tracker::new(&mesh, &[ParticleBoundary::Closed; 4]);
        let mut p = Particles::new(mesh.num_cells());
        let mut rng = crate::particles::Rng::new(3);
        for _ in 0..500 {
            let x = [rng.uniform(), rng.uniform()];
            p.push(x, tracker.locator.find(&mesh, x).unwrap());
        }
        p.sort_by_cell();
        let start = p.x.clone();
        for tab in [ButcherTableau::EULER, ButcherTableau::RK3] {
            let mut q = p.clone();
            for _ in 0..20 {
                advect(
                    &mesh,
                    &tracker,
                    &mut q,
                    &ConstantVelocity([1.0, 1.0]),
                    0.05,
                    &tab,
                )
                .unwrap();
            }
            assert_eq!(q.len(), 500);
            let mut a: Vec<[f64; 2]> = q.x.clone();
            let mut b = start.clone();
            let key = |v: &[f64; 2]| ((v[0] * 1e6).round() as i64, (v[1] * 1e6).round() as i64);
            a.sort_by_key(key);
            b.sort_by_key(key);
            for (u, v) in a.iter().zip(&b) {
                let d0 = (u[0] - v[0]).abs();
                let d1 = (u[1] - v[1]).abs();
                assert!(
                    d0.min(1.0 - d0) < 1e-10 && d1.min(1.0 - d1) < 1e-10,
                    "{u:?} vs {v:?}"
                );
            }
            for (i, x) in q.x.iter().enumerate() {
                let l = crate::mesh::barycentric(
                    mesh.cell_geometry(q.cell[i] as usize).to_reference(*x),
                );
                assert!(l.iter().all(|v| *v > -1e-10));
            }
        }
    }

    #[test]
    fn open_boundary_test() {
        // particles in [0.955,1]×[0.45,0.55], u = (1,1), dt = 0.05, right wall open
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [20, 20],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let mut b = [ParticleBoundary::Closed; 4];
        b[1] = ParticleBoundary::Open;
        let tracker = Tracker::new(&mesh, &b);
        let mut p = Particles::new(mesh.num_cells());
        for i in 0..10 {
            for j in 0..10 {
                let x = [
                    0.955 + 0.045 * (i as f64 + 0.5) / 10.0,
                    0.45 + 0.1 * (j as f64 + 0.5) / 10.0,
                ];
                p.push(x, tracker.locator.find(&mesh, x).unwrap());
            }
        }
        for tab in [
            ButcherTableau::EULER,
            ButcherTableau::RK2,
            ButcherTableau::RK3,
        ] {
            let mut q = p.clone();
            advect(
                &mesh,
                &tracker,
                &mut q,
                &ConstantVelocity([1.0, 1.0]),
                0.05,
                &tab,
            )
            .unwrap();
            assert_eq!(q.len(), 0);
        }
    }
}
