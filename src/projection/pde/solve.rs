//! The second half of one projection (docs/method.md#static-condensation): factorisation (or
//! reuse) and solve of the condensed facet system, back substitution `[ψ; λ]_K = z_K − Y_K ψ̄_K`
//! of every cell, the conservation check and the output.

use super::assemble::Assembled;
use super::{PdeProjection, PdeProjectionInput, PdeProjectionOutput, ProjectionTimings};
use crate::fem::{CellBasis, DgField, LagrangeCell};
use crate::linalg::SolveInfo;
use crate::mesh::Mesh;
use crate::projection::ProjectionError;
use rayon::prelude::*;
use std::time::Instant;

impl<const D: usize, C: LagrangeCell<D>> PdeProjection<D, C> {
    /// The second half of [`PdeProjection::project`]: factorisation and solve of the global
    /// system, back substitution and the conservation check.
    pub(super) fn solve_assembled(
        &mut self,
        mesh: &Mesh<D, C>,
        input: &PdeProjectionInput<D, C>,
        Assembled {
            mut rhs,
            seconds: t_assemble,
        }: Assembled,
    ) -> Result<PdeProjectionOutput<D>, ProjectionError> {
        let dim = input.particles.dim;
        let n = self.basis.dim();
        let nfd = self.cell_facet_dofs();
        let nl = n + 1;
        let nc = mesh.num_cells();
        let nd = self.trace.num_dofs;
        let (t_factor, t_solve) = match self.reuse {
            None => {
                let t1 = Instant::now();
                // the cell matrices describe the matrix only without constraints
                let factored = match input.dirichlet {
                    None => self.solver.factor_cells(&self.values, &self.condensed),
                    Some(_) => self.solver.factor(&self.values),
                };
                factored.map_err(|e| ProjectionError::Solver(e.to_string()))?;
                let t_factor = t1.elapsed().as_secs_f64();
                let t2 = Instant::now();
                self.solver
                    .solve_in_place(&mut rhs, dim)
                    .map_err(|e| ProjectionError::Solver(e.to_string()))?;
                self.last_solve = SolveInfo {
                    refactored: true,
                    ..Default::default()
                };
                (t_factor, t2.elapsed().as_secs_f64())
            }
            Some(policy) => {
                let info = self
                    .solver
                    .solve_reusing(&self.plan, &self.values, &mut rhs, dim, &policy)
                    .map_err(|e| ProjectionError::Solver(e.to_string()))?;
                self.last_solve = info;
                (info.factor_seconds, info.solve_seconds)
            }
        };
        let facet_values = rhs;
        let t3 = Instant::now();
        // back-substitution: [ψ; λ] = z − Y ψ̄_K
        let mut field = DgField::zeros_for(nc, &self.basis, dim);
        let mut multiplier = vec![0.0; nc * dim];
        let trace = &self.trace;
        let (by, bz) = (&self.back_y, &self.back_z);
        field
            .values
            .par_chunks_mut(n * dim)
            .zip(multiplier.par_chunks_mut(dim))
            .enumerate()
            .for_each(|(c, (out, lam))| {
                let dofs = trace.cell_dofs(c);
                let y = &by[c * nl * nfd..(c + 1) * nl * nfd];
                let z = &bz[c * nl * dim..(c + 1) * nl * dim];
                for comp in 0..dim {
                    let fv = |col: usize| facet_values[comp * nd + dofs[col] as usize];
                    // row i of z − Y ψ̄_K: ψ_i for i < n, λ for i = n
                    let row = |i: usize| {
                        let mut val = z[i * dim + comp];
                        for col in 0..nfd {
                            val -= y[i * nfd + col] * fv(col);
                        }
                        val
                    };
                    for i in 0..n {
                        out[i * dim + comp] = row(i);
                    }
                    lam[comp] = row(n);
                }
            });
        if let Some(c) = field.first_non_finite_cell() {
            return Err(ProjectionError::NonFinite { cell: c });
        }
        let balance = self.conservation(mesh, input, &field, &facet_values);
        let t_back = t3.elapsed().as_secs_f64();
        self.last_timings = ProjectionTimings {
            assemble: t_assemble,
            factor: t_factor,
            solve: t_solve,
            back_substitute: t_back,
        };
        Ok(PdeProjectionOutput {
            field,
            facet_values,
            multiplier,
            local_residual: balance.residual,
            boundary_flux: balance.boundary_flux,
            weighted_integral: balance.integral,
            sparse_cells: {
                let offsets = input.particles.offsets;
                let n = self.basis.dim();
                let mut first = None;
                let mut count = 0;
                for c in 0..mesh.num_cells() {
                    let m = (offsets[c + 1] - offsets[c]) as usize;
                    if m > 0 && m < n {
                        count += 1;
                        first.get_or_insert(c);
                    }
                }
                (count, first)
            },
            timings: ProjectionTimings {
                assemble: t_assemble,
                factor: t_factor,
                solve: t_solve,
                back_substitute: t_back,
            },
        })
    }
}
