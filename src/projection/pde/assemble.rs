//! The loops over cells of one projection (docs/method.md#static-condensation): the
//! particle-independent terms (once per `β`, `ζ`), the facet flux `(a·n) w̄`, the per-cell
//! kernel [`condensed_cell`] (rayon over cells) and the scatter of the condensed cell systems
//! into the global facet matrix and right-hand sides.

use super::kernel::dot_d;
use super::kernel::{
    condensed_cell, fixed_terms, CellData, CondensedCell, KernelParameters, KernelTables, Scratch,
};
use super::{Advection, PdeProjection, PdeProjectionInput};
use crate::fem::{CellBasis, LagrangeCell};
use crate::mesh::Mesh;
use crate::projection::ProjectionError;
use rayon::prelude::*;
use std::time::Instant;

/// What `PdeProjection::assemble` leaves for `PdeProjection::solve_assembled` besides the
/// matrix values (kept in `PdeProjection::values`) and the per-cell records.
pub(super) struct Assembled {
    pub(super) rhs: Vec<f64>,
    pub(super) seconds: f64,
}

/// Per cell, the parts of the local system that depend on the geometry and the parameters
/// only: `ζ ∫∇φ_i·∇φ_j + β ∮ φ_i φ_j` (`n × n`), `−β ∮ φ_i φ̄_r` (`n × n_F`) and
/// `β ∮ φ̄_r φ̄_s` (`n_F × n_F`), computed once instead of at every projection.
#[derive(Default)]
pub(super) struct FixedTerms {
    /// `(β, ζ)` they were computed with.
    params: Option<(f64, f64)>,
    stride: usize,
    values: Vec<f64>,
}

impl<const D: usize, C: LagrangeCell<D>> PdeProjection<D, C> {
    /// Facet dofs of one cell, `C::NUM_FACETS` facets × `m` nodes.
    pub(super) fn cell_facet_dofs(&self) -> usize {
        C::NUM_FACETS * self.facet_tables.num_facet_basis
    }

    /// (Re)computes [`FixedTerms`] when absent or computed with other `β`, `ζ`.
    pub(super) fn update_fixed_terms(&mut self, mesh: &Mesh<D, C>) {
        let (beta, zeta) = (self.params.beta, self.params.zeta);
        if self.fixed.params == Some((beta, zeta)) {
            return;
        }
        let n = self.basis.dim();
        let nfd = self.cell_facet_dofs();
        let stride = n * n + n * nfd + nfd * nfd;
        let tables: KernelTables<D, C> = KernelTables {
            basis: &self.basis,
            cell: &self.cell_tables,
            facet: &self.facet_tables,
        };
        let mut values = vec![0.0; mesh.num_cells() * stride];
        values
            .par_chunks_mut(stride)
            .enumerate()
            .for_each(|(c, out)| {
                let geo = mesh.cell_geometry(c);
                fixed_terms(&tables, geo, mesh.facet_geometry(c), (beta, zeta), out);
            });
        self.fixed = FixedTerms {
            params: Some((beta, zeta)),
            stride,
            values,
        };
    }

    /// Fills `self.flux` with `(a·n_K) w̄` at every facet quadrature point of every cell.
    fn compute_flux(
        &mut self,
        mesh: &Mesh<D, C>,
        advection: &Advection<D, C>,
        facet_weight: Option<&[f64]>,
    ) {
        // a trace field: its facet basis at the facet points, tabulated once per degree
        if let Advection::Trace { space, .. } = advection {
            if self.trace_phi.as_ref().map(|t| t.0) != Some(space.degree) {
                let phi = (self.facet_basis)(space.degree, &self.facet_tables.rule);
                self.trace_phi = Some((space.degree, phi));
            }
        }
        let nq = self.facet_tables.num_points();
        let ft = &self.facet_tables;
        let trace = &self.trace;
        let trace_phi = self.trace_phi.as_ref().map_or(&[][..], |t| &t.1[..]);
        self.flux
            .par_chunks_mut(C::NUM_FACETS * nq)
            .enumerate()
            .for_each(|(c, out)| {
                let fgs = mesh.facet_geometry(c);
                for j in 0..C::NUM_FACETS {
                    let fg = &fgs[j];
                    let f = mesh.cell_facets[c][j] as usize;
                    for q in 0..nq {
                        let u = match advection {
                            Advection::Constant(a) => *a,
                            Advection::Cell { basis, field } => {
                                let mut u = [0.0; D];
                                field.eval_reference(
                                    *basis,
                                    c,
                                    ft.reference_point(j, fg, q),
                                    &mut u,
                                );
                                u
                            }
                            Advection::Trace { space, values } => {
                                let dofs = space.facet_dofs(f);
                                let fphi = &trace_phi[q * dofs.len()..(q + 1) * dofs.len()];
                                let mut u = [0.0; D];
                                for (r, &d) in dofs.iter().enumerate() {
                                    for (comp, v) in u.iter_mut().enumerate() {
                                        *v += fphi[r] * values[D * d as usize + comp];
                                    }
                                }
                                u
                            }
                        };
                        let mut w = 1.0;
                        if let Some(wv) = facet_weight {
                            let fp = ft.facet_phi(q);
                            w = trace
                                .facet_dofs(f)
                                .iter()
                                .zip(fp)
                                .map(|(&d, p)| wv[d as usize] * p)
                                .sum();
                        }
                        out[j * nq + q] = dot_d(u, fg.normal) * w;
                    }
                }
            });
    }

