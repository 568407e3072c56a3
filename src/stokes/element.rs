//! Per-cell blocks of the HDG Stokes system (docs/method.md#stokes-cell-blocks), as pure kernels that write
//! into caller buffers and allocate nothing.
//!
//! With test functions `w = φ_i e_c` (row `2i + c`), trial `u = φ_j e_d` (column `2j + d`),
//! `τ = 2μα/h_K`, outward normal `n`, facet basis `φ̄_r` and `∂_n φ = ∇φ·n`:
//!
//! ```text
//! A_uu[ic, jd] = ∫ (ρ/Δt) δ_cd φ_i φ_j + ∫ μ (δ_cd ∇φ_i·∇φ_j + ∂_c φ_j ∂_d φ_i)       (2μ ε:ε)
//!              + Σ_F∮ −μ φ_i (δ_cd ∂_nφ_j + n_d ∂_cφ_j) − μ φ_j (δ_cd ∂_nφ_i + n_c ∂_dφ_i)
//!              + Σ_F∮ τ δ_cd φ_i φ_j
//! B_up[ic, l]  = −∫ ψ_l ∂_c φ_i                                   (−∫ p ∇·w; its transpose is −∫ q ∇·u)
//! G_u[ic, rd]  = Σ_F∮ −τ δ_cd φ_i φ̄_r + μ φ̄_r (δ_cd ∂_nφ_i + n_c ∂_dφ_i)   (2μ ū·ε(w)n)
//! G_p[ic, r]   = Σ_F∮ φ̄_r n_c φ_i                                 (∮ p̄ n·w)
//! B_S[rc, sd]  = Σ_F∮ (τ δ_cd + [Γ_fs] (P_fs/h_K) n_c n_d) φ̄_r φ̄_s
//! B_S[rc, s]   = −Σ_F∮ φ̄_s n_c φ̄_r   (and its transpose for the (q̄, ū) block; (q̄, p̄) = 0)
//! Q_S[ic]      = ∫ φ_i (ρ g_c + f_c + ρ u*_c/Δt)
//! ```
//!
//! The whole local matrix `[[A_S, G_S], [G_Sᵀ, B_S]]` is symmetric (method.md#stokes-cell-blocks). Quadrature degrees
//! follow method.md#quadrature: exact for polynomial coefficients (`ρ`, `μ`, `u*` of any DG degree).

use super::spaces::StokesSpaces;
use super::BodyForce;
use crate::fem::{
    Buffer, CellBasis, CellTables, FacetTables, LagrangeCell, LagrangeInterval,
    LagrangeTetrahedron, LagrangeTriangle,
};
use crate::mesh::{CellGeometry, FacetGeometry, ReferenceCell, Triangle};

/// The stack buffer of one `D`-vector per cell basis function of the cell `C`.
type Vectors<const D: usize, C> = <<C as LagrangeCell<D>>::Basis as CellBasis<D>>::Vectors;
/// The stack buffer of one value per cell basis function of the cell `C`.
type Values<const D: usize, C> = <<C as LagrangeCell<D>>::Basis as CellBasis<D>>::Values;

/// Polynomial degrees of the coefficient fields of one solve; they fix the quadrature (method.md#quadrature).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CoefficientDegrees {
    /// Degree of the DG density `ρ`.
    pub density: usize,
    /// Degree of the DG viscosity `μ`.
    pub viscosity: usize,
    /// Degree of `u*` (`None`: steady).
    pub previous_velocity: Option<usize>,
    /// Whether an extra body force closure is present.
    pub force: bool,
}

/// Degrees of exactness of the cell and facet rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QuadratureDegrees {
    /// Triangle rule.
    pub cell: usize,
    /// Interval rule on each facet.
    pub facet: usize,
}

impl QuadratureDegrees {
    /// Exact degrees for velocity degree `k` (docs/method.md#quadrature): cell
    /// `max(2k−2, d_μ+2k−2, d_ρ+k, [d_ρ+2k, d_ρ+d_u*+k], [force])`, facet `d_μ + 2k`.
    pub fn new(k: usize, c: CoefficientDegrees, force_quadrature_degree: usize) -> Self {
        let mut cell = (2 * k - 2).max(c.viscosity + 2 * k - 2).max(c.density + k);
        if let Some(du) = c.previous_velocity {
            cell = cell.max(c.density + 2 * k).max(c.density + du + k);
        }
        if c.force {
            cell = cell.max(force_quadrature_degree);
        }
        QuadratureDegrees {
            cell,
            facet: c.viscosity + 2 * k,
        }
    }
}

