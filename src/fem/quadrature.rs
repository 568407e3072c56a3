//! Gauss quadrature on the unit interval and on reference cells: a [`CellRule<D>`] comes from
//! the cell's [`CellQuadrature`] implementation (the reference triangle (0,0),(1,0),(0,1)
//! today; a tetrahedron rule is added as another implementation). The facets of a cell of
//! dimension `D` have a [`FacetRule<D>`] (edges: the interval rule; triangle facets: the
//! triangle rule scaled to weights summing to 1).
//!
//! Triangle rules are collapsed (Duffy) tensor Gauss–Legendre rules: exact for every polynomial
//! of total degree `≤ degree`, for any degree.

use crate::mesh::{ReferenceCell, Triangle};

/// Gauss–Legendre rule with `n` points on `[0, 1]` (weights sum to 1); exact to degree `2n − 1`.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    assert!(n >= 1);
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        // Newton on P_n from the Chebyshev-like initial guess
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 1 { z } else { p1 };
            let pm = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pm) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = 0.5 * (1.0 - z);
        w[i] = 1.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// Quadrature on `[0, 1]`.
#[derive(Clone, Debug)]
pub struct IntervalRule {
    /// Points in `[0, 1]`.
    pub points: Vec<f64>,
    /// Weights (sum 1).
    pub weights: Vec<f64>,
}

impl IntervalRule {
    /// Rule exact for polynomials of degree `≤ degree`.
    pub fn new(degree: usize) -> Self {
        let (points, weights) = gauss_legendre(degree / 2 + 1);
        IntervalRule { points, weights }
    }
}

/// Quadrature on a reference cell of dimension `D` (weights sum to the reference measure,
/// `1/D!` on a simplex).
#[derive(Clone, Debug)]
pub struct CellRule<const D: usize> {
    /// Reference points.
    pub points: Vec<[f64; D]>,
    /// Weights (sum: the reference cell's measure, 1/2 on the triangle).
    pub weights: Vec<f64>,
    /// Degree of exactness.
    pub degree: usize,
}

/// Quadrature on the reference triangle (weights sum to 1/2).
pub type TriangleRule = CellRule<2>;

/// A reference cell with quadrature rules of any degree of exactness.
pub trait CellQuadrature<const D: usize>: ReferenceCell<D> {
    /// A rule exact for polynomials of total degree `≤ degree`.
    fn rule(degree: usize) -> CellRule<D>;
}

impl CellQuadrature<2> for Triangle {
    fn rule(degree: usize) -> CellRule<2> {
        // x = u, y = (1-u) v, dx dy = (1-u) du dv: degree+1 in u, degree in v.
        let (pu, wu) = gauss_legendre((degree + 3) / 2);
        let (pv, wv) = gauss_legendre((degree + 2) / 2);
        let mut points = Vec::with_capacity(pu.len() * pv.len());
        let mut weights = Vec::with_capacity(pu.len() * pv.len());
        for (u, a) in pu.iter().zip(&wu) {
            for (v, b) in pv.iter().zip(&wv) {
                points.push([*u, (1.0 - u) * v]);
                weights.push(a * b * (1.0 - u));
            }
        }
        CellRule {
            points,
            weights,
            degree,
        }
    }
}

impl CellQuadrature<3> for crate::mesh::Tetrahedron {
    fn rule(degree: usize) -> CellRule<3> {
        // x = u, y = (1-u) v, z = (1-u)(1-v) w, dx dy dz = (1-u)² (1-v) du dv dw:
        // degree+2 in u, degree+1 in v, degree in w.
        let (pu, wu) = gauss_legendre((degree + 4) / 2);
        let (pv, wv) = gauss_legendre((degree + 3) / 2);
        let (pw, ww) = gauss_legendre((degree + 2) / 2);
        let n = pu.len() * pv.len() * pw.len();
        let mut points = Vec::with_capacity(n);
        let mut weights = Vec::with_capacity(n);
        for (u, a) in pu.iter().zip(&wu) {
            for (v, b) in pv.iter().zip(&wv) {
                for (w, c) in pw.iter().zip(&ww) {
                    points.push([*u, (1.0 - u) * v, (1.0 - u) * (1.0 - v) * w]);
                    weights.push(a * b * c * (1.0 - u) * (1.0 - u) * (1.0 - v));
                }
            }
        }
        CellRule {
            points,
            weights,
            degree,
        }
    }
}

