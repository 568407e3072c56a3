//! Particle → mesh projections (docs/method.md#unconstrained-projections and method.md#pde-constrained-projection): the plain cell-wise ℓ² fit, the
//! box-bounded ℓ² fit, and the PDE-constrained (locally conservative) projection with static
//! condensation onto a DGT facet space.
//!
//! This layer takes plain inputs (mesh, spaces, coefficient fields and a [`ParticleView`]) and
//! returns fields; it knows nothing of the time step that calls it.

pub mod bounded;
pub mod l2;
pub mod pde;

pub use bounded::project_bounded_l2;
pub use l2::project_l2;
pub use pde::{
    cell_integrals, Advection, PdeProjection, PdeProjectionInput, PdeProjectionOutput,
    PdeProjectionParams, ProjectionCell, ProjectionTimings,
};

use crate::fem::{Buffer, CellBasis};
use crate::mesh::{Mesh, ReferenceCell};

/// Read-only view of particles in dimension `D` grouped by host cell: positions, CSR offsets
/// and one property with `dim` values per particle.
#[derive(Clone, Copy, Debug)]
pub struct ParticleView<'a, const D: usize = 2> {
    /// Positions.
    pub x: &'a [[f64; D]],
    /// Grouped positions `offsets[c]..offsets[c+1]` hold the particles of cell `c`.
    pub offsets: &'a [u32],
    /// The particle at each grouped position (`None`: the particle index itself, i.e. the
    /// arrays are sorted by cell).
    pub order: Option<&'a [u32]>,
    /// Property values, `dim` per particle.
    pub values: &'a [f64],
    /// Values per particle.
    pub dim: usize,
}

/// Errors of the projections.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ProjectionError {
    /// Fewer particles than `dim P_k` in a cell: the fit is not unisolvent.
    #[error("cell {cell} holds {found} particle(s) but a unisolvent P{degree} fit needs at least {needed}")]
    TooFewParticles {
        /// Cell index.
        cell: usize,
        /// Particles found.
        found: usize,
        /// Particles needed (`dim P_k`).
        needed: usize,
        /// Polynomial degree.
        degree: usize,
    },
    /// A cell without particles (the PDE projection needs at least one per cell).
    #[error("cell {cell} holds no particle")]
    EmptyCell {
        /// Cell index.
        cell: usize,
    },
    /// The particles of a cell lie on a common zero set of a `P_k` polynomial (e.g. collinear).
    #[error(
        "cell {cell}: its {found} particles do not determine a P{degree} fit (e.g. collinear)"
    )]
    NotUnisolvent {
        /// Cell index.
        cell: usize,
        /// Particles found.
        found: usize,
        /// Polynomial degree.
        degree: usize,
    },
    /// The global (condensed) solve failed.
    #[error("global projection solve failed: {0}")]
    Solver(String),
    /// A non-finite value appeared.
    #[error("non-finite value in the projected field in cell {cell}")]
    NonFinite {
        /// Cell index.
        cell: usize,
    },
}

/// Particle Gram matrix `N_p` (`n × n`, row-major) and right sides `Q_p` (`n × dim`, row-major)
/// of cell `c` (docs/method.md#particles). Allocates nothing.
pub(crate) fn particle_contributions<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
    mesh: &Mesh<D, C>,
    basis: &B,
    particles: &ParticleView<D>,
    c: usize,
    np: &mut [f64],
    qp: &mut [f64],
) -> usize {
    // P1 (3 functions on a triangle, 4 on a tetrahedron) at compile-time sizes (loops
    // unrolled), any other degree at run-time sizes
    match basis.dim() {
        3 => contributions_sized::<D, C, B, 3>(mesh, basis, particles, c, np, qp),
        4 => contributions_sized::<D, C, B, 4>(mesh, basis, particles, c, np, qp),
        _ => contributions_sized::<D, C, B, 0>(mesh, basis, particles, c, np, qp),
    }
}