/// Basis tabulations of every field entering the Stokes kernel in dimension `D`, for one set
/// of coefficient degrees (rebuilt only when those change).
#[derive(Clone, Debug)]
pub struct ElementTables<const D: usize = 2> {
    /// Velocity degree `k`.
    pub degree: usize,
    /// Coefficient degrees these tables were built for.
    pub coefficients: CoefficientDegrees,
    /// Rule degrees.
    pub quadrature: QuadratureDegrees,
    /// Cell velocity basis `P_k` at the cell rule.
    pub velocity: CellTables<D>,
    /// Cell pressure basis `P_{k−1}` at the cell rule.
    pub pressure: CellTables<D>,
    /// Density basis at the cell rule.
    pub density: CellTables<D>,
    /// Viscosity basis at the cell rule.
    pub viscosity: CellTables<D>,
    /// `u*` basis at the cell rule (unsteady only).
    pub previous_velocity: Option<CellTables<D>>,
    /// `P_k` cell basis and `P_k` facet basis at the facet rule.
    pub facet: FacetTables<D>,
    /// Viscosity basis at the facet rule.
    pub facet_viscosity: FacetTables<D>,
}

impl ElementTables {
    /// Tables for velocity degree `k` and the given coefficient degrees.
    pub fn new(k: usize, coefficients: CoefficientDegrees, force_quadrature_degree: usize) -> Self {
        let quadrature = QuadratureDegrees::new(k, coefficients, force_quadrature_degree);
        let pk = LagrangeTriangle::new(k);
        let viscosity_basis = LagrangeTriangle::new(coefficients.viscosity);
        ElementTables {
            degree: k,
            coefficients,
            quadrature,
            velocity: CellTables::new(&pk, quadrature.cell),
            pressure: CellTables::new(&LagrangeTriangle::new(k - 1), quadrature.cell),
            density: CellTables::new(
                &LagrangeTriangle::new(coefficients.density),
                quadrature.cell,
            ),
            viscosity: CellTables::new(&viscosity_basis, quadrature.cell),
            previous_velocity: coefficients
                .previous_velocity
                .map(|d| CellTables::new(&LagrangeTriangle::new(d), quadrature.cell)),
            facet: FacetTables::new(&pk, LagrangeInterval { degree: k }, quadrature.facet),
            facet_viscosity: FacetTables::new(
                &viscosity_basis,
                LagrangeInterval { degree: 0 },
                quadrature.facet,
            ),
        }
    }
}

impl ElementTables<3> {
    /// Tables for velocity degree `k` on tetrahedra (facet rule on the triangle facets, facet
    /// basis `P_k` on the triangle).
    pub fn new_tetrahedron(
        k: usize,
        coefficients: CoefficientDegrees,
        force_quadrature_degree: usize,
    ) -> Self {
        let quadrature = QuadratureDegrees::new(k, coefficients, force_quadrature_degree);
        let tet = LagrangeTetrahedron::new;
        let pk = tet(k);
        let viscosity_basis = tet(coefficients.viscosity);
        ElementTables {
            degree: k,
            coefficients,
            quadrature,
            velocity: CellTables::new(&pk, quadrature.cell),
            pressure: CellTables::new(&tet(k - 1), quadrature.cell),
            density: CellTables::new(&tet(coefficients.density), quadrature.cell),
            viscosity: CellTables::new(&viscosity_basis, quadrature.cell),
            previous_velocity: coefficients
                .previous_velocity
                .map(|d| CellTables::new(&tet(d), quadrature.cell)),
            facet: FacetTables::<3>::new_tetrahedron(
                &pk,
                &LagrangeTriangle::new(k),
                quadrature.facet,
            ),
            facet_viscosity: FacetTables::<3>::new_tetrahedron(
                &viscosity_basis,
                &LagrangeTriangle::new(0),
                quadrature.facet,
            ),
        }
    }
}

/// A reference cell the Stokes solver runs on: its Lagrange basis and how to tabulate the
/// element ([`ElementTables::new`] on triangles, [`ElementTables::new_tetrahedron`]).
pub trait StokesCell<const D: usize>: LagrangeCell<D> {
    /// The element tables for velocity degree `k` and the given coefficient degrees.
    fn element_tables(
        k: usize,
        coefficients: CoefficientDegrees,
        force_quadrature_degree: usize,
    ) -> ElementTables<D>;
}

impl StokesCell<2> for Triangle {
    fn element_tables(k: usize, c: CoefficientDegrees, force: usize) -> ElementTables<2> {
        ElementTables::new(k, c, force)
    }
}

impl StokesCell<3> for crate::mesh::Tetrahedron {
    fn element_tables(k: usize, c: CoefficientDegrees, force: usize) -> ElementTables<3> {
        ElementTables::new_tetrahedron(k, c, force)
    }
}

/// Everything the kernel needs to know about one cell of type `C` in dimension `D`.
#[derive(Clone, Copy, Debug)]
pub struct CellData<'a, const D: usize = 2, C: ReferenceCell<D> = Triangle> {
    /// Affine geometry (`h_K = geometry.diameter`).
    pub geometry: &'a CellGeometry<D>,
    /// The facets seen from this cell.
    pub facets: &'a C::FacetArray<FacetGeometry<D>>,
    /// `velocity_nodes[j m + r]` (`m` nodes per facet): position in the cell's facet-velocity
    /// trace dofs of node `r` (canonical order) of local facet `j`
    /// ([`crate::fem::TraceSpace::cell_facet_nodes`]).
    pub velocity_nodes: &'a [u8],
    /// Same for the facet pressure.
    pub pressure_nodes: &'a [u8],
    /// Whether local facet `j` carries the penalty free-slip term.
    pub free_slip: C::FacetArray<bool>,
    /// Nodal density values of the cell.
    pub density: &'a [f64],
    /// Nodal viscosity values of the cell.
    pub viscosity: &'a [f64],
    /// Nodal `u*` values of the cell (`D` interleaved components), unsteady only.
    pub previous_velocity: Option<&'a [f64]>,
}