impl<const D: usize> CellRule<D> {
    /// The rule of cell type `C` exact for polynomials of total degree `≤ degree`.
    pub fn on<C: CellQuadrature<D>>(degree: usize) -> Self {
        C::rule(degree)
    }
}

impl CellRule<2> {
    /// The triangle rule exact for polynomials of total degree `≤ degree`.
    pub fn new(degree: usize) -> Self {
        Triangle::rule(degree)
    }
}

/// Quadrature on the facets of a cell of dimension `D`, in the facet's `D − 1` parameters
/// (docs/method.md#quadrature): on an edge of a triangle (`D = 2`) the parameter `t ∈ [0, 1]`
/// of [`IntervalRule`], on a triangle facet of a tetrahedron (`D = 3`) the coordinates `(s, t)`
/// on the reference triangle. The weights sum to 1, so the physical weight of point `q` on a
/// facet `F` is `w_q |F|`.
#[derive(Clone, Debug)]
pub struct FacetRule<const D: usize> {
    /// Facet parameters, `D − 1` per point: those of point `q` are
    /// `parameters[q * (D − 1)..(q + 1) * (D − 1)]`.
    pub parameters: Vec<f64>,
    /// Weights (sum 1).
    pub weights: Vec<f64>,
    /// Degree of exactness.
    pub degree: usize,
}

impl<const D: usize> FacetRule<D> {
    /// Number of points.
    #[inline]
    pub fn num_points(&self) -> usize {
        self.weights.len()
    }
    /// The `D − 1` facet parameters of point `q`.
    #[inline]
    pub fn parameters_of(&self, q: usize) -> &[f64] {
        &self.parameters[q * (D - 1)..(q + 1) * (D - 1)]
    }
}

impl FacetRule<2> {
    /// The Gauss rule on the edges of triangles exact to degree `degree`: the points and
    /// weights of [`IntervalRule::new`].
    pub fn new(degree: usize) -> Self {
        let IntervalRule { points, weights } = IntervalRule::new(degree);
        FacetRule {
            parameters: points,
            weights,
            degree,
        }
    }
    /// The parameter `t_q ∈ [0, 1]` of point `q` along the edge.
    #[inline]
    pub fn point(&self, q: usize) -> f64 {
        self.parameters[q]
    }
}

