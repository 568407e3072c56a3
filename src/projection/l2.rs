//! Plain cell-wise ℓ² projection (docs/method.md#cell-wise-l2-projection): per cell, minimise
//! `Σ_p |ψ_h(x_p) − ψ_p|²` over `P_k`, i.e. solve `N_p c = Q_p`. Not conservative.

use super::{particle_contributions, ParticleView, ProjectionError, UNISOLVENCE_TOL};
use crate::fem::{Buffer, CellBasis, DgField};
use crate::linalg::{cholesky_in_place, cholesky_solve_in_place};
use crate::mesh::{Mesh, ReferenceCell};
use rayon::prelude::*;

/// ℓ² fit of the particle property (at most `D` values per particle) into `[DG P_k]^dim`.
///
/// # Errors
/// [`ProjectionError::TooFewParticles`] / [`ProjectionError::NotUnisolvent`] for the first
/// offending cell.
pub fn project_l2<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
    mesh: &Mesh<D, C>,
    basis: &B,
    particles: &ParticleView<D>,
) -> Result<DgField, ProjectionError> {
    let n = basis.dim();
    let d = particles.dim;
    assert!(d <= D, "at most {D} values per particle");
    let degree = basis.degree();
    let mut field = DgField::zeros_for(mesh.num_cells(), basis, d);
    field
        .values
        .par_chunks_mut(n * d)
        .enumerate()
        .try_for_each(|(c, out)| {
            let mut np = B::Matrix::zeroed();
            let mut qp = B::Vectors::zeroed();
            let (np, qp) = (np.as_mut(), qp.as_mut().as_flattened_mut());
            let found = particle_contributions(mesh, basis, particles, c, np, qp);
            if found < n {
                return Err(ProjectionError::TooFewParticles {
                    cell: c,
                    found,
                    needed: n,
                    degree,
                });
            }
            cholesky_in_place(&mut np[..n * n], n, UNISOLVENCE_TOL).map_err(|_| {
                ProjectionError::NotUnisolvent {
                    cell: c,
                    found,
                    degree,
                }
            })?;
            let mut rhs = B::Values::zeroed();
            let rhs = rhs.as_mut();
            for comp in 0..d {
                for i in 0..n {
                    rhs[i] = qp[i * d + comp];
                }
                cholesky_solve_in_place(&np[..n * n], n, &mut rhs[..n]);
                for i in 0..n {
                    out[i * d + comp] = rhs[i];
                }
            }
            Ok(())
        })?;
    Ok(field)
}
