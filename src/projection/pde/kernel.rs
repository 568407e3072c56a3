//! The per-cell kernels of the PDE-constrained projection (docs/method.md#static-condensation),
//! as pure functions that write into caller buffers and allocate nothing (the scratch of
//! [`condensed_cell`] is sized once per thread):
//!
//! * [`fixed_terms`]: the particle- and step-independent blocks of one local system,
//!   `ζ ∫∇φ_i·∇φ_j + β ∮ φ_i φ_j`, `−β ∮ φ_i φ̄_r` and `β ∮ φ̄_r φ̄_s`;
//! * [`condensed_cell`]: the local system `K = [[N + N_p, G], [Gᵀ, 0]]`, `C = [L; H]` of one
//!   cell from its particles, the fixed blocks, the weight and the flux, and its static
//!   condensation ([`condense_local`]): the cell's part of the condensed facet matrix and
//!   right-hand sides, and the records `Y = K⁻¹ C`, `z = K⁻¹ [Q_p; R]` of the back substitution.
//!
//! The loops over cells that call them are in `assemble.rs`.

use super::Basis;
use crate::fem::{
    Buffer, CellBasis, CellTables, DgField, FacetTables, LagrangeCell, LagrangeTetrahedron,
    LagrangeTriangle,
};
use crate::mesh::{CellGeometry, FacetGeometry, Mesh, ReferenceCell, Triangle};
use crate::projection::{particle_contributions, ParticleView, ProjectionError, UNISOLVENCE_TOL};

/// The stack buffer of one `D`-vector per cell basis function of the cell `C`.
type Vectors<const D: usize, C> = <Basis<D, C> as CellBasis<D>>::Vectors;

/// The tabulations every cell kernel reads: the cell basis `P_k`, its cell rule (degree `3k`)
/// and its facet rule with the facet basis (degree `3k + 1`).
pub(crate) struct KernelTables<'a, const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// Cell basis `P_k`.
    pub basis: &'a Basis<D, C>,
    /// Cell quadrature tables of the basis.
    pub cell: &'a CellTables<D>,
    /// Facet quadrature tables of the basis and the facet basis `DGT P_k`.
    pub facet: &'a FacetTables<D>,
}

/// Everything [`condensed_cell`] reads about one cell.
pub(crate) struct CellData<'a, const D: usize = 2, C: ReferenceCell<D> = Triangle> {
    /// The mesh (geometry of the cell).
    pub mesh: &'a Mesh<D, C>,
    /// Cell index `c`.
    pub index: usize,
    /// The particles, grouped by cell (those of `c` enter the kernel).
    pub particles: &'a ParticleView<'a, D>,
    /// The cell's [`fixed_terms`] (`n² + n n_F + n_F²`).
    pub fixed: &'a [f64],
    /// `∫_K φ_i` (`n`): the constraint row `G` when the cell weight is 1.
    pub unit_weights: &'a [f64],
    /// `(a·n) w̄` at the facet points (`C::NUM_FACETS × n_q`, facet-major).
    pub flux: &'a [f64],
    /// `∫_K ψ*` per component: the old state `R` of the conservation law.
    pub old_integrals: &'a [f64],
}

/// Scalar parameters of [`condensed_cell`] (the same for every cell of one projection).
pub(crate) struct KernelParameters<'a, const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// Time step `Δt`.
    pub dt: f64,
    /// Weight `w` of the state equation's cell term, `None` = 1.
    pub cell_weight: Option<(&'a Basis<D, C>, &'a DgField)>,
}

/// What [`condensed_cell`] writes for one cell (`n = dim P_k`, `n_F` facet dofs of the cell,
/// `dim` components), all row-major and overwritten.
pub(crate) struct CondensedCell<'a> {
    /// `B − Cᵀ K⁻¹ C` (`n_F × n_F`): the cell's part of the condensed facet matrix.
    pub matrix: &'a mut [f64],
    /// `−Cᵀ K⁻¹ [Q_p; R]` (`n_F × dim`): its part of the condensed right-hand sides.
    pub rhs: &'a mut [f64],
    /// `Y = K⁻¹ C` (`(n + 1) × n_F`), kept for the back substitution.
    pub y: &'a mut [f64],
    /// `z = K⁻¹ [Q_p; R]` (`(n + 1) × dim`), kept for the back substitution.
    pub z: &'a mut [f64],
}

