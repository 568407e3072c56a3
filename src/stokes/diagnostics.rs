//! Diagnostics of a Stokes solution (docs/method.md#divergence-free-velocity, method.md#stokes-boundary-conditions, method.md#diagnostics): the properties that make the
//! velocity fit for particle advection, and errors against exact solutions.
//!
//! * `‖∇·u_h‖_{L²(Ω)}` — zero to round-off because `∇·u_h|_K ∈ P_{k−1}` is tested by all of `Q_h`;
//! * `max_F |[[u_h·n]]|` over interior (and periodic) facets, pointwise — zero because the normal
//!   jump, a `P_k` polynomial on `F`, is tested by all of `DGT P_k`;
//! * `max_{F ⊂ ∂Ω} |u_h·n − ū_h·n|` (boundary normal leak), same argument on the boundary;
//! * `L²` errors of `u_h` and of `p_h` (pressures compared after subtracting their means).
//!
//! Facet quantities are sampled at Gauss points of a rule of degree `2k + 2` and at the two facet
//! end points, where a broken pressure pin (method.md#stokes-boundary-conditions) would show first.

use super::spaces::facet_velocity_at;
use crate::fem::{
    CellQuadrature, CellTables, DgField, IntervalRule, LagrangeCell, LagrangeInterval,
    LagrangeTriangle, TraceSpace,
};
use crate::mesh::{Mesh, Triangle, NO_CELL};
use rayon::prelude::*;

/// Largest values of a facet quantity at facet quadrature points and at facet end points.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FacetMaximum {
    /// Largest value at the Gauss points.
    pub quadrature: f64,
    /// Largest value at the facet end points (the vertices of a triangle facet).
    pub endpoints: f64,
}

impl FacetMaximum {
    /// The larger of the two.
    pub fn max(&self) -> f64 {
        self.quadrature.max(self.endpoints)
    }
    fn merge(self, o: FacetMaximum) -> FacetMaximum {
        FacetMaximum {
            quadrature: self.quadrature.max(o.quadrature),
            endpoints: self.endpoints.max(o.endpoints),
        }
    }
}

/// `a · b` summed in coordinate order.
#[inline]
fn dot<const D: usize>(a: [f64; D], b: [f64; D]) -> f64 {
    let mut s = a[0] * b[0];
    for i in 1..D {
        s += a[i] * b[i];
    }
    s
}

/// Calls `f(weight, ∇·u_h)` at every point of a degree-2k rule of cell `c`.
fn divergence_at_points<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    tables: &CellTables<D>,
    velocity: &DgField,
    c: usize,
    mut f: impl FnMut(f64, f64),
) {
    let n = tables.num_basis;
    let g = mesh.cell_geometry(c);
    let v = velocity.cell(c);
    for q in 0..tables.num_points() {
        let mut div = 0.0;
        for i in 0..n {
            let grad = g.push_gradient(tables.dphi[q * n + i]);
            let mut s = grad[0] * v[D * i];
            for a in 1..D {
                s += grad[a] * v[D * i + a];
            }
            div += s;
        }
        f(tables.weight(q, g), div);
    }
}

fn divergence_tables<const D: usize, C: LagrangeCell<D>>(velocity: &DgField) -> CellTables<D> {
    assert_eq!(velocity.components, D);
    CellTables::new(&C::lagrange(velocity.degree), 2 * velocity.degree)
}

/// `‖∇·u_h‖_{L²(Ω)}` of a `D`-component DG field (exact quadrature).
pub fn divergence_l2<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    velocity: &DgField,
) -> f64 {
    let tables = divergence_tables::<D, C>(velocity);
    crate::fem::cell_sum(mesh.num_cells(), |c| {
        let mut s = 0.0;
        divergence_at_points(mesh, &tables, velocity, c, |w, d| s += w * d * d);
        s
    })
    .sqrt()
}

/// `max_K max_x |∇·u_h|` over the points of a degree-2k rule (pointwise divergence monitor).
pub fn divergence_max<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    velocity: &DgField,
) -> f64 {
    let tables = divergence_tables::<D, C>(velocity);
    (0..mesh.num_cells())
        .into_par_iter()
        .map(|c| {
            let mut m: f64 = 0.0;
            divergence_at_points(mesh, &tables, velocity, c, |_, d| m = m.max(d.abs()));
            m
        })
        .reduce(|| 0.0, f64::max)
}