impl FacetRule<3> {
    /// The rule on the triangle facets of tetrahedra exact to total degree `degree`: the
    /// reference triangle's rule ([`CellQuadrature<2>`] for [`Triangle`]) with its weights
    /// doubled to sum 1 (exact in floating point).
    pub fn new(degree: usize) -> Self {
        let CellRule {
            points, weights, ..
        } = Triangle::rule(degree);
        FacetRule {
            parameters: points.iter().flatten().copied().collect(),
            weights: weights.iter().map(|w| 2.0 * w).collect(),
            degree,
        }
    }
    /// The coordinates `(s, t)` on the reference triangle of point `q`.
    #[inline]
    pub fn point(&self, q: usize) -> [f64; 2] {
        [self.parameters[2 * q], self.parameters[2 * q + 1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn factorial(n: usize) -> f64 {
        (1..=n).map(|i| i as f64).product()
    }

    #[test]
    fn interval_exact_per_degree() {
        for degree in 0..=20 {
            let r = IntervalRule::new(degree);
            for p in 0..=degree {
                let q: f64 = r
                    .points
                    .iter()
                    .zip(&r.weights)
                    .map(|(x, w)| w * x.powi(p as i32))
                    .sum();
                assert!(
                    (q - 1.0 / (p + 1) as f64).abs() < 1e-14,
                    "deg {degree} p {p}"
                );
            }
        }
    }

    #[test]
    fn triangle_exact_per_degree() {
        // ∫_T x^a y^b = a! b! / (a+b+2)!
        for degree in 0..=14 {
            let r = TriangleRule::new(degree);
            for a in 0..=degree {
                for b in 0..=(degree - a) {
                    let q: f64 = r
                        .points
                        .iter()
                        .zip(&r.weights)
                        .map(|(x, w)| w * x[0].powi(a as i32) * x[1].powi(b as i32))
                        .sum();
                    let exact = factorial(a) * factorial(b) / factorial(a + b + 2);
                    assert!((q - exact).abs() < 1e-15, "deg {degree} x^{a} y^{b}");
                }
            }
        }
    }

    #[test]
    fn tetrahedron_exact_per_degree() {
        // ∫_T x^a y^b z^c = a! b! c! / (a+b+c+3)!
        for degree in 0..=10 {
            let r = CellRule::on::<crate::mesh::Tetrahedron>(degree);
            let total: f64 = r.weights.iter().sum();
            assert!((total - 1.0 / 6.0).abs() < 1e-15);
            for a in 0..=degree {
                for b in 0..=(degree - a) {
                    for c in 0..=(degree - a - b) {
                        let q: f64 = r
                            .points
                            .iter()
                            .zip(&r.weights)
                            .map(|(x, w)| {
                                w * x[0].powi(a as i32) * x[1].powi(b as i32) * x[2].powi(c as i32)
                            })
                            .sum();
                        let exact =
                            factorial(a) * factorial(b) * factorial(c) / factorial(a + b + c + 3);
                        assert!((q - exact).abs() < 1e-15, "deg {degree} x^{a} y^{b} z^{c}");
                    }
                }
            }
            // every point lies in the tetrahedron
            assert!(r
                .points
                .iter()
                .all(|x| x.iter().all(|v| *v >= 0.0) && x.iter().sum::<f64>() <= 1.0));
        }
        // and it can fail: degree 3 misses x^5
        let r = CellRule::on::<crate::mesh::Tetrahedron>(3);
        let q: f64 = r
            .points
            .iter()
            .zip(&r.weights)
            .map(|(x, w)| w * x[0].powi(5))
            .sum();
        assert!((q - factorial(5) / factorial(8)).abs() > 1e-8);
    }

    #[test]
    fn triangle_rule_is_not_exact_beyond_degree() {
        // the test above can fail: a rule of degree d misses some monomial of degree d+2
        let r = TriangleRule::new(3);
        let a = 5;
        let q: f64 = r
            .points
            .iter()
            .zip(&r.weights)
            .map(|(x, w)| w * x[0].powi(a))
            .sum();
        let exact = factorial(5) / factorial(7);
        assert!((q - exact).abs() > 1e-8);
    }

    #[test]
    fn edge_facet_rule_is_the_interval_rule() {
        for degree in [1, 4, 7, 10] {
            let (f, i) = (FacetRule::<2>::new(degree), IntervalRule::new(degree));
            assert_eq!(f.num_points(), i.points.len());
            for q in 0..f.num_points() {
                assert_eq!(f.point(q).to_bits(), i.points[q].to_bits());
                assert_eq!(f.parameters_of(q), &[i.points[q]]);
                assert_eq!(f.weights[q].to_bits(), i.weights[q].to_bits());
            }
        }
    }

    #[test]
    fn triangle_facet_rule_exact_per_degree() {
        // weights sum 1: Σ_q w_q s^a t^b = 2 a! b! / (a+b+2)!
        for degree in 0..=14 {
            let r = FacetRule::<3>::new(degree);
            let total: f64 = r.weights.iter().sum();
            assert!((total - 1.0).abs() < 1e-15, "deg {degree}: {total}");
            for a in 0..=degree {
                for b in 0..=(degree - a) {
                    let q: f64 = (0..r.num_points())
                        .map(|q| {
                            let [s, t] = r.point(q);
                            r.weights[q] * s.powi(a as i32) * t.powi(b as i32)
                        })
                        .sum();
                    let exact = 2.0 * factorial(a) * factorial(b) / factorial(a + b + 2);
                    assert!((q - exact).abs() < 2e-15, "deg {degree} s^{a} t^{b}");
                }
            }
            // every point lies in the reference triangle
            assert!((0..r.num_points()).all(|q| {
                let [s, t] = r.point(q);
                s >= 0.0 && t >= 0.0 && s + t <= 1.0 && r.parameters_of(q) == [s, t]
            }));
        }
        // and it can fail: degree 3 misses s^5
        let r = FacetRule::<3>::new(3);
        let q: f64 = (0..r.num_points())
            .map(|q| r.weights[q] * r.point(q)[0].powi(5))
            .sum();
        assert!((q - 2.0 * factorial(5) / factorial(7)).abs() > 1e-8);
    }
}
