//! Lagrange `P_k` on the reference tetrahedron `(0,0,0), (1,0,0), (0,1,0), (0,0,1)`
//! (docs/design.md#dimension-generic-core): the cell basis of the 3D method, as
//! [`LagrangeTriangle`](super::LagrangeTriangle) is of the 2D one.
//!
//! Nodes, in basis order: the four vertices; then `k − 1` equispaced nodes on each edge, edges
//! in the order `(0,1), (1,2), (2,0), (0,3), (1,3), (2,3)`, from the first vertex to the second;
//! then the face nodes (`P_3`: the centroid of each face), faces in the facet order of
//! [`ReferenceCell::facet_vertices`] (face `j` opposite vertex `j`). `P_1`–`P_3` have no
//! interior node.

use super::basis::{nodal_coefficients, CellBasis};
use crate::mesh::{ReferenceCell, Tetrahedron};

/// `dim P_k` on a tetrahedron, `(k+1)(k+2)(k+3)/6`.
pub const fn dim_pk_tetrahedron(k: usize) -> usize {
    (k + 1) * (k + 2) * (k + 3) / 6
}

/// The tetrahedron's edges, in node order.
pub const TETRAHEDRON_EDGES: [[usize; 2]; 6] = [[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]];

/// Lagrange `P_k` basis on the reference tetrahedron (`k ≤ 3`), stored as monomial
/// coefficients.
#[derive(Clone, Debug)]
pub struct LagrangeTetrahedron {
    /// Polynomial degree `k`.
    pub degree: usize,
    /// Reference nodes, in basis order.
    pub nodes: Vec<[f64; 3]>,
    /// Monomial exponents `(a, b, c)` of `x^a y^b z^c`.
    exponents: Vec<[usize; 3]>,
    /// `coeffs[i * n + m]`: coefficient of monomial `m` in basis function `i`.
    coeffs: Vec<f64>,
}

impl LagrangeTetrahedron {
    /// Largest number of basis functions of a supported degree (`P_3`: 20).
    pub const MAX_BASIS: usize = dim_pk_tetrahedron(3);

    /// The basis of degree `k` (`k ≤ 3`; 0 gives the constant).
    pub fn new(k: usize) -> Self {
        assert!(k <= 3, "P_k supported for k ≤ 3");
        let n = dim_pk_tetrahedron(k);
        let v = Tetrahedron::vertices();
        let lerp = |a: [f64; 3], b: [f64; 3], t: f64| -> [f64; 3] {
            std::array::from_fn(|d| a[d] + t * (b[d] - a[d]))
        };
        let mut nodes: Vec<[f64; 3]> = if k == 0 { vec![[0.25; 3]] } else { v.to_vec() };
        if k >= 2 {
            for [a, b] in TETRAHEDRON_EDGES {
                for r in 1..k {
                    nodes.push(lerp(v[a], v[b], r as f64 / k as f64));
                }
            }
        }
        if k == 3 {
            for j in 0..Tetrahedron::NUM_FACETS {
                let f = Tetrahedron::facet_vertices(j).map(|i| v[i]);
                nodes.push(std::array::from_fn(|d| (f[0][d] + f[1][d] + f[2][d]) / 3.0));
            }
        }
        assert_eq!(nodes.len(), n);
        let mut exponents = Vec::with_capacity(n);
        for total in 0..=k {
            for c in 0..=total {
                for b in 0..=total - c {
                    exponents.push([total - b - c, b, c]);
                }
            }
        }
        let coeffs = nodal_coefficients(n, |i, m| {
            let e = exponents[m];
            (0..3)
                .map(|d| nodes[i][d].powi(e[d] as i32))
                .product::<f64>()
        });
        LagrangeTetrahedron {
            degree: k,
            nodes,
            exponents,
            coeffs,
        }
    }

    /// Number of basis functions.
    #[inline]
    pub fn dim(&self) -> usize {
        self.nodes.len()
    }

    fn powers(&self, xi: [f64; 3]) -> [[f64; 4]; 3] {
        let mut p = [[1.0; 4]; 3];
        for d in 0..3 {
            for e in 1..=self.degree {
                p[d][e] = p[d][e - 1] * xi[d];
            }
        }
        p
    }
}