/// Scalar parameters of the kernel.
#[derive(Clone, Copy)]
pub struct KernelParameters<'a, const D: usize = 2> {
    /// Interior penalty `α`.
    pub alpha: f64,
    /// Free-slip penalty `P_fs`.
    pub free_slip_penalty: f64,
    /// `Δt` (`None`: steady).
    pub dt: Option<f64>,
    /// Gravity `g`.
    pub gravity: [f64; D],
    /// Extra body force `f(x)`.
    pub force: Option<BodyForce<'a, D>>,
}

/// The blocks of method.md#stokes-cell-blocks for one cell, row-major (row = test function).
#[derive(Clone, Debug, Default)]
pub struct StokesBlocks {
    /// Cell velocity unknowns `n_u = D dim P_k`.
    pub nu: usize,
    /// Cell pressure unknowns `n_p = dim P_{k−1}`.
    pub np: usize,
    /// Facet-velocity unknowns of the cell `n_ū`.
    pub nub: usize,
    /// Facet unknowns of the cell `n_f = n_ū + n_p̄`.
    pub nf: usize,
    /// `A_uu`, `n_u × n_u`.
    pub a: Vec<f64>,
    /// `B_up`, `n_u × n_p`.
    pub b: Vec<f64>,
    /// Velocity rows of `G_S` (its pressure rows are zero), `n_u × n_f`.
    pub g: Vec<f64>,
    /// `B_S`, `n_f × n_f`.
    pub bf: Vec<f64>,
    /// Velocity rows of `Q_S` (its pressure rows are zero), `n_u`.
    pub q: Vec<f64>,
}

impl StokesBlocks {
    /// Zeroed blocks sized for `spaces`.
    pub fn new<const D: usize, C: LagrangeCell<D>>(spaces: &StokesSpaces<D, C>) -> Self {
        Self::zeros(
            spaces.cell_velocity_dim(),
            spaces.cell_pressure_dim(),
            spaces.cell_facet_velocity_dim(),
            spaces.condensed_local_dim(),
        )
    }

