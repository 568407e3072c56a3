//! Discontinuous Galerkin fields: `DG P_k` with `components` values per node, stored
//! `values[(c * n + i) * components + comp]` (cell-major, then node, then component).

use super::{Buffer, CellBasis, CellTables};
use crate::mesh::{Mesh, ReferenceCell};
use rayon::prelude::*;

/// A `[DG P_k]^components` field on a mesh of any dimension (the nodes are those of the cell
/// basis it is used with).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DgField {
    /// Polynomial degree.
    pub degree: usize,
    /// Values per node (1 scalar, 2 vector).
    pub components: usize,
    /// Nodes per cell.
    pub nodes_per_cell: usize,
    /// Nodal values.
    pub values: Vec<f64>,
}

impl DgField {
    /// The zero field of the triangle basis `P_k`.
    pub fn zeros(num_cells: usize, degree: usize, components: usize) -> Self {
        let n = super::dim_pk(degree);
        DgField {
            degree,
            components,
            nodes_per_cell: n,
            values: vec![0.0; num_cells * n * components],
        }
    }

    /// The zero field with the nodes of `basis` on `num_cells` cells.
    pub fn zeros_for<const D: usize, B: CellBasis<D>>(
        num_cells: usize,
        basis: &B,
        components: usize,
    ) -> Self {
        let n = basis.dim();
        DgField {
            degree: basis.degree(),
            components,
            nodes_per_cell: n,
            values: vec![0.0; num_cells * n * components],
        }
    }

    /// Nodal interpolant of `f` (which writes `components` values for a point).
    pub fn interpolate<const D: usize, C, B, F>(
        mesh: &Mesh<D, C>,
        basis: &B,
        components: usize,
        f: F,
    ) -> Self
    where
        C: ReferenceCell<D>,
        B: CellBasis<D>,
        F: Fn([f64; D], &mut [f64]) + Sync,
    {
        let n = basis.dim();
        let mut field = DgField::zeros_for(mesh.num_cells(), basis, components);
        field
            .values
            .par_chunks_mut(n * components)
            .enumerate()
            .for_each(|(c, vals)| {
                let g = mesh.cell_geometry(c);
                for (i, xi) in basis.nodes().iter().enumerate() {
                    f(
                        g.to_physical(*xi),
                        &mut vals[i * components..(i + 1) * components],
                    );
                }
            });
        field
    }

    /// Nodal values of cell `c` (`nodes_per_cell × components`).
    #[inline]
    pub fn cell(&self, c: usize) -> &[f64] {
        let s = self.nodes_per_cell * self.components;
        &self.values[c * s..(c + 1) * s]
    }
    /// Mutable nodal values of cell `c`.
    #[inline]
    pub fn cell_mut(&mut self, c: usize) -> &mut [f64] {
        let s = self.nodes_per_cell * self.components;
        &mut self.values[c * s..(c + 1) * s]
    }

    /// Value of component `comp` at a point given by its reference coordinates in cell `c`.
    #[inline]
    pub fn eval_reference<const D: usize, B: CellBasis<D>>(
        &self,
        basis: &B,
        c: usize,
        xi: [f64; D],
        out: &mut [f64],
    ) {
        let mut phi = B::Values::zeroed();
        let phi = phi.as_mut();
        basis.eval_into(xi, phi);
        let vals = self.cell(c);
        let nc = self.components;
        out[..nc].iter_mut().for_each(|o| *o = 0.0);
        for i in 0..self.nodes_per_cell {
            for comp in 0..nc {
                out[comp] += phi[i] * vals[i * nc + comp];
            }
        }
    }

    /// Value at physical point `x` using the polynomial of host cell `c` (docs/method.md#particles).
    #[inline]
    pub fn eval<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
        &self,
        mesh: &Mesh<D, C>,
        basis: &B,
        c: usize,
        x: [f64; D],
        out: &mut [f64],
    ) {
        let xi = mesh.cell_geometry(c).to_reference(x);
        self.eval_reference(basis, c, xi, out);
    }

    /// `∫_Ω` of each component (up to 2), with a rule exact for the field.
    pub fn integral<const D: usize, C: ReferenceCell<D>>(
        &self,
        mesh: &Mesh<D, C>,
        tables: &CellTables<D>,
    ) -> [f64; 2] {
        let n = self.nodes_per_cell;
        let nc = self.components;
        super::cell_sum2(mesh.num_cells(), |c| {
            let g = mesh.cell_geometry(c);
            let v = self.cell(c);
            let mut s = [0.0; 2];
            for q in 0..tables.num_points() {
                let w = tables.weight(q, g);
                let phi = tables.phi_at(q);
                for i in 0..n {
                    for comp in 0..nc.min(2) {
                        s[comp] += w * phi[i] * v[i * nc + comp];
                    }
                }
            }
            s
        })
    }

    /// `‖u_h − u‖_{L²(Ω)}` summed over components, against an exact function, using `tables`
    /// (pick a rule of degree ≥ 2k + 6 for a smooth `u`).
    pub fn l2_error<const D: usize, C: ReferenceCell<D>, F>(
        &self,
        mesh: &Mesh<D, C>,
        tables: &CellTables<D>,
        exact: F,
    ) -> f64
    where
        F: Fn([f64; D], &mut [f64]) + Sync,
    {
        let n = self.nodes_per_cell;
        let nc = self.components;
        super::cell_sum(mesh.num_cells(), |c| {
            let g = mesh.cell_geometry(c);
            let v = self.cell(c);
            let mut s = 0.0;
            let mut ex = [0.0; 4];
            for q in 0..tables.num_points() {
                let x = g.to_physical(tables.rule.points[q]);
                exact(x, &mut ex[..nc]);
                let phi = tables.phi_at(q);
                for comp in 0..nc {
                    let mut uh = 0.0;
                    for i in 0..n {
                        uh += phi[i] * v[i * nc + comp];
                    }
                    s += tables.weight(q, g) * (uh - ex[comp]).powi(2);
                }
            }
            s
        })
        .sqrt()
    }

    /// Smallest and largest nodal value over all dofs (component 0).
    pub fn min_max(&self) -> (f64, f64) {
        self.values
            .iter()
            .step_by(self.components)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            })
    }

    /// Whether every value is finite; returns the first cell with a non-finite value.
    pub fn first_non_finite_cell(&self) -> Option<usize> {
        let s = self.nodes_per_cell * self.components;
        self.values
            .iter()
            .position(|v| !v.is_finite())
            .map(|i| i / s)
    }
}
