//! Conservation (docs/method.md#conservation): cell integrals with the arithmetic of the
//! constraint row, the recomputed local residual of eq. (14), the boundary flux and `∫ w ψ_h`,
//! in serial compensated sums.

use super::kernel::weight_at;
use super::{PdeProjection, PdeProjectionInput};
use crate::fem::{CellBasis, CellTables, DgField, LagrangeCell};
use crate::mesh::{Mesh, ReferenceCell};
use rayon::prelude::*;

impl<const D: usize, C: LagrangeCell<D>> PdeProjection<D, C> {
    /// `∫_K ψ` per cell and component of a field of this projection's space, with the same
    /// arithmetic as the constraint row (use it for `old_integrals` and for mass balances).
    pub fn cell_integrals(&self, field: &DgField) -> Vec<f64> {
        let n = self.basis.dim();
        assert_eq!(field.nodes_per_cell, n, "field of another degree");
        let dim = field.components;
        let mut out = vec![0.0; self.unit_weights.len() / n * dim];
        out.par_chunks_mut(dim).enumerate().for_each(|(c, o)| {
            let gw = &self.unit_weights[c * n..(c + 1) * n];
            let v = field.cell(c);
            for comp in 0..dim {
                for i in 0..n {
                    o[comp] += gw[i] * v[i * dim + comp];
                }
            }
        });
        out
    }

    /// `∫_Ω ψ` per component (up to `D`): compensated sum of [`PdeProjection::cell_integrals`].
    pub fn integral(&self, field: &DgField) -> [f64; D] {
        let ci = self.cell_integrals(field);
        let dim = field.components;
        let mut s = [0.0; D];
        for (comp, v) in s.iter_mut().enumerate().take(dim) {
            *v = compensated_sum(ci.iter().skip(comp).step_by(dim).copied());
        }
        s
    }

    /// Seed eq. (14), recomputed from the fields:
    /// `(Σ_K (∫_K (w ψ_h − ψ*)/Δt + ∮_{∂K} (a·n) w̄ ψ̄)²)^{1/2}`, plus the boundary flux and
    /// `∫ w ψ_h`.
    pub(super) fn conservation(
        &self,
        mesh: &Mesh<D, C>,
        input: &PdeProjectionInput<D, C>,
        field: &DgField,
        facet_values: &[f64],
    ) -> Balance<D> {
        let dim = field.components;
        let n = field.nodes_per_cell;
        let nd = self.trace.num_dofs;
        let nq = self.facet_tables.num_points();
        let m = self.facet_tables.num_facet_basis;
        let nf = C::NUM_FACETS;
        let (ct, ft) = (&self.cell_tables, &self.facet_tables);
        let per_cell: Vec<Balance<D>> = (0..mesh.num_cells())
            .into_par_iter()
            .map(|c| {
                let geo = mesh.cell_geometry(c);
                let vals = field.cell(c);
                let mut b = Balance::default();
                let mut cellsum = [0.0; D];
                match input.cell_weight {
                    None => {
                        let gw = &self.unit_weights[c * n..(c + 1) * n];
                        for comp in 0..dim {
                            for i in 0..n {
                                cellsum[comp] += gw[i] * vals[i * dim + comp];
                            }
                        }
                    }
                    Some((wb, wf)) => {
                        for q in 0..ct.num_points() {
                            let w = ct.weight(q, geo);
                            let phi = ct.phi_at(q);
                            let wv = [weight_at(wb, wf, c, ct, q)];
                            for comp in 0..dim {
                                let mut v = 0.0;
                                for i in 0..n {
                                    v += phi[i] * vals[i * dim + comp];
                                }
                                cellsum[comp] += w * wv[0] * v;
                            }
                        }
                    }
                }
                let mut r = [0.0; D];
                for comp in 0..dim {
                    b.integral[comp] = cellsum[comp];
                    r[comp] = (cellsum[comp] - input.old_integrals[c * dim + comp]) / input.dt;
                }
                let dofs = self.trace.cell_dofs(c);
                for j in 0..nf {
                    let fg = &mesh.facet_geometry(c)[j];
                    let exterior = mesh.is_exterior(mesh.cell_facets[c][j] as usize);
                    for q in 0..nq {
                        let w = ft.weight(q, fg) * self.flux[(c * nf + j) * nq + q];
                        let fphi = ft.facet_phi(q);
                        for comp in 0..dim {
                            let mut v = 0.0;
                            for rr in 0..m {
                                v += fphi[rr] * facet_values[comp * nd + dofs[j * m + rr] as usize];
                            }
                            r[comp] += w * v;
                            if exterior {
                                b.boundary_flux[comp] += w * v;
                            }
                        }
                    }
                }
                // Σ_comp r², summed in component order from the first square
                b.residual = r[0] * r[0];
                for v in &r[1..] {
                    b.residual += v * v;
                }
                b
            })
            .collect();
        // serial, cell-ordered, compensated sums: reproducible bit for bit, and accurate to a
        // few ulp of the total (a plain sum of ~10⁵ cell masses would add ~10⁻¹⁴ of noise)
        let mut out = Balance::default();
        let total = |f: &dyn Fn(&Balance<D>) -> f64| compensated_sum(per_cell.iter().map(f));
        out.residual = total(&|b| b.residual);
        for comp in 0..D {
            out.boundary_flux[comp] = total(&|b| b.boundary_flux[comp]);
            out.integral[comp] = total(&|b| b.integral[comp]);
        }
        out.finish()
    }
}

/// Neumaier's compensated sum (error ≈ one rounding of the result, independent of the count).
pub fn compensated_sum(values: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut comp) = (0.0f64, 0.0f64);
    for v in values {
        let t = sum + v;
        if sum.abs() >= v.abs() {
            comp += (sum - t) + v;
        } else {
            comp += (v - t) + sum;
        }
        sum = t;
    }
    sum + comp
}

/// The conservation balance of one cell or of the mesh (`D` components at most).
#[derive(Clone, Copy)]
pub(super) struct Balance<const D: usize> {
    /// Eq. (14) (after [`Balance::finish`]; per cell its square).
    pub(super) residual: f64,
    /// Boundary flux per component.
    pub(super) boundary_flux: [f64; D],
    /// `∫ w ψ_h` per component.
    pub(super) integral: [f64; D],
}

impl<const D: usize> Default for Balance<D> {
    fn default() -> Self {
        Balance {
            residual: 0.0,
            boundary_flux: [0.0; D],
            integral: [0.0; D],
        }
    }
}

impl<const D: usize> Balance<D> {
    fn finish(mut self) -> Self {
        self.residual = self.residual.sqrt();
        self
    }
}

/// `∫_K ψ` per cell and component of a DG field (the `old_integrals` input for `ψ* = ψ_h^n`).
pub fn cell_integrals<const D: usize, C: ReferenceCell<D>>(
    mesh: &Mesh<D, C>,
    tables: &CellTables<D>,
    field: &DgField,
) -> Vec<f64> {
    let n = field.nodes_per_cell;
    let dim = field.components;
    let mut out = vec![0.0; mesh.num_cells() * dim];
    out.par_chunks_mut(dim).enumerate().for_each(|(c, o)| {
        let geo = mesh.cell_geometry(c);
        let v = field.cell(c);
        for q in 0..tables.num_points() {
            let w = tables.weight(q, geo);
            let phi = tables.phi_at(q);
            for comp in 0..dim {
                let mut s = 0.0;
                for i in 0..n {
                    s += phi[i] * v[i * dim + comp];
                }
                o[comp] += w * s;
            }
        }
    });
    out
}