    /// The first half of [`PdeProjection::project`]: the local systems of every cell (rayon
    /// over cells), their condensation and the assembly of the global matrix and right-hand
    /// sides.
    pub(super) fn assemble(
        &mut self,
        mesh: &Mesh<D, C>,
        input: &PdeProjectionInput<D, C>,
    ) -> Result<Assembled, ProjectionError> {
        let t0 = Instant::now();
        let dim = input.particles.dim;
        let n = self.basis.dim();
        let nfd = self.cell_facet_dofs();
        let nf = C::NUM_FACETS;
        let nl = n + 1;
        let nc = mesh.num_cells();
        self.compute_flux(mesh, &input.advection, input.facet_weight);
        self.condensed_rhs.resize(nc * nfd * dim, 0.0);
        self.back_z.resize(nc * nl * dim, 0.0);
        let nq = self.facet_tables.num_points();
        self.update_fixed_terms(mesh);
        let stride = self.fixed.stride;
        let fixed = &self.fixed.values;
        let (flux, unit_weights) = (&self.flux, &self.unit_weights);
        let tables: KernelTables<D, C> = KernelTables {
            basis: &self.basis,
            cell: &self.cell_tables,
            facet: &self.facet_tables,
        };
        let params = KernelParameters {
            dt: input.dt,
            cell_weight: input.cell_weight,
        };
        self.condensed
            .par_chunks_mut(nfd * nfd)
            .zip(self.condensed_rhs.par_chunks_mut(nfd * dim))
            .zip(self.back_y.par_chunks_mut(nl * nfd))
            .zip(self.back_z.par_chunks_mut(nl * dim))
            .enumerate()
            .try_for_each_init(Scratch::default, |s, (c, (((sc, sr), y), z))| {
                let cell = CellData {
                    mesh,
                    index: c,
                    particles: &input.particles,
                    fixed: &fixed[c * stride..(c + 1) * stride],
                    unit_weights: &unit_weights[c * n..(c + 1) * n],
                    flux: &flux[c * nf * nq..(c + 1) * nf * nq],
                    old_integrals: &input.old_integrals[c * dim..(c + 1) * dim],
                };
                let out = CondensedCell {
                    matrix: sc,
                    rhs: sr,
                    y,
                    z,
                };
                condensed_cell(&tables, &cell, &params, s, out)
            })?;
        // the matrix: the parallel gather, or with constraints the serial scatter (both in cell
        // order, deterministic); the right-hand sides serially
        let nd = self.trace.num_dofs;
        let mut values = std::mem::take(&mut self.values);
        values.resize(self.plan.nnz(), 0.0);
        match input.dirichlet {
            None => self.gather.assemble(&self.condensed, &mut values),
            Some(cons) => {
                values.iter_mut().for_each(|v| *v = 0.0);
                for (c, sc) in self.condensed.chunks_exact(nfd * nfd).enumerate() {
                    self.plan.add_cell_matrix(c, sc, Some(cons), &mut values);
                }
            }
        }
        let mut rhs = vec![0.0; nd * dim];
        let mut lrhs = vec![0.0; nfd];
        for (c, sc) in self.condensed.chunks_exact(nfd * nfd).enumerate() {
            for comp in 0..dim {
                for r in 0..nfd {
                    lrhs[r] = self.condensed_rhs[(c * nfd + r) * dim + comp];
                }
                let col = &mut rhs[comp * nd..(comp + 1) * nd];
                self.plan.add_cell_rhs(c, sc, &lrhs, input.dirichlet, col);
            }
        }
        if let Some(cons) = input.dirichlet {
            for comp in 0..dim {
                let col = &mut rhs[comp * nd..(comp + 1) * nd];
                if comp == 0 {
                    self.plan.finish_constraints(cons, &mut values, col);
                } else {
                    self.plan.finish_constraints_rhs(cons, col);
                }
            }
        }
        self.values = values;
        Ok(Assembled {
            rhs,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }
}