/// Per-thread scratch of [`condensed_cell`].
#[derive(Default)]
pub(crate) struct Scratch {
    a: Vec<f64>,
    g: Vec<f64>,
    c: Vec<f64>,
}

/// The particle- and step-independent blocks of the local system of one cell into `out`
/// (overwritten): `ζ ∫∇φ_i·∇φ_j + β ∮ φ_i φ_j` (`n × n`), then `−β ∮ φ_i φ̄_r` (`n × n_F`), then
/// `β ∮ φ̄_r φ̄_s` (`n_F × n_F`). Allocates nothing.
pub(crate) fn fixed_terms<const D: usize, C: LagrangeCell<D>>(
    tables: &KernelTables<D, C>,
    geo: &CellGeometry<D>,
    facets: &C::FacetArray<FacetGeometry<D>>,
    (beta, zeta): (f64, f64),
    out: &mut [f64],
) {
    let (ct, ft) = (tables.cell, tables.facet);
    let n = tables.basis.dim();
    let m = ft.num_facet_basis;
    let nfd = C::NUM_FACETS * m;
    let nq = ft.num_points();
    assert_eq!(out.len(), n * n + n * nfd + nfd * nfd);
    out.iter_mut().for_each(|v| *v = 0.0);
    let (a, rest) = out.split_at_mut(n * n);
    let (cm, b) = rest.split_at_mut(n * nfd);
    if zeta != 0.0 {
        for q in 0..ct.num_points() {
            let dphi = &ct.dphi[q * n..(q + 1) * n];
            let mut grad = Vectors::<D, C>::zeroed();
            let grad = grad.as_mut();
            for i in 0..n {
                grad[i] = geo.push_gradient(dphi[i]);
            }
            let zw = zeta * ct.weight(q, geo);
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] += zw * dot_d(grad[i], grad[j]);
                }
            }
        }
    }
    for (j, fg) in facets.as_ref().iter().enumerate() {
        for q in 0..nq {
            let w = beta * ft.weight(q, fg);
            let phi = ft.cell_phi(j, fg, q);
            let fphi = ft.facet_phi(q);
            for i in 0..n {
                for jj in 0..n {
                    a[i * n + jj] += w * phi[i] * phi[jj];
                }
                for r in 0..m {
                    cm[i * nfd + j * m + r] -= w * phi[i] * fphi[r];
                }
            }
            for r in 0..m {
                for rr in 0..m {
                    b[(j * m + r) * nfd + j * m + rr] += w * fphi[r] * fphi[rr];
                }
            }
        }
    }
}

