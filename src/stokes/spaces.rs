//! The four Stokes spaces of docs/method.md#function-spaces and the numbering of the condensed system.
//!
//! In dimension `D` (2: triangles, 3: tetrahedra):
//! * cell velocity `V_h = [DG P_k]^D`, local index `D i + comp` (node `i`, as in [`DgField`]);
//! * cell pressure `Q_h = DG P_{k−1}`;
//! * facet velocity `V̄_h = [CG P_k on the skeleton]^D` or `[DGT P_k]^D`: the scalar
//!   [`TraceSpace`] with `D` interleaved components, global condensed dof `D d + comp`;
//! * facet pressure `Q̄_h = DGT P_k`, global condensed dof `D N_ū + d`.
//!
//! The facet unknowns of one cell (the columns of `G_S,K`, method.md#stokes-cell-blocks) are ordered
//! `[ū (D a + comp for a in velocity_trace.cell_dofs(c)), p̄ (b in pressure_trace.cell_dofs(c))]`.

use super::StokesError;
use crate::fem::{CellBasis, DgField, LagrangeCell, TraceKind, TraceSpace};
use crate::mesh::{Mesh, Triangle};
use std::sync::Arc;

/// Spaces and dof maps of the HDG Stokes discretisation (docs/method.md#function-spaces).
#[derive(Clone, Debug)]
pub struct StokesSpaces<const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// Velocity degree `k`.
    pub degree: usize,
    /// Cell velocity basis `P_k` (per component).
    pub velocity_basis: C::Basis,
    /// Cell pressure basis `P_{k−1}`.
    pub pressure_basis: C::Basis,
    /// Scalar facet-velocity trace space (`D` interleaved components); shared with callers
    /// that evaluate `ū_h·n` as an advective flux.
    pub facet_velocity: Arc<TraceSpace>,
    /// Facet pressure space `DGT P_k`.
    pub facet_pressure: TraceSpace,
}

impl<const D: usize, C: LagrangeCell<D>> StokesSpaces<D, C> {
    /// The spaces of degree `k` on `mesh` with the given facet-velocity kind.
    ///
    /// # Errors
    /// [`StokesError::UnsupportedDegree`] unless `1 ≤ k ≤ 3`.
    pub fn new(
        mesh: &Mesh<D, C>,
        k: usize,
        facet_velocity: TraceKind,
    ) -> Result<Self, StokesError> {
        if !(1..=3).contains(&k) {
            return Err(StokesError::UnsupportedDegree(k));
        }
        let trace = match facet_velocity {
            TraceKind::Continuous => TraceSpace::continuous(mesh, k),
            TraceKind::Discontinuous => TraceSpace::discontinuous(mesh, k),
        };
        Ok(StokesSpaces {
            degree: k,
            velocity_basis: C::lagrange(k),
            pressure_basis: C::lagrange(k - 1),
            facet_velocity: Arc::new(trace),
            facet_pressure: TraceSpace::discontinuous(mesh, k),
        })
    }

    /// Local velocity unknowns per cell, `D dim P_k`.
    #[inline]
    pub fn cell_velocity_dim(&self) -> usize {
        D * self.velocity_basis.dim()
    }
    /// Local pressure unknowns per cell, `dim P_{k−1}`.
    #[inline]
    pub fn cell_pressure_dim(&self) -> usize {
        self.pressure_basis.dim()
    }
    /// Local unknowns `X_K = (u_K, p_K)` per cell.
    #[inline]
    pub fn local_dim(&self) -> usize {
        self.cell_velocity_dim() + self.cell_pressure_dim()
    }
    /// Facet-velocity unknowns touching one cell, `D × velocity-trace dofs per cell`.
    #[inline]
    pub fn cell_facet_velocity_dim(&self) -> usize {
        D * self.facet_velocity.dofs_per_cell
    }
    /// Facet unknowns `X̄_K = (ū_K, p̄_K)` touching one cell (the condensed local dimension).
    #[inline]
    pub fn condensed_local_dim(&self) -> usize {
        self.cell_facet_velocity_dim() + self.facet_pressure.dofs_per_cell
    }
    /// Global facet-velocity unknowns `D N_ū`.
    #[inline]
    pub fn num_facet_velocity_dofs(&self) -> usize {
        D * self.facet_velocity.num_dofs
    }
    /// Global facet-pressure unknowns `N_p̄`.
    #[inline]
    pub fn num_facet_pressure_dofs(&self) -> usize {
        self.facet_pressure.num_dofs
    }
    /// Size of the condensed system, `D N_ū + N_p̄`.
    #[inline]
    pub fn num_condensed_dofs(&self) -> usize {
        self.num_facet_velocity_dofs() + self.num_facet_pressure_dofs()
    }
    /// Condensed index of component `comp` of facet-velocity dof `d`.
    #[inline]
    pub fn velocity_dof(&self, d: usize, comp: usize) -> usize {
        D * d + comp
    }
    /// Condensed index of facet-pressure dof `d`.
    #[inline]
    pub fn pressure_dof(&self, d: usize) -> usize {
        self.num_facet_velocity_dofs() + d
    }

