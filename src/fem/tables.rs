//! Basis tabulations at quadrature points, built once per (element, rule) and shared by every
//! cell kernel (docs/method.md#quadrature).

use super::{
    CellBasis, CellQuadrature, CellRule, FacetRule, LagrangeInterval, LagrangeTetrahedron,
    LagrangeTriangle,
};
use crate::mesh::reference::permutation_of_rank;
use crate::mesh::{CellGeometry, FacetGeometry, ReferenceCell};

/// Values and reference gradients of a cell basis at the points of a rule of its reference
/// cell, in dimension `D` (default: triangles).
#[derive(Clone, Debug)]
pub struct CellTables<const D: usize = 2> {
    /// The rule (reference points, weights summing to the reference cell's measure: 1/2 on the
    /// triangle).
    pub rule: CellRule<D>,
    /// Number of basis functions `n`.
    pub num_basis: usize,
    /// `phi[q * n + i] = φ_i(ξ_q)`.
    pub phi: Vec<f64>,
    /// `dphi[q * n + i] = ∇_ξ φ_i(ξ_q)`.
    pub dphi: Vec<[f64; D]>,
}

impl<const D: usize> CellTables<D> {
    /// Tabulates `basis` at the points of its cell's rule of degree `degree`.
    pub fn new<B: CellBasis<D>>(basis: &B, degree: usize) -> Self {
        let rule = B::Cell::rule(degree);
        let n = basis.dim();
        let nq = rule.points.len();
        let mut phi = vec![0.0; nq * n];
        let mut dphi = vec![[0.0; D]; nq * n];
        for (q, x) in rule.points.iter().enumerate() {
            basis.eval_into(*x, &mut phi[q * n..(q + 1) * n]);
            basis.grad_into(*x, &mut dphi[q * n..(q + 1) * n]);
        }
        CellTables {
            rule,
            num_basis: n,
            phi,
            dphi,
        }
    }
    /// Number of quadrature points.
    #[inline]
    pub fn num_points(&self) -> usize {
        self.rule.weights.len()
    }
    /// Basis values at point `q`.
    #[inline]
    pub fn phi_at(&self, q: usize) -> &[f64] {
        &self.phi[q * self.num_basis..(q + 1) * self.num_basis]
    }
    /// Physical quadrature weight `w_q |det J|` of point `q` in a cell.
    #[inline]
    pub fn weight(&self, q: usize, g: &CellGeometry<D>) -> f64 {
        self.rule.weights[q] * g.det
    }
}

/// Tabulation of a cell basis and a facet basis at the points of a facet rule mapped to each
/// local facet of the reference cell, in each orientation the facet can have seen from a cell
/// (dimension `D`, default: triangles; docs/method.md#quadrature).
///
/// Facet point `q` has the facet parameters of the rule ([`FacetRule::parameters_of`]) taken
/// in the facet's canonical vertex order ([`crate::mesh::Facet::vertices`]): in 2D the
/// parameter `t_q` along the canonical direction `A → B`, in 3D the point
/// `V_0 + s_q (V_1 − V_0) + t_q (V_2 − V_0)` of the canonical vertices `V_k`. Both cells of a
/// facet therefore see the same physical point `q` and the same facet basis values.
///
/// Storage: one slot per (local facet `j`, orientation `o = fg.orientation()`),
/// `slot = j · D! + o` (2D: `2 j + flipped`); the cell tables of every slot are flattened
/// into one array each, so an accessor is an offset computation and one slice.
#[derive(Clone, Debug)]
pub struct FacetTables<const D: usize = 2> {
    /// The facet rule (weights sum to 1: multiply by the facet measure).
    pub rule: FacetRule<D>,
    /// Number of cell basis functions `n`.
    pub num_cell_basis: usize,
    /// Number of facet basis functions `m` (`k̄ + 1` on an edge, `dim P_k̄` on a triangle).
    pub num_facet_basis: usize,
    /// `facet_phi[q * m + r] = φ̄_r(ξ̄_q)` at the facet parameters `ξ̄_q` of point `q`.
    pub facet_phi: Vec<f64>,
    /// Number of points per facet `n_q`.
    num_points: usize,
    /// `cell_phi[((slot * n_q) + q) * n + i] = φ_i(ξ_{slot, q})`.
    cell_phi: Vec<f64>,
    /// Reference gradients `∇_ξ φ_i(ξ_{slot, q})`, same layout.
    cell_dphi: Vec<[f64; D]>,
    /// Reference points `ξ_{slot, q}` at `slot * n_q + q`.
    points: Vec<[f64; D]>,
}