/// The local system of one cell and its static condensation (docs/method.md#static-condensation)
/// into `out`: with `n = dim P_k`, `A = N + N_p` (the particle Gram matrix plus the fixed
/// blocks), `G = ∫ w φ`, `C = [L; Δt H]` (`H = ∮ (a·n) w̄ φ̄`) and the right sides
/// `[Q_p; R]` (`R = ∫ ψ*`), it writes `B − Cᵀ K⁻¹ C`, `−Cᵀ K⁻¹ [Q_p; R]`, `K⁻¹ C` and
/// `K⁻¹ [Q_p; R]` ([`condense_local`]). Allocates nothing once `s` has grown.
///
/// # Errors
/// [`ProjectionError::EmptyCell`] for a cell without particles,
/// [`ProjectionError::NotUnisolvent`] for a singular local block.
pub(crate) fn condensed_cell<const D: usize, C: LagrangeCell<D>>(
    tables: &KernelTables<D, C>,
    cell: &CellData<D, C>,
    params: &KernelParameters<D, C>,
    s: &mut Scratch,
    out: CondensedCell,
) -> Result<(), ProjectionError> {
    let (ct, ft, basis) = (tables.cell, tables.facet, tables.basis);
    let (mesh, c) = (cell.mesh, cell.index);
    let k = basis.degree();
    let n = basis.dim();
    let m = ft.num_facet_basis;
    let nfd = C::NUM_FACETS * m;
    let nl = n + 1;
    let nq = ft.num_points();
    let dt = params.dt;
    let CondensedCell {
        matrix: sc,
        rhs: sr,
        y,
        z,
    } = out;
    s.a.resize(n * n, 0.0);
    s.g.resize(n, 0.0);
    s.c.resize(nl * nfd, 0.0);
    // Q_p, `n × dim` (`dim ≤ D`): one D-vector per basis function
    assert!(
        cell.particles.dim <= D,
        "more components than the dimension"
    );
    let mut qp = Vectors::<D, C>::zeroed();
    let qp = qp.as_mut().as_flattened_mut();
    let found = particle_contributions(mesh, basis, cell.particles, c, &mut s.a, qp);
    // Fewer than dim P_k particles still give a nonsingular local system: the
    // mass constraint, ζ∫∇ψ·∇ψ and the facet penalty β control the directions the
    // particles miss (as in the reference, which only rejects empty cells); a
    // singular block is reported by the local factorisation below.
    if found == 0 {
        return Err(ProjectionError::EmptyCell { cell: c });
    }
    let geo = mesh.cell_geometry(c);
    // the particle-independent terms ζ ∫∇φ·∇φ, β-facet blocks
    let (fa, rest) = cell.fixed.split_at(n * n);
    let (fc, fb) = rest.split_at(n * nfd);
    s.a.iter_mut().zip(fa).for_each(|(a, f)| *a += f);
    s.c[..n * nfd].copy_from_slice(fc);
    sc.copy_from_slice(fb);
    // G = ∫ w φ (the constraint row times Δt, as the flux row Δt H and the old state ∫ ψ*)
    match params.cell_weight {
        None => s.g.copy_from_slice(cell.unit_weights),
        Some((wb, wf)) => {
            s.g.iter_mut().for_each(|v| *v = 0.0);
            for q in 0..ct.num_points() {
                let w = ct.weight(q, geo) * weight_at(wb, wf, c, ct, q);
                let phi = ct.phi_at(q);
                for i in 0..n {
                    s.g[i] += w * phi[i];
                }
            }
        }
    }
    // the flux row Δt ∮ (a·n) w̄ φ̄
    let crow = &mut s.c[n * nfd..];
    crow.iter_mut().for_each(|v| *v = 0.0);
    let fgs = mesh.facet_geometry(c);
    for j in 0..C::NUM_FACETS {
        let fg = &fgs[j];
        for q in 0..nq {
            let w = ft.weight(q, fg);
            let fphi = ft.facet_phi(q);
            let fl = cell.flux[j * nq + q];
            for r in 0..m {
                crow[j * m + r] += dt * w * fl * fphi[r];
            }
        }
    }
    let singular = || ProjectionError::NotUnisolvent {
        cell: c,
        found,
        degree: k,
    };
    let old = cell.old_integrals;
    let (a, g, cm) = (&s.a[..], &s.g[..], &s.c[..]);
    // k = 1 at compile-time sizes (triangles, tetrahedra), any other degree at run-time sizes
    match (D, n, nfd) {
        (2, 3, 6) => condense_local::<3, 3, 6>((n, nfd), a, g, cm, qp, old, y, z, sc, sr),
        (3, 4, 12) => condense_local::<4, 4, 12>((n, nfd), a, g, cm, qp, old, y, z, sc, sr),
        _ => condense_any_degree((n, nfd), a, g, cm, qp, old, y, z, sc, sr),
    }
    .map_err(|_| singular())?;
    Ok(())
}