impl CellBasis<3> for LagrangeTetrahedron {
    type Cell = Tetrahedron;
    const MAX_BASIS: usize = LagrangeTetrahedron::MAX_BASIS;
    type Values = [f64; LagrangeTetrahedron::MAX_BASIS];
    type Vectors = [[f64; 3]; LagrangeTetrahedron::MAX_BASIS];
    type Matrix = [f64; LagrangeTetrahedron::MAX_BASIS * LagrangeTetrahedron::MAX_BASIS];
    fn degree(&self) -> usize {
        self.degree
    }
    fn dim(&self) -> usize {
        LagrangeTetrahedron::dim(self)
    }
    fn nodes(&self) -> &[[f64; 3]] {
        &self.nodes
    }
    fn eval_into(&self, xi: [f64; 3], out: &mut [f64]) {
        let n = self.dim();
        let p = self.powers(xi);
        let mut mono = [0.0; Self::MAX_BASIS];
        for (m, e) in self.exponents.iter().enumerate() {
            mono[m] = p[0][e[0]] * p[1][e[1]] * p[2][e[2]];
        }
        for i in 0..n {
            let c = &self.coeffs[i * n..(i + 1) * n];
            out[i] = c.iter().zip(&mono[..n]).map(|(a, b)| a * b).sum();
        }
    }
    fn grad_into(&self, xi: [f64; 3], out: &mut [[f64; 3]]) {
        let n = self.dim();
        let p = self.powers(xi);
        let mut d_mono = [[0.0; 3]; Self::MAX_BASIS];
        for (m, e) in self.exponents.iter().enumerate() {
            for d in 0..3 {
                if e[d] > 0 {
                    let mut v = e[d] as f64;
                    for k in 0..3 {
                        v *= if k == d { p[k][e[k] - 1] } else { p[k][e[k]] };
                    }
                    d_mono[m][d] = v;
                }
            }
        }
        for i in 0..n {
            let c = &self.coeffs[i * n..(i + 1) * n];
            out[i] =
                std::array::from_fn(|d| c.iter().zip(&d_mono[..n]).map(|(a, g)| a * g[d]).sum());
        }
    }
}

impl super::LagrangeCell<3> for Tetrahedron {
    type Basis = LagrangeTetrahedron;
    fn lagrange(k: usize) -> LagrangeTetrahedron {
        LagrangeTetrahedron::new(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::CellTables;

    #[test]
    fn nodal_basis_reproduces_polynomials() {
        for k in 0..=3 {
            let b = LagrangeTetrahedron::new(k);
            let n = b.dim();
            assert_eq!(n, dim_pk_tetrahedron(k));
            let mut phi = vec![0.0; n];
            let mut grad = vec![[0.0; 3]; n];
            // Kronecker property at the nodes
            for (i, x) in b.nodes.iter().enumerate() {
                b.eval_into(*x, &mut phi);
                for (j, v) in phi.iter().enumerate() {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((v - want).abs() < 1e-12, "k {k}: φ_{j}(x_{i}) = {v}");
                }
            }
            // the interpolant of a degree-k polynomial is exact, with its gradient
            let f = |x: [f64; 3]| {
                let mut s = 0.3;
                if k >= 1 {
                    s += 1.2 * x[0] - 0.7 * x[1] + 0.4 * x[2];
                }
                if k >= 2 {
                    s += 0.9 * x[0] * x[2] - 0.5 * x[1] * x[1];
                }
                if k >= 3 {
                    s += 0.8 * x[0] * x[1] * x[2] + 0.2 * x[2].powi(3);
                }
                s
            };
            let values: Vec<f64> = b.nodes.iter().map(|x| f(*x)).collect();
            for x in [[0.1, 0.2, 0.3], [0.6, 0.1, 0.05], [0.0, 0.0, 0.9]] {
                b.eval_into(x, &mut phi);
                b.grad_into(x, &mut grad);
                let u: f64 = phi.iter().zip(&values).map(|(p, v)| p * v).sum();
                assert!((u - f(x)).abs() < 1e-12, "k {k} at {x:?}");
                for d in 0..3 {
                    let h = 1e-6;
                    let mut xp = x;
                    xp[d] += h;
                    let mut xm = x;
                    xm[d] -= h;
                    let fd = (f(xp) - f(xm)) / (2.0 * h);
                    let g: f64 = grad.iter().zip(&values).map(|(g, v)| g[d] * v).sum();
                    assert!((g - fd).abs() < 1e-7, "k {k} ∂_{d} at {x:?}: {g} vs {fd}");
                }
            }
        }
    }

    #[test]
    fn tables_on_the_tetrahedron_integrate_the_basis() {
        // ∫ φ_i = |T|/4 = 1/24 for each P_1 function (their sum is |T| = 1/6)
        let b = LagrangeTetrahedron::new(1);
        let t = CellTables::new(&b, 2);
        let mut integrals = [0.0; 4];
        for q in 0..t.num_points() {
            for (i, s) in integrals.iter_mut().enumerate() {
                *s += t.rule.weights[q] * t.phi_at(q)[i];
            }
        }
        for s in integrals {
            assert!((s - 1.0 / 24.0).abs() < 1e-15, "{s}");
        }
    }
}
