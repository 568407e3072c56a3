//! Equispaced Lagrange bases: `P_k` on the reference triangle and on the unit interval.
//!
//! Triangle node order: the three vertices (0,0), (1,0), (0,1); then, for each local facet
//! `j = 0, 1, 2` (the edge from vertex `(j+1)%3` to `(j+2)%3`), its `k − 1` interior nodes in that
//! direction; then the interior nodes. Interval nodes are `t_r = r / k`, `r = 0..=k`.

use super::CellQuadrature;
use crate::mesh::{ReferenceCell, Triangle};

/// Largest number of basis functions of a supported triangle element (`P_3`): the bound of the
/// stack arrays in the 2D kernels, [`LagrangeTriangle::MAX_BASIS`] (a P3 tetrahedron basis
/// has its own, 20).
pub const MAX_BASIS: usize = LagrangeTriangle::MAX_BASIS;

/// A scalar basis on the reference cell [`CellBasis::Cell`] of dimension `D`: what the
/// tabulation and the kernels need of an element, whatever its cell.
pub trait CellBasis<const D: usize>: Send + Sync {
    /// The reference cell (with its quadrature rules).
    type Cell: CellQuadrature<D>;
    /// Largest number of basis functions of a supported degree (bound of stack arrays).
    const MAX_BASIS: usize;
    /// `[f64; MAX_BASIS]`: a stack buffer of one value per basis function, the size of the
    /// kernels' local arrays (`[f64; B::MAX_BASIS]` is not a type in generic code).
    type Values: Buffer<f64>;
    /// `[[f64; D]; MAX_BASIS]`: one `D`-vector per basis function (gradients, or the `D`
    /// components of a vector field's right-hand side).
    type Vectors: Buffer<[f64; D]>;
    /// `[f64; MAX_BASIS²]`: a local `n × n` matrix.
    type Matrix: Buffer<f64>;
    /// Polynomial degree.
    fn degree(&self) -> usize;
    /// Number of basis functions.
    fn dim(&self) -> usize;
    /// Reference nodes, in basis order.
    fn nodes(&self) -> &[[f64; D]];
    /// Values `φ_i(ξ)` into `out[..dim]`.
    fn eval_into(&self, xi: [f64; D], out: &mut [f64]);
    /// Reference gradients `∇_ξ φ_i(ξ)` into `out[..dim]`.
    fn grad_into(&self, xi: [f64; D], out: &mut [[f64; D]]);
}

/// A reference cell with its Lagrange `P_k` basis: what a cell kernel generic over the cell
/// type sizes its stack buffers with ([`CellBasis::Values`], [`CellBasis::Vectors`]).
pub trait LagrangeCell<const D: usize>: ReferenceCell<D> {
    /// The Lagrange basis on this cell.
    type Basis: CellBasis<D, Cell = Self> + Clone + std::fmt::Debug;
    /// `P_k` on this cell.
    fn lagrange(k: usize) -> Self::Basis;
}

impl LagrangeCell<2> for Triangle {
    type Basis = LagrangeTriangle;
    fn lagrange(k: usize) -> LagrangeTriangle {
        LagrangeTriangle::new(k)
    }
}

/// A fixed-size, zero-initialised stack buffer: the local arrays of the cell kernels, sized by
/// the basis ([`CellBasis::Values`], [`CellBasis::Vectors`], [`CellBasis::Matrix`]).
pub trait Buffer<T>: Copy + AsRef<[T]> + AsMut<[T]> {
    /// The buffer filled with zeros.
    fn zeroed() -> Self;
}

impl<const N: usize> Buffer<f64> for [f64; N] {
    #[inline(always)]
    fn zeroed() -> Self {
        [0.0; N]
    }
}

impl<const N: usize, const D: usize> Buffer<[f64; D]> for [[f64; D]; N] {
    #[inline(always)]
    fn zeroed() -> Self {
        [[0.0; D]; N]
    }
}

/// `dim P_k` on a triangle, `(k+1)(k+2)/2`.
pub const fn dim_pk(k: usize) -> usize {
    (k + 1) * (k + 2) / 2
}

/// The monomial coefficients of a nodal basis: `coeffs[i * n + m]` is the coefficient of
/// monomial `m` in basis function `i`, from the Vandermonde matrix `vandermonde(i, m)` = monomial
/// `m` at node `i` (`φ_i(x) = Σ_m V⁻¹[m, i] x^m`).
pub(super) fn nodal_coefficients(n: usize, vandermonde: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let inv = nalgebra::DMatrix::from_fn(n, n, vandermonde)
        .try_inverse()
        .expect("Vandermonde matrix of Lagrange nodes is invertible");
    let mut coeffs = vec![0.0; n * n];
    for i in 0..n {
        for m in 0..n {
            coeffs[i * n + m] = inv[(m, i)];
        }
    }
    coeffs
}