/// The scalar weight field `wf` (basis `wb`) at quadrature point `q` of `ct` in cell `c`: from
/// the tabulated basis values when `wf` has the basis of the tables, else by evaluation.
#[inline]
pub(crate) fn weight_at<const D: usize, B: CellBasis<D>>(
    wb: &B,
    wf: &DgField,
    c: usize,
    ct: &CellTables<D>,
    q: usize,
) -> f64 {
    let phi = ct.phi_at(q);
    // a Lagrange field with as many nodes as the tables' basis has that basis
    if wf.components == 1 && wf.nodes_per_cell == phi.len() {
        phi.iter().zip(wf.cell(c)).map(|(a, b)| a * b).sum()
    } else {
        let mut v = [0.0];
        wf.eval_reference(wb, c, ct.rule.points[q], &mut v);
        v[0]
    }
}

/// Static condensation of one local system (`n = dim P_k`, `f` facet dofs):
/// `K = [[A, g], [gᵀ, 0]]` (`a`: `A`, `n × n` SPD; `g`: the constraint column), `C` (`c`,
/// `(n + 1) × f` row-major, last row the constraint row), right sides `[q; old]` (`q`:
/// `n × dim`); writes `Y = K⁻¹ C` (`y`), `z = K⁻¹ [q; old]` (`z`), `sc −= Cᵀ Y` and
/// `sr = −Cᵀ z`. By the Schur complement `S = gᵀ A⁻¹ g` of the constraint, so the constraint
/// row of every solve holds to round-off (docs/method.md#conservation).
///
/// Work arrays hold `CAP ≥ n` entries; `N, F > 0` fix `(n, f)` at compile time (k = 1:
/// loops unrolled), `N = F = 0` reads them from the arguments: the same code for every degree.
///
/// # Errors
/// A pivot of `A` or `S` below the relative tolerance [`UNISOLVENCE_TOL`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn condense_local<const CAP: usize, const N: usize, const F: usize>(
    (n, f): (usize, usize),
    a: &[f64],
    g: &[f64],
    c: &[f64],
    q: &[f64],
    old: &[f64],
    y: &mut [f64],
    z: &mut [f64],
    sc: &mut [f64],
    sr: &mut [f64],
) -> Result<(), ()> {
    let (n, f) = if N == 0 { (n, f) } else { (N, F) };
    assert!(n <= CAP, "local system larger than the work arrays");
    let dim = old.len();
    // A = L Lᵀ
    let mut l = [[0.0f64; CAP]; CAP];
    let scale = (0..n).map(|i| a[i * n + i].abs()).fold(0.0, f64::max);
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > UNISOLVENCE_TOL * scale) {
            return Err(());
        }
        let d = d.sqrt();
        l[j][j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / d;
        }
    }
    let solve = |b: &mut [f64; CAP]| {
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= l[i][k] * b[k];
            }
            b[i] = s / l[i][i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..n {
                s -= l[k][i] * b[k];
            }
            b[i] = s / l[i][i];
        }
    };
    // W = A⁻¹ g, S = gᵀ W
    let mut w = [0.0f64; CAP];
    w[..n].copy_from_slice(&g[..n]);
    solve(&mut w);
    let schur: f64 = (0..n).map(|i| g[i] * w[i]).sum();
    if !(schur > UNISOLVENCE_TOL * schur.abs()) {
        return Err(());
    }
    // K⁻¹ [r; t] = [A⁻¹r − W y; y], y = (gᵀ A⁻¹ r − t) / S
    let saddle = |r: &mut [f64; CAP], t: f64| -> f64 {
        solve(r);
        let mut v = -t;
        for i in 0..n {
            v += g[i] * r[i];
        }
        let yv = v / schur;
        for i in 0..n {
            r[i] -= w[i] * yv;
        }
        yv
    };
    for col in 0..f {
        let mut r = [0.0f64; CAP];
        for i in 0..n {
            r[i] = c[i * f + col];
        }
        let yv = saddle(&mut r, c[n * f + col]);
        for i in 0..n {
            y[i * f + col] = r[i];
        }
        y[n * f + col] = yv;
    }
    for comp in 0..dim {
        let mut r = [0.0f64; CAP];
        for i in 0..n {
            r[i] = q[i * dim + comp];
        }
        let yv = saddle(&mut r, old[comp]);
        for i in 0..n {
            z[i * dim + comp] = r[i];
        }
        z[n * dim + comp] = yv;
    }
    // B − Cᵀ Y and −Cᵀ z
    for r in 0..f {
        for col in 0..f {
            let mut v = 0.0;
            for i in 0..=n {
                v += c[i * f + r] * y[i * f + col];
            }
            sc[r * f + col] -= v;
        }
        for comp in 0..dim {
            let mut v = 0.0;
            for i in 0..=n {
                v += c[i * f + r] * z[i * dim + comp];
            }
            sr[r * dim + comp] = -v;
        }
    }
    Ok(())
}