    /// Zeroed blocks for `n_u` cell velocity, `n_p` cell pressure, `n_ū` facet velocity and
    /// `n_f` facet unknowns.
    pub fn zeros(nu: usize, np: usize, nub: usize, nf: usize) -> Self {
        StokesBlocks {
            nu,
            np,
            nub,
            nf,
            a: vec![0.0; nu * nu],
            b: vec![0.0; nu * np],
            g: vec![0.0; nu * nf],
            bf: vec![0.0; nf * nf],
            q: vec![0.0; nu],
        }
    }
    fn clear(&mut self) {
        for v in [
            &mut self.a,
            &mut self.b,
            &mut self.g,
            &mut self.bf,
            &mut self.q,
        ] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `a · b` of two `D`-vectors, summed in coordinate order (in 2D `a₀b₀ + a₁b₁`).
#[inline(always)]
fn dot_d<const D: usize>(a: [f64; D], b: [f64; D]) -> f64 {
    let mut s = a[0] * b[0];
    for i in 1..D {
        s += a[i] * b[i];
    }
    s
}

/// Computes all blocks of method.md#stokes-cell-blocks for one cell into `blocks` (overwritten): the matrix blocks
/// ([`cell_matrix_blocks`]) and the load `Q_S` ([`cell_load`]). Allocates nothing.
///
/// # Panics
/// If `blocks` was sized for other spaces than `tables` (a bug, not a data error).
pub fn cell_blocks<const D: usize, C: LagrangeCell<D>>(
    tables: &ElementTables<D>,
    cell: &CellData<D, C>,
    params: &KernelParameters<D>,
    blocks: &mut StokesBlocks,
) {
    cell_matrix_blocks(tables, cell, params, blocks);
    cell_load(tables, cell, params, &mut blocks.q);
}

/// The velocity rows of the load `Q_S = ∫_K (ρ g + f + ρ u*/Δt)·w` of one cell into `q`
/// (`n_u`, overwritten). Allocates nothing.
pub fn cell_load<const D: usize, C: ReferenceCell<D>>(
    tables: &ElementTables<D>,
    cell: &CellData<D, C>,
    params: &KernelParameters<D>,
    q: &mut [f64],
) {
    let n = tables.velocity.num_basis;
    assert_eq!(q.len(), D * n);
    q.iter_mut().for_each(|v| *v = 0.0);
    let geo = cell.geometry;
    for qp in 0..tables.velocity.num_points() {
        let w = tables.velocity.weight(qp, geo);
        let phi = tables.velocity.phi_at(qp);
        let rho = dot(tables.density.phi_at(qp), cell.density);
        let mut f: [f64; D] = std::array::from_fn(|c| rho * params.gravity[c]);
        if let Some(force) = params.force {
            let extra = force(geo.to_physical(tables.velocity.rule.points[qp]));
            for (fc, e) in f.iter_mut().zip(extra) {
                *fc += e;
            }
        }
        if let (Some(dt), Some(us), Some(t)) = (
            params.dt,
            cell.previous_velocity,
            tables.previous_velocity.as_ref(),
        ) {
            let chi = t.phi_at(qp);
            for (l, x) in chi.iter().enumerate() {
                for (c, fc) in f.iter_mut().enumerate() {
                    *fc += rho * x * us[D * l + c] / dt;
                }
            }
        }
        for i in 0..n {
            for (c, fc) in f.iter().enumerate() {
                q[D * i + c] += w * phi[i] * fc;
            }
        }
    }
}

/// The matrix blocks `A_uu`, `B_up`, `G_S`, `B_S` of method.md#stokes-cell-blocks for one cell into `blocks`
/// (overwritten; `blocks.q` is left zero). They depend on `ρ`, `μ` and `Δt` only.
///
/// # Panics
/// If `blocks` was sized for other spaces than `tables` (a bug, not a data error).
pub fn cell_matrix_blocks<const D: usize, C: LagrangeCell<D>>(
    tables: &ElementTables<D>,
    cell: &CellData<D, C>,
    params: &KernelParameters<D>,
    blocks: &mut StokesBlocks,
) {
    let (n, np, m) = (
        tables.velocity.num_basis,
        tables.pressure.num_basis,
        tables.facet.num_facet_basis,
    );
    // k = 1 at compile-time sizes (loops unrolled, indices constant), any other degree at
    // run-time sizes: the same code
    match (D, n, np, m) {
        (2, 3, 1, 2) => matrix_blocks_sized::<D, C, 3, 1, 2>(tables, cell, params, blocks),
        (3, 4, 1, 3) => matrix_blocks_sized::<D, C, 4, 1, 3>(tables, cell, params, blocks),
        _ => matrix_blocks_sized::<D, C, 0, 0, 0>(tables, cell, params, blocks),
    }
}

/// [`cell_matrix_blocks`] with the sizes (cell velocity basis `N`, cell pressure basis `NP`,
/// facet basis `M`) fixed at compile time, or all `0`: read from `tables`. The velocity has
/// `D` components (row `D i + c`, column `D j + d`); the stack buffers are those of the cell's
/// Lagrange basis ([`LagrangeCell`]).
#[inline(always)]
fn matrix_blocks_sized<
    const D: usize,
    C: LagrangeCell<D>,
    const N: usize,
    const NP: usize,
    const M: usize,
>(
    tables: &ElementTables<D>,
    cell: &CellData<D, C>,
    params: &KernelParameters<D>,
    blocks: &mut StokesBlocks,
) {
    let (n, np, m) = if N == 0 {
        (
            tables.velocity.num_basis,
            tables.pressure.num_basis,
            tables.facet.num_facet_basis,
        )
    } else {
        (N, NP, M)
    };
    let (nu, nf, nub) = (D * n, blocks.nf, blocks.nub);
    assert_eq!(blocks.nu, nu);
    assert_eq!(blocks.np, np);
    blocks.clear();
    let geo = cell.geometry;
    let mut grad = Vectors::<D, C>::zeroed();
    let grad = grad.as_mut();

    // ---- cell integrals ----
    for q in 0..tables.velocity.num_points() {
        let w = tables.velocity.weight(q, geo);
        let phi = tables.velocity.phi_at(q);
        for (i, g) in grad.iter_mut().enumerate().take(n) {
            *g = geo.push_gradient(tables.velocity.dphi[q * n + i]);
        }
        let rho = dot(tables.density.phi_at(q), cell.density);
        let mu = dot(tables.viscosity.phi_at(q), cell.viscosity);
        let mass = params.dt.map_or(0.0, |dt| rho / dt);
        for i in 0..n {
            let gi = grad[i];
            for j in 0..n {
                let gj = grad[j];
                let gg = dot_d(gi, gj);
                let m = mass * phi[i] * phi[j];
                for c in 0..D {
                    let row = (D * i + c) * nu + D * j;
                    for d in 0..D {
                        blocks.a[row + d] += if c == d {
                            w * (m + mu * (gg + gj[c] * gi[c]))
                        } else {
                            w * mu * gj[c] * gi[d]
                        };
                    }
                }
            }
        }
        let psi = tables.pressure.phi_at(q);
        for i in 0..n {
            for c in 0..D {
                for l in 0..np {
                    blocks.b[(D * i + c) * np + l] -= w * psi[l] * grad[i][c];
                }
            }
        }
    }

    // ---- facet integrals ----
    let h = geo.diameter;
    let ft = &tables.facet;
    debug_assert_eq!(m, ft.num_facet_basis);
    for j in 0..C::NUM_FACETS {
        let fg = &cell.facets[j];
        let nrm = fg.normal;
        let pfs = if cell.free_slip[j] {
            params.free_slip_penalty / h
        } else {
            0.0
        };
        let vnode = &cell.velocity_nodes[j * m..(j + 1) * m];
        let pnode = &cell.pressure_nodes[j * m..(j + 1) * m];
        for q in 0..ft.num_points() {
            let w = ft.weight(q, fg);
            let phi = ft.cell_phi(j, fg, q);
            let dphi = ft.cell_dphi(j, fg, q);
            for (i, g) in grad.iter_mut().enumerate().take(n) {
                *g = geo.push_gradient(dphi[i]);
            }
            let mut dn = Values::<D, C>::zeroed();
            let dn = dn.as_mut();
            for i in 0..n {
                dn[i] = dot_d(grad[i], nrm);
            }
            let mu = dot(tables.facet_viscosity.cell_phi(j, fg, q), cell.viscosity);
            let tau = 2.0 * mu * params.alpha / h;
            let phib = ft.facet_phi(q);
            // A_uu facet terms
            for i in 0..n {
                for jj in 0..n {
                    for c in 0..D {
                        for d in 0..D {
                            let delta = if c == d { 1.0 } else { 0.0 };
                            let v = -mu * phi[i] * (delta * dn[jj] + nrm[d] * grad[jj][c])
                                - mu * phi[jj] * (delta * dn[i] + nrm[c] * grad[i][d])
                                + tau * delta * phi[i] * phi[jj];
                            blocks.a[(D * i + c) * nu + D * jj + d] += w * v;
                        }
                    }
                }
            }
            // G_S velocity rows: (w, ū) and (w, p̄)
            for i in 0..n {
                for c in 0..D {
                    let row = (D * i + c) * nf;
                    for r in 0..m {
                        let (vr, pr) = (vnode[r] as usize, pnode[r] as usize);
                        for d in 0..D {
                            let delta = if c == d { 1.0 } else { 0.0 };
                            let v = -tau * delta * phi[i] * phib[r]
                                + mu * phib[r] * (delta * dn[i] + nrm[c] * grad[i][d]);
                            blocks.g[row + D * vr + d] += w * v;
                        }
                        blocks.g[row + nub + pr] += w * phib[r] * nrm[c] * phi[i];
                    }
                }
            }
            // B_S: (w̄, ū), (w̄, p̄), (q̄, ū)
            for r in 0..m {
                let vr = vnode[r] as usize;
                for c in 0..D {
                    let row = (D * vr + c) * nf;
                    for s in 0..m {
                        let (vs, ps) = (vnode[s] as usize, pnode[s] as usize);
                        for d in 0..D {
                            let delta = if c == d { 1.0 } else { 0.0 };
                            let v = (tau * delta + pfs * nrm[c] * nrm[d]) * phib[r] * phib[s];
                            blocks.bf[row + D * vs + d] += w * v;
                        }
                        let v = -w * phib[s] * nrm[c] * phib[r];
                        blocks.bf[row + nub + ps] += v;
                        blocks.bf[(nub + ps) * nf + D * vr + c] += v;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::TraceKind;
    use crate::linalg::cholesky_in_place;
    use crate::mesh::{rectangle, Diagonal, Mesh};

    fn setup(k: usize, kind: TraceKind, diag: Diagonal) -> (Mesh, StokesSpaces) {
        let mesh = rectangle([[0.0, 0.0], [1.0, 0.7]], [2, 2], diag, [false; 2]).unwrap();
        let spaces = StokesSpaces::new(&mesh, k, kind).unwrap();
        (mesh, spaces)
    }

    fn cell_data<'a>(
        mesh: &'a Mesh,
        spaces: &'a StokesSpaces,
        c: usize,
        rho: &'a [f64],
        mu: &'a [f64],
        us: Option<&'a [f64]>,
    ) -> CellData<'a> {
        let k = spaces.degree;
        let (vn, pn) = (
            spaces.facet_velocity.cell_facet_nodes(c),
            spaces.facet_pressure.cell_facet_nodes(c),
        );
        for j in 0..3 {
            for r in 0..=k {
                assert_eq!(
                    vn[j * (k + 1) + r] as usize,
                    spaces.facet_velocity.facet_node(c, j, r)
                );
                assert_eq!(
                    pn[j * (k + 1) + r] as usize,
                    spaces.facet_pressure.facet_node(c, j, r)
                );
            }
        }
        CellData {
            geometry: mesh.cell_geometry(c),
            facets: mesh.facet_geometry(c),
            velocity_nodes: vn,
            pressure_nodes: pn,
            free_slip: [false, true, false],
            density: rho,
            viscosity: mu,
            previous_velocity: us,
        }
    }

    fn params(dt: Option<f64>, k: usize) -> KernelParameters<'static> {
        KernelParameters {
            alpha: 6.0 * (k * k) as f64,
            free_slip_penalty: 1e3,
            dt,
            gravity: [0.0, 0.0],
            force: None,
        }
    }

    fn coeffs(dt: Option<f64>) -> CoefficientDegrees {
        CoefficientDegrees {
            density: 1,
            viscosity: 1,
            previous_velocity: dt.map(|_| 0),
            force: false,
        }
    }

    /// Asserts that the local matrix `[[A, G], [Gᵀ, B_S]]` is symmetric and `A_uu` is SPD.
    fn assert_symmetric_with_spd_a(b: &StokesBlocks, label: &str) {
        let (nu, nf) = (b.nu, b.nf);
        let scale = b.a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in 0..nu {
            for j in 0..nu {
                assert!(
                    (b.a[i * nu + j] - b.a[j * nu + i]).abs() < 1e-13 * scale,
                    "{label}"
                );
            }
        }
        let scale_f = b.bf.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in 0..nf {
            for j in 0..nf {
                let e = (b.bf[i * nf + j] - b.bf[j * nf + i]).abs();
                assert!(e < 1e-13 * scale_f, "{label}: B_S ({i},{j})");
            }
        }
        let mut l = b.a.clone();
        assert!(
            cholesky_in_place(&mut l, nu, 1e-12).is_ok(),
            "{label}: A_uu SPD"
        );
    }

    /// Asserts the local momentum rows `A u + B p + G X̄ = Q` for the nodal values of `u`, `p`
    /// in the cell of geometry `g` and the facet unknowns `xf`.
    fn assert_momentum_rows<const D: usize, C: LagrangeCell<D>>(
        b: &StokesBlocks,
        spaces: &StokesSpaces<D, C>,
        g: &CellGeometry<D>,
        (u, p): (impl Fn([f64; D]) -> [f64; D], impl Fn([f64; D]) -> f64),
        xf: &[f64],
        label: &str,
    ) {
        let xu: Vec<f64> = spaces
            .velocity_basis
            .nodes()
            .iter()
            .flat_map(|xi| u(g.to_physical(*xi)))
            .collect();
        let xp: Vec<f64> = spaces
            .pressure_basis
            .nodes()
            .iter()
            .map(|xi| p(g.to_physical(*xi)))
            .collect();
        for row in 0..b.nu {
            let mut r = -b.q[row];
            r += dot(&b.a[row * b.nu..(row + 1) * b.nu], &xu);
            r += dot(&b.b[row * b.np..(row + 1) * b.np], &xp);
            r += dot(&b.g[row * b.nf..(row + 1) * b.nf], xf);
            assert!(r.abs() < 1e-12, "{label} row {row}: residual {r:e}");
        }
    }

    #[test]
    fn local_matrix_is_symmetric_and_a_uu_is_spd() {
        for k in 1..=3 {
            for kind in [TraceKind::Continuous, TraceKind::Discontinuous] {
                for diag in [Diagonal::Right, Diagonal::Crossed] {
                    for dt in [None, Some(0.1)] {
                        let (mesh, spaces) = setup(k, kind, diag);
                        let tables = ElementTables::new(k, coeffs(dt), 2 * k + 2);
                        let rho = [1.0, 2.0, 3.0];
                        let mu = [1.0, 0.5, 2.0];
                        let us = [0.0, 0.0];
                        let mut b = StokesBlocks::new(&spaces);
                        let cd = cell_data(&mesh, &spaces, 1, &rho, &mu, dt.map(|_| &us[..]));
                        cell_blocks(&tables, &cd, &params(dt, k), &mut b);
                        assert_symmetric_with_spd_a(&b, &format!("k {k} {kind:?} {dt:?}"));
                    }
                }
            }
        }
    }

    /// The k = 1 kernel with compile-time sizes is the run-time-size kernel, bit for bit.
    #[test]
    fn linear_kernel_equals_runtime_size_kernel() {
        for kind in [TraceKind::Continuous, TraceKind::Discontinuous] {
            let (mesh, spaces) = setup(1, kind, Diagonal::Crossed);
            let tables = ElementTables::new(1, coeffs(Some(0.1)), 4);
            let (rho, mu) = ([1.0, 2.0, 3.0], [1.0, 0.5, 2.0]);
            for c in 0..mesh.num_cells() {
                let cd = cell_data(&mesh, &spaces, c, &rho, &mu, None);
                let mut fast = StokesBlocks::new(&spaces);
                let mut slow = StokesBlocks::new(&spaces);
                cell_matrix_blocks(&tables, &cd, &params(Some(0.1), 1), &mut fast);
                matrix_blocks_sized::<2, Triangle, 0, 0, 0>(
                    &tables,
                    &cd,
                    &params(Some(0.1), 1),
                    &mut slow,
                );
                assert_eq!(fast.a, slow.a);
                assert_eq!(fast.b, slow.b);
                assert_eq!(fast.g, slow.g);
                assert_eq!(fast.bf, slow.bf);
            }
        }
    }

    /// Facet unknowns of a cell from functions of x: ū = u_bar(x), p̄ = p_bar(x) at nodes.
    fn facet_vector(
        mesh: &Mesh,
        spaces: &StokesSpaces,
        c: usize,
        u_bar: impl Fn([f64; 2]) -> [f64; 2],
        p_bar: impl Fn([f64; 2]) -> f64,
    ) -> Vec<f64> {
        let k = spaces.degree;
        let nub = spaces.cell_facet_velocity_dim();
        let mut x = vec![0.0; spaces.condensed_local_dim()];
        for j in 0..3 {
            let f = mesh.cell_facets[c][j] as usize;
            let [a, bv] = mesh.facets[f].vertices;
            let (pa, pb) = (mesh.vertices[a as usize], mesh.vertices[bv as usize]);
            for r in 0..=k {
                let t = r as f64 / k as f64;
                let p = [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])];
                let v = u_bar(p);
                let av = spaces.facet_velocity.facet_node(c, j, r);
                x[2 * av] = v[0];
                x[2 * av + 1] = v[1];
                x[nub + spaces.facet_pressure.facet_node(c, j, r)] = p_bar(p);
            }
        }
        x
    }

    /// Exact polynomial solution in the space ⇒ the local momentum rows hold exactly:
    /// `A u + B p + G X̄ = Q` with ū, p̄ the traces of u, p and `f = −∇·(2μ ε(u)) + ∇p`.
    #[test]
    fn local_momentum_consistent_for_polynomial_solution() {
        for k in 1..=3 {
            let (mesh, spaces) = setup(k, TraceKind::Continuous, Diagonal::Right);
            let tables = ElementTables::new(
                k,
                CoefficientDegrees {
                    density: 0,
                    viscosity: 0,
                    previous_velocity: None,
                    force: true,
                },
                2 * k + 2,
            );
            let mu = [0.7];
            let rho = [1.0];
            // u = (x + 2y, 3x − y) (linear, div-free), p = 0.5 + (k ≥ 2: x − 2y)
            let u = |x: [f64; 2]| [x[0] + 2.0 * x[1], 3.0 * x[0] - x[1]];
            let lin = if k >= 2 { 1.0 } else { 0.0 };
            let p = move |x: [f64; 2]| 0.5 + lin * (x[0] - 2.0 * x[1]);
            let force = move |_x: [f64; 2]| [lin, -2.0 * lin];
            let mut pr = params(None, k);
            pr.force = Some(&force);
            let c = 2;
            let cd = cell_data(&mesh, &spaces, c, &rho, &mu, None);
            let mut b = StokesBlocks::new(&spaces);
            cell_blocks(&tables, &cd, &pr, &mut b);
            let xf = facet_vector(&mesh, &spaces, c, u, p);
            let g = mesh.cell_geometry(c);
            assert_momentum_rows(&b, &spaces, g, (u, p), &xf, &format!("k {k}"));
        }
    }

    /// The mass term: for constant u = ū = (1, 0), `A u + G ū = ∫ ρ φ_i e_x/Δt`, whose sum is
    /// `ρ̄ |K| / Δt` (hand value).
    #[test]
    fn mass_term_hand_value() {
        let k = 2;
        let (mesh, spaces) = setup(k, TraceKind::Discontinuous, Diagonal::Left);
        let dt = 0.25;
        let tables = ElementTables::new(k, coeffs(Some(dt)), 6);
        let rho = [2.0, 2.0, 2.0];
        let mu = [1.0, 1.0, 1.0];
        let us = [0.0, 0.0];
        let c = 0;
        let cd = cell_data(&mesh, &spaces, c, &rho, &mu, Some(&us));
        let mut b = StokesBlocks::new(&spaces);
        cell_blocks(&tables, &cd, &params(Some(dt), k), &mut b);
        let xu: Vec<f64> = (0..b.nu)
            .map(|i| if i % 2 == 0 { 1.0 } else { 0.0 })
            .collect();
        let xf = facet_vector(&mesh, &spaces, c, |_| [1.0, 0.0], |_| 0.0);
        let mut total = [0.0; 2];
        for row in 0..b.nu {
            let r = dot(&b.a[row * b.nu..(row + 1) * b.nu], &xu)
                + dot(&b.g[row * b.nf..(row + 1) * b.nf], &xf);
            total[row % 2] += r;
        }
        let area = mesh.cell_geometry(c).area();
        assert!((total[0] - 2.0 * area / dt).abs() < 1e-13, "{}", total[0]);
        assert!(total[1].abs() < 1e-13);
    }

    mod tetrahedra {
        //! The same kernels on tetrahedra: symmetry, definiteness and consistency with a
        //! polynomial solution of the space.
        use super::super::*;
        use super::{assert_momentum_rows, assert_symmetric_with_spd_a};
        use crate::fem::TraceKind;
        use crate::mesh::{cuboid, Mesh, Tetrahedron};

        type TetMesh = Mesh<3, Tetrahedron>;

        fn setup(k: usize, kind: TraceKind) -> (TetMesh, StokesSpaces<3, Tetrahedron>) {
            let mesh = cuboid([[0.0, 0.0, 0.0], [1.0, 0.7, 0.9]], [2, 2, 2], [false; 3]).unwrap();
            let spaces = StokesSpaces::new(&mesh, k, kind).unwrap();
            (mesh, spaces)
        }

        fn cell_data<'a>(
            mesh: &'a TetMesh,
            spaces: &'a StokesSpaces<3, Tetrahedron>,
            c: usize,
            rho: &'a [f64],
            mu: &'a [f64],
            us: Option<&'a [f64]>,
        ) -> CellData<'a, 3, Tetrahedron> {
            CellData {
                geometry: mesh.cell_geometry(c),
                facets: mesh.facet_geometry(c),
                velocity_nodes: spaces.facet_velocity.cell_facet_nodes(c),
                pressure_nodes: spaces.facet_pressure.cell_facet_nodes(c),
                free_slip: [false, true, false, false],
                density: rho,
                viscosity: mu,
                previous_velocity: us,
            }
        }

        fn params(dt: Option<f64>, k: usize) -> KernelParameters<'static, 3> {
            KernelParameters {
                alpha: 6.0 * (k * k) as f64,
                free_slip_penalty: 1e3,
                dt,
                gravity: [0.0, 0.0, -1.0],
                force: None,
            }
        }