/// Sample points of a facet in its `D − 1` parameters (two slots; the second unused on
/// edges): Gauss points of degree `2k + 2`, then the end points (vertices); and how many are
/// Gauss points.
fn facet_parameters<const D: usize>(k: usize) -> (Vec<[f64; 2]>, usize) {
    if D == 2 {
        let mut t: Vec<[f64; 2]> = IntervalRule::new(2 * k + 2)
            .points
            .iter()
            .map(|&t| [t, 0.0])
            .collect();
        let nq = t.len();
        t.extend([[0.0, 0.0], [1.0, 0.0]]);
        (t, nq)
    } else {
        let mut t = <Triangle as CellQuadrature<2>>::rule(2 * k + 2).points;
        let nq = t.len();
        t.extend([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        (t, nq)
    }
}

/// The point of parameters `t` on the facet with canonical vertices `v` (in 2D `a + t(b − a)`).
fn point_on<const D: usize>(v: &[[f64; D]], t: [f64; 2]) -> [f64; D] {
    std::array::from_fn(|d| {
        let mut x = v[0][d] + t[0] * (v[1][d] - v[0][d]);
        if D == 3 {
            x += t[1] * (v[2][d] - v[0][d]);
        }
        x
    })
}

/// The canonical vertex coordinates of facet `f`.
fn facet_vertices<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    f: usize,
) -> Vec<[f64; D]> {
    mesh.facets[f]
        .vertices
        .iter()
        .map(|&v| mesh.vertices[v as usize])
        .collect()
}

/// `max |[[u_h·n]]|` over interior facets, periodic pairs included, evaluating each side's own
/// polynomial at the same points (pointwise H(div) conformity, method.md#divergence-free-velocity).
pub fn normal_jump_max<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    velocity: &DgField,
) -> FacetMaximum {
    assert_eq!(velocity.components, D);
    let basis = C::lagrange(velocity.degree);
    let (ts, nq) = facet_parameters::<D>(velocity.degree);
    (0..mesh.facets.len())
        .into_par_iter()
        .filter_map(|f| {
            let facet = &mesh.facets[f];
            let c0 = facet.cells[0] as usize;
            let (c1, shift) = if facet.cells[1] != NO_CELL {
                (facet.cells[1] as usize, [0.0; D])
            } else {
                let p = facet.partner? as usize;
                if p < f {
                    return None; // each periodic pair once
                }
                let a = mesh.vertices[facet.vertices[0] as usize];
                let b = mesh.vertices[mesh.facets[p].vertices[0] as usize];
                (
                    mesh.facets[p].cells[0] as usize,
                    std::array::from_fn(|d| b[d] - a[d]),
                )
            };
            let nrm = mesh.facet_geometry(c0)[facet.local[0] as usize].normal;
            let v = facet_vertices(mesh, f);
            let mut out = FacetMaximum::default();
            for (s, &t) in ts.iter().enumerate() {
                let x = point_on(&v, t);
                let (mut u0, mut u1) = ([0.0; D], [0.0; D]);
                velocity.eval(mesh, &basis, c0, x, &mut u0);
                velocity.eval(
                    mesh,
                    &basis,
                    c1,
                    std::array::from_fn(|d| x[d] + shift[d]),
                    &mut u1,
                );
                let jump = dot(std::array::from_fn(|d| u0[d] - u1[d]), nrm).abs();
                if s < nq {
                    out.quadrature = out.quadrature.max(jump);
                } else {
                    out.endpoints = out.endpoints.max(jump);
                }
            }
            Some(out)
        })
        .reduce(FacetMaximum::default, FacetMaximum::merge)
}