/// Lagrange `P_k` basis on the reference triangle, stored as monomial coefficients.
#[derive(Clone, Debug)]
pub struct LagrangeTriangle {
    /// Polynomial degree `k`.
    pub degree: usize,
    /// Reference nodes, in basis order.
    pub nodes: Vec<[f64; 2]>,
    /// Monomial exponents `(a, b)` of `x^a y^b`.
    exponents: Vec<(usize, usize)>,
    /// `coeffs[i * n + m]`: coefficient of monomial `m` in basis function `i`.
    coeffs: Vec<f64>,
}

impl LagrangeTriangle {
    /// Largest number of basis functions of a supported degree (`P_3`: 10).
    pub const MAX_BASIS: usize = dim_pk(3);

    /// The basis of degree `k` (1 ≤ k ≤ 3 are the supported cell degrees; 0 gives the constant).
    pub fn new(k: usize) -> Self {
        assert!(k <= 3, "P_k supported for k ≤ 3");
        let n = dim_pk(k);
        let v = Triangle::vertices();
        let mut nodes: Vec<[f64; 2]> = v.to_vec();
        if k == 0 {
            nodes = vec![[1.0 / 3.0, 1.0 / 3.0]];
        } else {
            for j in 0..Triangle::NUM_FACETS {
                let [a, b] = Triangle::facet_vertices(j).map(|i| v[i]);
                for r in 1..k {
                    let t = r as f64 / k as f64;
                    nodes.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
                }
            }
            for j in 1..k {
                for i in 1..k - j {
                    if i + j < k {
                        nodes.push([i as f64 / k as f64, j as f64 / k as f64]);
                    }
                }
            }
        }
        assert_eq!(nodes.len(), n);
        let mut exponents = Vec::with_capacity(n);
        for d in 0..=k {
            for b in 0..=d {
                exponents.push((d - b, b));
            }
        }
        let coeffs = nodal_coefficients(n, |i, m| {
            let (a, b) = exponents[m];
            nodes[i][0].powi(a as i32) * nodes[i][1].powi(b as i32)
        });
        LagrangeTriangle {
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

    fn monomials(&self, xi: [f64; 2], out: &mut [f64; Self::MAX_BASIS]) {
        let mut px = [1.0; 4];
        let mut py = [1.0; 4];
        for d in 1..=self.degree {
            px[d] = px[d - 1] * xi[0];
            py[d] = py[d - 1] * xi[1];
        }
        for (m, &(a, b)) in self.exponents.iter().enumerate() {
            out[m] = px[a] * py[b];
        }
    }

    /// Values `φ_i(ξ)` into `out[..dim]`. Allocates nothing.
    #[inline]
    pub fn eval_into(&self, xi: [f64; 2], out: &mut [f64]) {
        let n = self.dim();
        if self.degree == 1 {
            out[0] = 1.0 - xi[0] - xi[1];
            out[1] = xi[0];
            out[2] = xi[1];
            return;
        }
        let mut mono = [0.0; Self::MAX_BASIS];
        self.monomials(xi, &mut mono);
        for i in 0..n {
            let c = &self.coeffs[i * n..(i + 1) * n];
            out[i] = c.iter().zip(&mono[..n]).map(|(a, b)| a * b).sum();
        }
    }

    /// Reference gradients `∇_ξ φ_i(ξ)` into `out[..dim]`. Allocates nothing.
    pub fn grad_into(&self, xi: [f64; 2], out: &mut [[f64; 2]]) {
        let n = self.dim();
        let mut px = [1.0; 4];
        let mut py = [1.0; 4];
        for d in 1..=self.degree {
            px[d] = px[d - 1] * xi[0];
            py[d] = py[d - 1] * xi[1];
        }
        let mut dx = [0.0; Self::MAX_BASIS];
        let mut dy = [0.0; Self::MAX_BASIS];
        for (m, &(a, b)) in self.exponents.iter().enumerate() {
            dx[m] = if a > 0 {
                a as f64 * px[a - 1] * py[b]
            } else {
                0.0
            };
            dy[m] = if b > 0 {
                b as f64 * px[a] * py[b - 1]
            } else {
                0.0
            };
        }
        for i in 0..n {
            let c = &self.coeffs[i * n..(i + 1) * n];
            let gx: f64 = c.iter().zip(&dx[..n]).map(|(a, b)| a * b).sum();
            let gy: f64 = c.iter().zip(&dy[..n]).map(|(a, b)| a * b).sum();
            out[i] = [gx, gy];
        }
    }
}

impl CellBasis<2> for LagrangeTriangle {
    type Cell = Triangle;
    const MAX_BASIS: usize = LagrangeTriangle::MAX_BASIS;
    type Values = [f64; LagrangeTriangle::MAX_BASIS];
    type Vectors = [[f64; 2]; LagrangeTriangle::MAX_BASIS];
    type Matrix = [f64; LagrangeTriangle::MAX_BASIS * LagrangeTriangle::MAX_BASIS];
    #[inline]
    fn degree(&self) -> usize {
        self.degree
    }
    #[inline]
    fn dim(&self) -> usize {
        LagrangeTriangle::dim(self)
    }
    #[inline]
    fn nodes(&self) -> &[[f64; 2]] {
        &self.nodes
    }
    #[inline]
    fn eval_into(&self, xi: [f64; 2], out: &mut [f64]) {
        LagrangeTriangle::eval_into(self, xi, out)
    }
    #[inline]
    fn grad_into(&self, xi: [f64; 2], out: &mut [[f64; 2]]) {
        LagrangeTriangle::grad_into(self, xi, out)
    }
}

/// Lagrange `P_k` basis on `[0, 1]` with equispaced nodes `t_r = r/k` (`k = 0`: the constant).
#[derive(Clone, Copy, Debug)]
pub struct LagrangeInterval {
    /// Degree.
    pub degree: usize,
}

impl LagrangeInterval {
    /// Number of basis functions, `k + 1`.
    #[inline]
    pub fn dim(&self) -> usize {
        self.degree + 1
    }
    /// Values `φ_r(t)` into `out[..k+1]`.
    #[inline]
    pub fn eval_into(&self, t: f64, out: &mut [f64]) {
        let k = self.degree;
        if k == 0 {
            out[0] = 1.0;
            return;
        }
        for r in 0..=k {
            let tr = r as f64 / k as f64;
            let mut v = 1.0;
            for s in 0..=k {
                if s != r {
                    let ts = s as f64 / k as f64;
                    v *= (t - ts) / (tr - ts);
                }
            }
            out[r] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodal_and_partition_of_unity() {
        for k in 0..=3 {
            let b = LagrangeTriangle::new(k);
            let n = b.dim();
            let mut phi = [0.0; MAX_BASIS];
            for (i, x) in b.nodes.iter().enumerate() {
                b.eval_into(*x, &mut phi);
                for j in 0..n {
                    let e = if i == j { 1.0 } else { 0.0 };
                    assert!((phi[j] - e).abs() < 1e-13, "k {k} node {i} fn {j}");
                }
            }
            let mut g = [[0.0; 2]; MAX_BASIS];
            for x in [[0.1, 0.2], [0.7, 0.05], [0.3, 0.3]] {
                b.eval_into(x, &mut phi);
                b.grad_into(x, &mut g);
                let s: f64 = phi[..n].iter().sum();
                let gs = g[..n]
                    .iter()
                    .fold([0.0, 0.0], |a, v| [a[0] + v[0], a[1] + v[1]]);
                assert!((s - 1.0).abs() < 1e-13);
                assert!(gs[0].abs() < 1e-12 && gs[1].abs() < 1e-12);
            }
        }
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let b = LagrangeTriangle::new(3);
        let x = [0.21, 0.33];
        let mut g = [[0.0; 2]; MAX_BASIS];
        b.grad_into(x, &mut g);
        let (mut p, mut q) = ([0.0; MAX_BASIS], [0.0; MAX_BASIS]);
        let h = 1e-6;
        b.eval_into([x[0] + h, x[1]], &mut p);
        b.eval_into([x[0] - h, x[1]], &mut q);
        for i in 0..10 {
            assert!(((p[i] - q[i]) / (2.0 * h) - g[i][0]).abs() < 1e-7);
        }
    }

    #[test]
    fn interval_nodal() {
        for k in 0..=3 {
            let b = LagrangeInterval { degree: k };
            let mut phi = [0.0; 4];
            for r in 0..=k {
                let t = if k == 0 { 0.5 } else { r as f64 / k as f64 };
                b.eval_into(t, &mut phi);
                for s in 0..=k {
                    assert!((phi[s] - if r == s { 1.0 } else { 0.0 }).abs() < 1e-14);
                }
            }
        }
    }
}