        #[test]
        fn local_matrix_is_symmetric_and_a_uu_is_spd_on_tetrahedra() {
            for k in 1..=3 {
                for kind in [TraceKind::Continuous, TraceKind::Discontinuous] {
                    for dt in [None, Some(0.1)] {
                        let (mesh, spaces) = setup(k, kind);
                        let coeffs = CoefficientDegrees {
                            density: 1,
                            viscosity: 1,
                            previous_velocity: dt.map(|_| 0),
                            force: false,
                        };
                        let tables = ElementTables::new_tetrahedron(k, coeffs, 2 * k + 2);
                        let (rho, mu, us) = ([1.0, 2.0, 3.0, 1.5], [1.0, 0.5, 2.0, 0.8], [0.0; 3]);
                        let mut b = StokesBlocks::new(&spaces);
                        let cd = cell_data(&mesh, &spaces, 5, &rho, &mu, dt.map(|_| &us[..]));
                        cell_blocks(&tables, &cd, &params(dt, k), &mut b);
                        assert_eq!(b.nu, 3 * (k + 1) * (k + 2) * (k + 3) / 6);
                        assert_symmetric_with_spd_a(&b, &format!("k {k} {kind:?} {dt:?}"));
                    }
                }
            }
        }

        /// Facet unknowns of cell `c` from functions of x at the facet nodes (canonical order).
        fn facet_vector(
            mesh: &TetMesh,
            spaces: &StokesSpaces<3, Tetrahedron>,
            c: usize,
            u_bar: impl Fn([f64; 3]) -> [f64; 3],
            p_bar: impl Fn([f64; 3]) -> f64,
        ) -> Vec<f64> {
            let k = spaces.degree;
            let nodes = LagrangeTriangle::new(k).nodes;
            let nub = spaces.cell_facet_velocity_dim();
            let mut x = vec![0.0; spaces.condensed_local_dim()];
            for j in 0..4 {
                let f = mesh.cell_facets[c][j] as usize;
                let v = mesh.facets[f].vertices.map(|i| mesh.vertices[i as usize]);
                for (r, xi) in nodes.iter().enumerate() {
                    let p: [f64; 3] = std::array::from_fn(|d| {
                        v[0][d] + xi[0] * (v[1][d] - v[0][d]) + xi[1] * (v[2][d] - v[0][d])
                    });
                    let av = spaces.facet_velocity.facet_node(c, j, r);
                    let u = u_bar(p);
                    x[3 * av..3 * av + 3].copy_from_slice(&u);
                    x[nub + spaces.facet_pressure.facet_node(c, j, r)] = p_bar(p);
                }
            }
            x
        }