/// `max |u_h·n − ū_h·n|` over exterior (non-periodic) boundary facets.
pub fn boundary_normal_leak<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    velocity: &DgField,
    facet_velocity: &[f64],
    space: &TraceSpace,
) -> FacetMaximum {
    assert_eq!(velocity.components, D);
    let basis = C::lagrange(velocity.degree);
    let (ts, nq) = facet_parameters::<D>(velocity.degree);
    let (edge, triangle) = (
        LagrangeInterval {
            degree: space.degree,
        },
        LagrangeTriangle::new(space.degree),
    );
    (0..mesh.facets.len())
        .into_par_iter()
        .filter(|&f| mesh.is_exterior(f))
        .map(|f| {
            let facet = &mesh.facets[f];
            let c = facet.cells[0] as usize;
            let j = facet.local[0] as usize;
            let nrm = mesh.facet_geometry(c)[j].normal;
            let v = facet_vertices(mesh, f);
            let mut out = FacetMaximum::default();
            let mut phib = [0.0; 10];
            let m = space.nodes_per_facet();
            for (s, &t) in ts.iter().enumerate() {
                let mut u = [0.0; D];
                velocity.eval(mesh, &basis, c, point_on(&v, t), &mut u);
                if D == 2 {
                    edge.eval_into(t[0], &mut phib);
                } else {
                    triangle.eval_into(t, &mut phib);
                }
                let ub = facet_velocity_at::<D>(space, facet_velocity, c, j, &phib[..m]);
                let leak = dot(std::array::from_fn(|d| u[d] - ub[d]), nrm).abs();
                if s < nq {
                    out.quadrature = out.quadrature.max(leak);
                } else {
                    out.endpoints = out.endpoints.max(leak);
                }
            }
            out
        })
        .reduce(FacetMaximum::default, FacetMaximum::merge)
}

/// `‖u_h − u‖_{L²(Ω)}` against an exact velocity (rule of degree `2k + 6`).
pub fn velocity_l2_error<const D: usize, C: LagrangeCell<D>, F>(
    mesh: &Mesh<D, C>,
    velocity: &DgField,
    exact: F,
) -> f64
where
    F: Fn([f64; D]) -> [f64; D] + Sync,
{
    let basis = C::lagrange(velocity.degree);
    let tables = CellTables::new(&basis, 2 * velocity.degree + 6);
    velocity.l2_error(mesh, &tables, |x, out| out.copy_from_slice(&exact(x)))
}

/// `‖(p_h − p̄_h^Ω) − (p − p̄^Ω)‖_{L²(Ω)}`: the pressure error after subtracting the mean of
/// each (the pressure is defined up to a constant when the gauge is pinned, method.md#stokes-boundary-conditions).
pub fn pressure_l2_error<const D: usize, C: LagrangeCell<D>, F>(
    mesh: &Mesh<D, C>,
    pressure: &DgField,
    exact: F,
) -> f64
where
    F: Fn([f64; D]) -> f64 + Sync,
{
    let basis = C::lagrange(pressure.degree);
    let tables = CellTables::new(&basis, 2 * pressure.degree + 8);
    let area = mesh.measure();
    let mean_h = pressure.integral(mesh, &tables)[0] / area;
    let mean_exact = crate::fem::cell_sum(mesh.num_cells(), |c| {
        let g = mesh.cell_geometry(c);
        (0..tables.num_points())
            .map(|q| tables.weight(q, g) * exact(g.to_physical(tables.rule.points[q])))
            .sum::<f64>()
    }) / area;
    pressure.l2_error(mesh, &tables, |x, out| {
        out[0] = exact(x) - mean_exact + mean_h;
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{rectangle, Diagonal};

    #[test]
    fn diagnostics_detect_what_they_should() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [3, 3],
            Diagonal::Crossed,
            [true, false],
        )
        .unwrap();
        let basis = LagrangeTriangle::new(2);
        // u = (y², x²): divergence-free, in the space, and u·n = y² matches across the
        // periodic (vertical) facets although u_y does not: zero divergence and jumps
        let u = |x: [f64; 2], o: &mut [f64]| {
            o[0] = x[1] * x[1];
            o[1] = x[0] * x[0];
        };
        let f = DgField::interpolate(&mesh, &basis, 2, u);
        assert!(divergence_l2(&mesh, &f) < 1e-14);
        assert!(normal_jump_max(&mesh, &f).max() < 1e-14);
        // u = (x, 0): divergence 1 → ‖∇·u‖ = 1; not periodic → jump at the periodic facets
        let g = DgField::interpolate(&mesh, &basis, 2, |x, o| {
            o[0] = x[0];
            o[1] = 0.0;
        });
        assert!((divergence_l2(&mesh, &g) - 1.0).abs() < 1e-13);
        let jump = normal_jump_max(&mesh, &g);
        assert!((jump.quadrature - 1.0).abs() < 1e-13 && (jump.endpoints - 1.0).abs() < 1e-13);
        // pressure error ignores constants
        let pb = LagrangeTriangle::new(1);
        let p = DgField::interpolate(&mesh, &pb, 1, |x, o| o[0] = x[0] + 5.0);
        assert!(pressure_l2_error(&mesh, &p, |x| x[0]) < 1e-14);
    }
}