    /// Condensed global dofs of every cell, `num_cells × condensed_local_dim`, in the local
    /// order of the module docs (input of the [`crate::linalg::ScatterPlan`]).
    pub fn condensed_cell_dofs(&self, mesh: &Mesh<D, C>) -> Vec<u32> {
        let nf = self.condensed_local_dim();
        let mut dofs = Vec::with_capacity(mesh.num_cells() * nf);
        for c in 0..mesh.num_cells() {
            for &d in self.facet_velocity.cell_dofs(c) {
                for comp in 0..D {
                    dofs.push(self.velocity_dof(d as usize, comp) as u32);
                }
            }
            for &d in self.facet_pressure.cell_dofs(c) {
                dofs.push(self.pressure_dof(d as usize) as u32);
            }
        }
        dofs
    }

    /// Expected `LDLᵀ` pivot signs of the condensed system: +1 velocity, −1 pressure (method.md#stokes-static-condensation).
    pub fn pivot_signs(&self) -> Vec<i8> {
        let mut s = vec![1i8; self.num_condensed_dofs()];
        s[self.num_facet_velocity_dofs()..]
            .iter_mut()
            .for_each(|v| *v = -1);
        s
    }

    /// Zero cell velocity (`[DG P_k]^D`) and cell pressure (`DG P_{k−1}`) fields.
    pub fn zero_fields(&self, mesh: &Mesh<D, C>) -> (DgField, DgField) {
        (
            DgField::zeros_for(mesh.num_cells(), &self.velocity_basis, D),
            DgField::zeros_for(mesh.num_cells(), &self.pressure_basis, 1),
        )
    }
}

/// Value of the facet velocity `ū_h` on local facet `j` of cell `c` at a point whose facet basis
/// values (canonical order `A → B`, e.g. `FacetTables::facet_phi(q)`) are `facet_phi`.
///
/// `values` are the facet-velocity values, `D d + comp` for trace dof `d` (see
/// [`super::StokesSolution::facet_velocity`]). Dot with the outward normal for the flux `ū_h·n`.
#[inline]
pub fn facet_velocity_at<const D: usize>(
    space: &TraceSpace,
    values: &[f64],
    c: usize,
    j: usize,
    facet_phi: &[f64],
) -> [f64; D] {
    let dofs = space.cell_dofs(c);
    let mut u = [0.0; D];
    for (r, phi) in facet_phi.iter().enumerate().take(space.nodes_per_facet()) {
        let d = dofs[space.facet_node(c, j, r)] as usize;
        for (comp, uc) in u.iter_mut().enumerate() {
            *uc += phi * values[D * d + comp];
        }
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{rectangle, Diagonal};

    #[test]
    fn dimensions_k1_continuous() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [2, 2],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let s = StokesSpaces::new(&mesh, 1, TraceKind::Continuous).unwrap();
        // method.md#stokes-cell-blocks: k = 1, CG[facet]: 7 local unknowns, 6 + 6 facet unknowns per cell
        assert_eq!(s.local_dim(), 7);
        assert_eq!(s.condensed_local_dim(), 12);
        assert_eq!(s.num_facet_velocity_dofs(), 2 * 9);
        assert_eq!(s.num_facet_pressure_dofs(), 2 * 16);
        let d = StokesSpaces::new(&mesh, 1, TraceKind::Discontinuous).unwrap();
        assert_eq!(d.condensed_local_dim(), 18);
        assert!(StokesSpaces::new(&mesh, 4, TraceKind::Continuous).is_err());
    }
}