/// [`condense_local`] at run-time sizes, kept out of line so that the k = 1 cell kernel stays
/// small (inlined into it, this copy made the density projection's assembly ≈ 10 % slower).
/// Its work arrays hold [`LagrangeTriangle::MAX_BASIS`] entries (10: `P_k` triangles up to
/// k = 3, the P2 tetrahedron) or, for larger systems, [`LagrangeTetrahedron::MAX_BASIS`] (20:
/// the P3 tetrahedron).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn condense_any_degree(
    sizes: (usize, usize),
    a: &[f64],
    g: &[f64],
    c: &[f64],
    q: &[f64],
    old: &[f64],
    y: &mut [f64],
    z: &mut [f64],
    sc: &mut [f64],
    sr: &mut [f64],
) -> Result<(), ()> {
    const SMALL: usize = LagrangeTriangle::MAX_BASIS;
    const LARGE: usize = LagrangeTetrahedron::MAX_BASIS;
    if sizes.0 <= SMALL {
        condense_local::<SMALL, 0, 0>(sizes, a, g, c, q, old, y, z, sc, sr)
    } else {
        condense_local::<LARGE, 0, 0>(sizes, a, g, c, q, old, y, z, sc, sr)
    }
}

/// `a · b` of two `D`-vectors, summed in coordinate order (in 2D `a₀b₀ + a₁b₁`).
#[inline(always)]
pub(crate) fn dot_d<const D: usize>(a: [f64; D], b: [f64; D]) -> f64 {
    let mut s = a[0] * b[0];
    for i in 1..D {
        s += a[i] * b[i];
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::LagrangeInterval;
    use crate::mesh::{rectangle, Diagonal};
    use crate::particles::seed;

    /// Condenses cell `c` (advection `a`, `Δt = 0.1`, `∫ψ* = 0.7`) and asserts a symmetric
    /// condensed matrix and the conservation row `G·ψ + Δt H ψ̄ = ∫ψ*` of the back
    /// substitution for an arbitrary facet vector; then that the cell without particles is an
    /// [`ProjectionError::EmptyCell`].
    fn assert_conservation_row<const D: usize, C: LagrangeCell<D>>(
        tables: &KernelTables<D, C>,
        mesh: &Mesh<D, C>,
        view: &ParticleView<D>,
        c: usize,
        a: [f64; D],
        k: usize,
    ) {
        let (dt, old) = (0.1, [0.7]);
        let (ct, ft) = (tables.cell, tables.facet);
        let (n, m, nq) = (tables.basis.dim(), ft.num_facet_basis, ft.num_points());
        let nfd = C::NUM_FACETS * m;
        let (geo, facets) = (mesh.cell_geometry(c), mesh.facet_geometry(c));
        let mut fixed = vec![f64::NAN; n * n + n * nfd + nfd * nfd];
        fixed_terms(tables, geo, facets, (1e-6, 0.5), &mut fixed);
        let mut unit = vec![0.0; n];
        for q in 0..ct.num_points() {
            for i in 0..n {
                unit[i] += ct.weight(q, geo) * ct.phi_at(q)[i];
            }
        }
        let mut flux = vec![0.0; C::NUM_FACETS * nq];
        for (j, fg) in facets.as_ref().iter().enumerate() {
            for q in 0..nq {
                flux[j * nq + q] = dot_d(a, fg.normal);
            }
        }
        let mut cell = CellData {
            mesh,
            index: c,
            particles: view,
            fixed: &fixed,
            unit_weights: &unit,
            flux: &flux,
            old_integrals: &old,
        };
        let params = KernelParameters {
            dt,
            cell_weight: None,
        };
        let mut sc = vec![f64::NAN; nfd * nfd];
        let mut sr = vec![f64::NAN; nfd];
        let mut y = vec![f64::NAN; (n + 1) * nfd];
        let mut z = vec![f64::NAN; n + 1];
        let out = CondensedCell {
            matrix: &mut sc,
            rhs: &mut sr,
            y: &mut y,
            z: &mut z,
        };
        let mut scratch = Scratch::default();
        condensed_cell(tables, &cell, &params, &mut scratch, out).expect("kernel");
        let scale = sc.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for r in 0..nfd {
            for s in 0..nfd {
                let d = (sc[r * nfd + s] - sc[s * nfd + r]).abs();
                assert!(d <= 1e-12 * scale, "k {k}: asymmetry {d:e}");
            }
        }
        let facet: Vec<f64> = (0..nfd).map(|r| (0.37 * r as f64).sin()).collect();
        let mut row = 0.0;
        for i in 0..n {
            let mut v = z[i];
            for col in 0..nfd {
                v -= y[i * nfd + col] * facet[col];
            }
            row += unit[i] * v;
        }
        for (j, fg) in facets.as_ref().iter().enumerate() {
            for q in 0..nq {
                let fphi = ft.facet_phi(q);
                for r in 0..m {
                    row += dt * ft.weight(q, fg) * flux[j * nq + q] * fphi[r] * facet[j * m + r];
                }
            }
        }
        assert!((row - old[0]).abs() <= 1e-12, "k {k}: {row} vs {}", old[0]);
        // the same cell without particles
        let offsets: Vec<u32> = view.offsets.iter().map(|_| 0).collect();
        let empty = ParticleView {
            offsets: &offsets,
            ..*view
        };
        cell.particles = &empty;
        let out = CondensedCell {
            matrix: &mut sc,
            rhs: &mut sr,
            y: &mut y,
            z: &mut z,
        };
        assert!(matches!(
            condensed_cell(tables, &cell, &params, &mut scratch, out),
            Err(ProjectionError::EmptyCell { cell }) if cell == c
        ));
    }

    /// The kernel on its own, on one cell of a small mesh and k = 1, 2, 3: the condensed matrix
    /// is symmetric, and for any facet vector `ψ̄` the back substitution `[ψ; λ] = z − Y ψ̄`
    /// satisfies the cell's conservation row `G·ψ + Δt H ψ̄ = ∫ψ*` to round-off
    /// (docs/method.md#conservation); a cell without particles is an error.
    #[test]
    fn condensed_cell_keeps_the_conservation_row() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [2, 2],
            Diagonal::Right,
            [false; 2],
        )
        .expect("mesh");
        let mut particles = seed::random_per_cell(&mesh, 12, 3);
        let id = particles.add_property(1);
        let (x, _, psi) = particles.split_property_mut(id);
        for (p, v) in psi.iter_mut().enumerate() {
            *v = 1.0 + x[p][0] - 0.5 * x[p][1] * x[p][1];
        }
        let view = ParticleView {
            x: &particles.x,
            offsets: particles.offsets(),
            order: particles.order(),
            values: particles.property(id),
            dim: 1,
        };
        let c = 3;
        for k in 1..=3 {
            let basis = LagrangeTriangle::new(k);
            let ct = CellTables::new(&basis, 3 * k);
            let ft = FacetTables::new(&basis, LagrangeInterval { degree: k }, 3 * k + 1);
            let tables = KernelTables {
                basis: &basis,
                cell: &ct,
                facet: &ft,
            };
            assert_conservation_row(&tables, &mesh, &view, c, [1.0, 0.5], k);
        }
    }

    /// The 3D twin of [`condensed_cell_keeps_the_conservation_row`] on one tetrahedron of a
    /// periodic box, k = 1, 2, 3 (k = 1: the compile-time-size path; k = 3: 20 basis
    /// functions, the large work arrays): symmetric condensed matrix, and the conservation row
    /// `G·ψ + Δt H ψ̄ = ∫ψ*` for an arbitrary facet vector, and the empty-cell error.
    #[test]
    fn condensed_cell_keeps_the_conservation_row_on_tetrahedra() {
        use crate::fem::LagrangeTetrahedron;
        use crate::mesh::{cuboid, Tetrahedron};
        let mesh = cuboid([[0.0; 3], [1.0, 0.8, 1.2]], [2, 2, 2], [true; 3]).expect("mesh");
        let mut particles = seed::random_per_cell(&mesh, 40, 5);
        let id = particles.add_property(1);
        let (x, _, psi) = particles.split_property_mut(id);
        for (p, v) in psi.iter_mut().enumerate() {
            *v = 1.0 + x[p][0] - 0.5 * x[p][1] * x[p][2];
        }
        let view = ParticleView {
            x: &particles.x,
            offsets: particles.offsets(),
            order: particles.order(),
            values: particles.property(id),
            dim: 1,
        };
        let c = 5;
        for k in 1..=3 {
            let basis = LagrangeTetrahedron::new(k);
            let ct = CellTables::new(&basis, 3 * k);
            let ft =
                FacetTables::<3>::new_tetrahedron(&basis, &LagrangeTriangle::new(k), 3 * k + 1);
            let tables: KernelTables<3, Tetrahedron> = KernelTables {
                basis: &basis,
                cell: &ct,
                facet: &ft,
            };
            assert_conservation_row(&tables, &mesh, &view, c, [1.0, 0.5, -0.25], k);
        }
    }

    /// The k = 1 condensation at compile-time sizes (triangles: `(3, 6)`, tetrahedra:
    /// `(4, 12)`) is the run-time-size one, bit for bit.
    #[test]
    fn linear_condensation_equals_runtime_size_condensation() {
        fn check<const N: usize, const F: usize>() {
            let (n, f) = (N, F);
            // an SPD A (diagonally dominant), a constraint column, C, right sides for dim = 2
            let a: Vec<f64> = (0..n * n)
                .map(|e| {
                    let (i, j) = (e / n, e % n);
                    if i == j {
                        4.0 + i as f64
                    } else {
                        0.3 / (1.0 + (i + j) as f64)
                    }
                })
                .collect();
            let g: Vec<f64> = (0..n).map(|i| 0.1 + 0.05 * i as f64).collect();
            let c: Vec<f64> = (0..(n + 1) * f).map(|e| (0.71 * e as f64).cos()).collect();
            let q: Vec<f64> = (0..2 * n).map(|e| (1.3 * e as f64).sin()).collect();
            let old = [0.2, -0.4];
            let run = |fast: bool| {
                let (mut y, mut z) = (vec![0.0; (n + 1) * f], vec![0.0; (n + 1) * 2]);
                let (mut sc, mut sr) = (vec![1.0; f * f], vec![0.0; f * 2]);
                if fast {
                    condense_local::<N, N, F>(
                        (n, f),
                        &a,
                        &g,
                        &c,
                        &q,
                        &old,
                        &mut y,
                        &mut z,
                        &mut sc,
                        &mut sr,
                    )
                } else {
                    condense_any_degree(
                        (n, f),
                        &a,
                        &g,
                        &c,
                        &q,
                        &old,
                        &mut y,
                        &mut z,
                        &mut sc,
                        &mut sr,
                    )
                }
                .expect("nonsingular");
                [y, z, sc, sr].map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            assert_eq!(run(true), run(false));
        }
        check::<3, 6>();
        check::<4, 12>();
    }
}