impl<const D: usize> FacetTables<D> {
    /// Tabulates `cell` at `rule` on every local facet in every orientation, with the facet
    /// basis values `facet_phi` (`m` per point) already computed.
    fn tabulate<B: CellBasis<D>>(
        cell: &B,
        rule: FacetRule<D>,
        num_facet_basis: usize,
        facet_phi: Vec<f64>,
    ) -> Self {
        let n = cell.dim();
        let nq = rule.num_points();
        let slots = B::Cell::NUM_FACETS * FacetGeometry::<D>::NUM_ORIENTATIONS;
        let mut cell_phi = vec![0.0; slots * nq * n];
        let mut cell_dphi = vec![[0.0; D]; slots * nq * n];
        let mut points = Vec::with_capacity(slots * nq);
        let v = B::Cell::vertices();
        for j in 0..B::Cell::NUM_FACETS {
            let local = B::Cell::facet_vertices(j);
            for o in 0..FacetGeometry::<D>::NUM_ORIENTATIONS {
                // reference coordinates of the canonical vertices V_k = local vertex π(k)
                let pi = permutation_of_rank::<D>(o);
                let corner = |k: usize| v[local[pi[k]]];
                let slot = j * FacetGeometry::<D>::NUM_ORIENTATIONS + o;
                for q in 0..nq {
                    // ξ = V_0 + Σ_i p_i (V_{i+1} − V_0), summed in this order (2D: the
                    // written-out a + t (b − a))
                    let p = rule.parameters_of(q);
                    let xi: [f64; D] = std::array::from_fn(|d| {
                        let mut x = corner(0)[d];
                        for (i, pi) in p.iter().enumerate() {
                            x += pi * (corner(i + 1)[d] - corner(0)[d]);
                        }
                        x
                    });
                    points.push(xi);
                    let at = (slot * nq + q) * n;
                    cell.eval_into(xi, &mut cell_phi[at..at + n]);
                    cell.grad_into(xi, &mut cell_dphi[at..at + n]);
                }
            }
        }
        FacetTables {
            rule,
            num_cell_basis: n,
            num_facet_basis,
            facet_phi,
            num_points: nq,
            cell_phi,
            cell_dphi,
            points,
        }
    }
    /// Number of quadrature points per facet.
    #[inline]
    pub fn num_points(&self) -> usize {
        self.num_points
    }
    /// Offset of point `q` of local facet `j` in orientation `fg.orientation()`, in points.
    #[inline(always)]
    fn point_index(&self, j: usize, fg: &FacetGeometry<D>, q: usize) -> usize {
        (j * FacetGeometry::<D>::NUM_ORIENTATIONS + fg.orientation()) * self.num_points + q
    }
    /// Cell basis values at point `q` of local facet `j` (orientation from `fg`).
    #[inline]
    pub fn cell_phi(&self, j: usize, fg: &FacetGeometry<D>, q: usize) -> &[f64] {
        let n = self.num_cell_basis;
        let at = self.point_index(j, fg, q) * n;
        &self.cell_phi[at..at + n]
    }
    /// Cell basis reference gradients at point `q` of local facet `j`.
    #[inline]
    pub fn cell_dphi(&self, j: usize, fg: &FacetGeometry<D>, q: usize) -> &[[f64; D]] {
        let n = self.num_cell_basis;
        let at = self.point_index(j, fg, q) * n;
        &self.cell_dphi[at..at + n]
    }
    /// Facet basis values at point `q`.
    #[inline]
    pub fn facet_phi(&self, q: usize) -> &[f64] {
        let m = self.num_facet_basis;
        &self.facet_phi[q * m..(q + 1) * m]
    }
    /// Reference coordinates of point `q` of local facet `j`.
    #[inline]
    pub fn reference_point(&self, j: usize, fg: &FacetGeometry<D>, q: usize) -> [f64; D] {
        self.points[self.point_index(j, fg, q)]
    }
    /// Physical weight `w_q |F|`.
    #[inline]
    pub fn weight(&self, q: usize, fg: &FacetGeometry<D>) -> f64 {
        self.rule.weights[q] * fg.length
    }
}

impl FacetTables {
    /// Tabulates the triangle basis `cell` and the edge basis `facet` at the edge rule of
    /// degree `degree` ([`FacetRule::<2>::new`], the interval rule).
    pub fn new(cell: &LagrangeTriangle, facet: LagrangeInterval, degree: usize) -> Self {
        let rule = FacetRule::<2>::new(degree);
        let m = facet.dim();
        let mut facet_phi = vec![0.0; rule.num_points() * m];
        for q in 0..rule.num_points() {
            facet.eval_into(rule.point(q), &mut facet_phi[q * m..(q + 1) * m]);
        }
        Self::tabulate(cell, rule, m, facet_phi)
    }
}