        /// Exact polynomial solution in the space ⇒ the local momentum rows hold exactly.
        #[test]
        fn local_momentum_consistent_for_polynomial_solution_on_tetrahedra() {
            for k in 1..=3 {
                for kind in [TraceKind::Continuous, TraceKind::Discontinuous] {
                    let (mesh, spaces) = setup(k, kind);
                    let coeffs = CoefficientDegrees {
                        density: 0,
                        viscosity: 0,
                        previous_velocity: None,
                        force: true,
                    };
                    let tables = ElementTables::new_tetrahedron(k, coeffs, 2 * k + 2);
                    let (mu, rho) = ([0.7], [1.0]);
                    // u linear and divergence-free, p = 0.5 + (k ≥ 2: x − 2y + z); f = ∇p − ρ g
                    let u = |x: [f64; 3]| {
                        [
                            x[0] + 2.0 * x[1] - x[2],
                            3.0 * x[0] - x[1] + x[2],
                            x[0] - x[1],
                        ]
                    };
                    let lin = if k >= 2 { 1.0 } else { 0.0 };
                    let p = move |x: [f64; 3]| 0.5 + lin * (x[0] - 2.0 * x[1] + x[2]);
                    let force = move |_x: [f64; 3]| [lin, -2.0 * lin, lin + 1.0];
                    let mut pr = params(None, k);
                    pr.force = Some(&force);
                    for c in [0, 7, 21] {
                        let cd = cell_data(&mesh, &spaces, c, &rho, &mu, None);
                        let mut b = StokesBlocks::new(&spaces);
                        cell_blocks(&tables, &cd, &pr, &mut b);
                        let xf = facet_vector(&mesh, &spaces, c, u, p);
                        let g = mesh.cell_geometry(c);
                        let label = format!("k {k} {kind:?} cell {c}");
                        assert_momentum_rows(&b, &spaces, g, (u, p), &xf, &label);
                    }
                }
            }
        }
    }
}