/// [`particle_contributions`] with `N = dim P_k` fixed at compile time, or `0`: read from the
/// basis.
#[inline(always)]
fn contributions_sized<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>, const N: usize>(
    mesh: &Mesh<D, C>,
    basis: &B,
    particles: &ParticleView<D>,
    c: usize,
    np: &mut [f64],
    qp: &mut [f64],
) -> usize {
    let n = if N == 0 { basis.dim() } else { N };
    let d = particles.dim;
    np[..n * n].iter_mut().for_each(|v| *v = 0.0);
    qp[..n * d].iter_mut().for_each(|v| *v = 0.0);
    let g = mesh.cell_geometry(c);
    let range = particles.offsets[c] as usize..particles.offsets[c + 1] as usize;
    let mut phi = B::Values::zeroed();
    let phi = phi.as_mut();
    for slot in range.clone() {
        let p = particles.order.map_or(slot, |o| o[slot] as usize);
        basis.eval_into(g.to_reference(particles.x[p]), phi);
        let vals = &particles.values[p * d..(p + 1) * d];
        for i in 0..n {
            for j in 0..n {
                np[i * n + j] += phi[i] * phi[j];
            }
            for (comp, v) in vals.iter().enumerate() {
                qp[i * d + comp] += phi[i] * v;
            }
        }
    }
    range.len()
}

/// Relative pivot tolerance below which a local Gram matrix counts as singular.
pub(crate) const UNISOLVENCE_TOL: f64 = 1e-12;

#[cfg(test)]
mod tests_3d {
    //! The unconstrained projections on tetrahedra: the same generic code as on triangles.
    use super::*;
    use crate::fem::{CellTables, LagrangeTetrahedron};
    use crate::mesh::cuboid;
    use crate::particles::seed;

    #[test]
    fn l2_and_bounded_l2_reproduce_polynomials_on_tetrahedra() {
        let mesh = cuboid([[0.0, 0.0, 0.0], [1.0, 1.0, 2.0]], [2, 2, 3], [false; 3]).unwrap();
        for k in 1..=3 {
            let basis = LagrangeTetrahedron::new(k);
            let mut p = seed::random_per_cell(&mesh, 3 * basis.dim(), 9);
            let id = p.add_property(2);
            // a P_k polynomial per component
            let f = |x: [f64; 3], comp: usize| {
                let s = if comp == 0 { 1.0 } else { -0.5 };
                1.0 + s * x[0] - 2.0 * x[1]
                    + 0.5 * x[2]
                    + (k as f64 - 1.0) * s * x[0].powi(k as i32 - 1) * x[2]
            };
            for i in 0..p.len() {
                let x = p.x[i];
                p.property_mut(id)[2 * i] = f(x, 0);
                p.property_mut(id)[2 * i + 1] = f(x, 1);
            }
            let view = ParticleView {
                x: &p.x,
                offsets: p.offsets(),
                order: p.order(),
                values: p.property(id),
                dim: 2,
            };
            let fit = project_l2(&mesh, &basis, &view).unwrap();
            let tables = CellTables::new(&basis, 2 * k + 2);
            let err = fit.l2_error(&mesh, &tables, |x, out| {
                out[0] = f(x, 0);
                out[1] = f(x, 1);
            });
            assert!(err < 1e-11, "k {k}: l2 error {err:e}");
            // the first component with bounds that hold the data: the same fit
            let values: Vec<f64> = (0..p.len()).map(|i| p.property(id)[2 * i]).collect();
            let scalar = ParticleView {
                values: &values,
                dim: 1,
                ..view
            };
            let bounded = project_bounded_l2(&mesh, &basis, &scalar, -100.0, 100.0).unwrap();
            for c in 0..mesh.num_cells() {
                for (i, v) in bounded.cell(c).iter().enumerate() {
                    let d = (v - fit.cell(c)[2 * i]).abs();
                    assert!(d < 1e-11, "k {k} cell {c}: bounded differs by {d:e}");
                }
            }
            // tight bounds hold at every node
            let tight = project_bounded_l2(&mesh, &basis, &scalar, 0.0, 1.0).unwrap();
            let (lo, hi) = tight.min_max();
            assert!(lo >= 0.0 && hi <= 1.0, "k {k}: [{lo}, {hi}]");
        }
    }
}