impl FacetTables<3> {
    /// Tabulates the tetrahedron basis `cell` and the triangle basis `facet` (in the facet's
    /// canonical vertex order) at the triangle facet rule of degree `degree`
    /// ([`FacetRule::<3>::new`]): 4 facets × 6 orientations.
    pub fn new_tetrahedron(
        cell: &LagrangeTetrahedron,
        facet: &LagrangeTriangle,
        degree: usize,
    ) -> Self {
        let rule = FacetRule::<3>::new(degree);
        let m = facet.dim();
        let mut facet_phi = vec![0.0; rule.num_points() * m];
        for q in 0..rule.num_points() {
            facet.eval_into(rule.point(q), &mut facet_phi[q * m..(q + 1) * m]);
        }
        Self::tabulate(cell, rule, m, facet_phi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::IntervalRule;
    use crate::mesh::{cuboid, with_permuted_cells, Tetrahedron};

    #[test]
    fn edge_tables_are_the_explicit_interval_map() {
        // the 2D values, bit for bit, from the map a + t (b − a) along A → B (from local
        // vertex (j+1)%3 to (j+2)%3, or back when flipped)
        let v = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        for k in 1..=3 {
            let basis = LagrangeTriangle::new(k);
            let edge = LagrangeInterval { degree: k };
            for degree in [2 * k, 3 * k + 1] {
                let ft = FacetTables::new(&basis, edge, degree);
                let rule = IntervalRule::new(degree);
                assert_eq!(ft.num_points(), rule.points.len());
                let n = basis.dim();
                let (mut phi, mut dphi, mut fphi) = (vec![0.0; n], vec![[0.0; 2]; n], [0.0; 4]);
                for j in 0..3 {
                    for flipped in [false, true] {
                        let fg = FacetGeometry {
                            normal: [0.6, 0.8],
                            length: 0.37,
                            flipped,
                            permutation: u8::from(flipped),
                        };
                        let (mut a, mut b) = (v[(j + 1) % 3], v[(j + 2) % 3]);
                        if flipped {
                            std::mem::swap(&mut a, &mut b);
                        }
                        for (q, &t) in rule.points.iter().enumerate() {
                            let xi = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                            basis.eval_into(xi, &mut phi);
                            basis.grad_into(xi, &mut dphi);
                            edge.eval_into(t, &mut fphi);
                            let bits =
                                |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                            assert_eq!(bits(&ft.reference_point(j, &fg, q)), bits(&xi));
                            assert_eq!(bits(ft.cell_phi(j, &fg, q)), bits(&phi));
                            assert_eq!(
                                bits(ft.cell_dphi(j, &fg, q).as_flattened()),
                                bits(dphi.as_flattened())
                            );
                            assert_eq!(bits(ft.facet_phi(q)), bits(&fphi[..k + 1]));
                            assert_eq!(ft.rule.point(q).to_bits(), t.to_bits());
                            assert_eq!(
                                ft.weight(q, &fg).to_bits(),
                                (rule.weights[q] * 0.37).to_bits()
                            );
                        }
                    }
                }
            }
        }
    }

    /// A polynomial of total degree `k` on R³ and its gradient.
    fn polynomial(k: usize, x: [f64; 3]) -> (f64, [f64; 3]) {
        let [a, b, c] = x;
        let mut f = 0.3 + 1.2 * a - 0.7 * b + 0.4 * c;
        let mut g = [1.2, -0.7, 0.4];
        if k >= 2 {
            f += 0.9 * a * c - 0.5 * b * b;
            g = [g[0] + 0.9 * c, g[1] - b, g[2] + 0.9 * a];
        }
        if k >= 3 {
            f += 0.8 * a * b * c + 0.2 * c * c * c;
            g = [
                g[0] + 0.8 * b * c,
                g[1] + 0.8 * a * c,
                g[2] + 0.8 * a * b + 0.6 * c * c,
            ];
        }
        (f, g)
    }

    #[test]
    fn triangle_facet_tables_agree_across_the_facets_of_tetrahedra() {
        for periodic in [[false; 3], [false, true, true]] {
            let base = cuboid([[0.0, -1.0, 0.5], [1.0, 1.0, 2.0]], [2, 2, 3], periodic).unwrap();
            // renumbered cells: the facets are seen in all six orientations
            let m = with_permuted_cells(&base);
            for k in 1..=3 {
                let cell = LagrangeTetrahedron::new(k);
                let facet = LagrangeTriangle::new(k);
                let ft = FacetTables::<3>::new_tetrahedron(&cell, &facet, 2 * k + 1);
                assert_eq!(ft.num_facet_basis, facet.dim());
                let n = cell.dim();
                // the physical point, the trace of the polynomial of degree k from the cell
                // basis, its gradient, and the facet interpolant of its trace at point q of
                // local facet j of cell c
                let at = |c: usize, j: usize, q: usize| {
                    let g = m.cell_geometry(c);
                    let fg = m.facet_geometry(c)[j];
                    let xi = ft.reference_point(j, &fg, q);
                    // on the local facet: λ_j = 0
                    assert!(Tetrahedron::barycentric(xi)[j].abs() < 1e-15);
                    let nodal: Vec<f64> = cell
                        .nodes
                        .iter()
                        .map(|x| polynomial(k, g.to_physical(*x)).0)
                        .collect();
                    let u: f64 = (0..n).map(|i| ft.cell_phi(j, &fg, q)[i] * nodal[i]).sum();
                    let mut du = [0.0; 3];
                    for i in 0..n {
                        let d = g.push_gradient(ft.cell_dphi(j, &fg, q)[i]);
                        for a in 0..3 {
                            du[a] += d[a] * nodal[i];
                        }
                    }
                    // facet nodes in the canonical vertex order V_0, V_1, V_2
                    let corners = m.facets[m.cell_facets[c][j] as usize]
                        .vertices
                        .map(|w| m.vertices[w as usize]);
                    let facet_nodal: Vec<f64> = facet
                        .nodes
                        .iter()
                        .map(|[s, t]| {
                            let y = std::array::from_fn(|a| {
                                corners[0][a]
                                    + s * (corners[1][a] - corners[0][a])
                                    + t * (corners[2][a] - corners[0][a])
                            });
                            polynomial(k, y).0
                        })
                        .collect();
                    let u_facet: f64 = ft
                        .facet_phi(q)
                        .iter()
                        .zip(&facet_nodal)
                        .map(|(p, v)| p * v)
                        .sum();
                    (g.to_physical(xi), u, du, u_facet)
                };
                let mut checked = 0;
                for c in 0..m.num_cells() {
                    for j in 0..4 {
                        let fg = m.facet_geometry(c)[j];
                        // Σ_q w_q |F| = |F|, the area of the canonical vertices' triangle
                        let f = m.cell_facets[c][j] as usize;
                        let [p, q, r] = m.facets[f].vertices.map(|w| m.vertices[w as usize]);
                        let (e1, e2) = (
                            [q[0] - p[0], q[1] - p[1], q[2] - p[2]],
                            [r[0] - p[0], r[1] - p[1], r[2] - p[2]],
                        );
                        let cross = [
                            e1[1] * e2[2] - e1[2] * e2[1],
                            e1[2] * e2[0] - e1[0] * e2[2],
                            e1[0] * e2[1] - e1[1] * e2[0],
                        ];
                        let area = 0.5 * cross.iter().map(|v| v * v).sum::<f64>().sqrt();
                        let total: f64 = (0..ft.num_points()).map(|q| ft.weight(q, &fg)).sum();
                        assert!((total - area).abs() < 1e-15, "{total} vs {area}");
                        for q in 0..ft.num_points() {
                            let (x, u, du, u_facet) = at(c, j, q);
                            // the cell and facet bases reproduce the polynomial there
                            let (f, grad) = polynomial(k, x);
                            assert!((u - f).abs() < 1e-12, "k {k}: {u} vs {f}");
                            assert!((u_facet - f).abs() < 1e-12, "k {k}: {u_facet} vs {f}");
                            for a in 0..3 {
                                assert!((du[a] - grad[a]).abs() < 1e-10, "k {k}: {du:?}");
                            }
                        }
                        let Some((o, shift)) = m.neighbour(c, j) else {
                            continue;
                        };
                        let facet = &m.facets[f];
                        let jo = match facet.partner {
                            Some(p) => m.facets[p as usize].local[0],
                            None if facet.cells[0] as usize == c => facet.local[1],
                            None => facet.local[0],
                        } as usize;
                        for q in 0..ft.num_points() {
                            // the same physical point from both cells
                            let (x, y) = (at(c, j, q).0, at(o, jo, q).0);
                            for a in 0..3 {
                                assert!(
                                    (x[a] + shift[a] - y[a]).abs() <= 1e-14,
                                    "cell {c} facet {j} / cell {o} facet {jo}, point {q}: \
                                     {x:?} + {shift:?} vs {y:?}"
                                );
                            }
                            checked += 1;
                        }
                    }
                }
                assert!(checked > 0);
            }
        }
    }
}
