//! Rayleigh–Taylor diagnostics of a two-phase density field (docs/method.md#diagnostics): the
//! bubble front and spike tip of the mean-density contour (the `bubble_y`, `spike_y` columns of
//! `diagnostics.csv`) and the amplitude of a cos mode of the interface (the linear growth rate of
//! `app::growth`, docs/validation.md#linear-growth-rate). Functions of the mesh, the basis and
//! `ρ_h`: the time step (`flow::two_phase`) knows nothing of the case it runs.

use super::config::CaseConfig;
use crate::fem::{CellTables, DgField, LagrangeTriangle};
use crate::mesh::Mesh;
use rayon::prelude::*;

/// `[ρ_light, ρ_heavy]` of a two-phase case (its `[fluid]` table, present once validated).
pub fn densities(config: &CaseConfig) -> [f64; 2] {
    let fluid = config.fluid.as_ref().expect("validated");
    [fluid.rho_light, fluid.rho_heavy]
}

/// Highest and lowest `y` of the mean-density contour of `ρ_h` (`rho`, a nodal DG field whose
/// first three nodes are the vertices; `densities` = `[ρ_light, ρ_heavy]`): the bubble front and
/// the spike tip (`bubble_y`, `spike_y`). The contour is taken on the continuous
/// piecewise-linear field of the vertex averages of `ρ_h` (a DG field can jump across the
/// contour between cells).
pub fn interface_extent(mesh: &Mesh, rho: &DgField, densities: [f64; 2]) -> (f64, f64) {
    let level = 0.5 * (densities[0] + densities[1]);
    let nv = mesh.num_vertex_indices();
    let mut sum = vec![0.0; nv];
    let mut count = vec![0u32; nv];
    for (c, cell) in mesh.cells.iter().enumerate() {
        let v = rho.cell(c);
        for (a, &vert) in cell.iter().enumerate() {
            let vi = mesh.vertex_index(vert as usize);
            sum[vi] += v[a];
            count[vi] += 1;
        }
    }
    let avg: Vec<f64> = sum.iter().zip(&count).map(|(s, n)| s / *n as f64).collect();
    (0..mesh.num_cells())
        .into_par_iter()
        .map(|c| {
            let cell = mesh.cells[c];
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for e in 0..3 {
                let (va, vb) = (cell[e] as usize, cell[(e + 1) % 3] as usize);
                let ra = avg[mesh.vertex_index(va)] - level;
                let rb = avg[mesh.vertex_index(vb)] - level;
                if (ra <= 0.0 && rb > 0.0) || (ra > 0.0 && rb <= 0.0) {
                    let t = ra / (ra - rb);
                    let (ya, yb) = (mesh.vertices[va][1], mesh.vertices[vb][1]);
                    let y = ya + t * (yb - ya);
                    lo = lo.min(y);
                    hi = hi.max(y);
                }
            }
            (hi, lo)
        })
        .reduce(
            || (f64::NEG_INFINITY, f64::INFINITY),
            |a, b| (a.0.max(b.0), a.1.min(b.1)),
        )
}

/// Amplitude of the `cos(2πx/λ)` mode of the interface height, from the density field `rho`
/// (basis `basis`; `densities` = `[ρ_light, ρ_heavy]`): for a sharp interface
/// `y = y0 + η cos(2πx/λ) + …` with the heavy fluid above,
/// `∫_Ω ρ cos(2πx/λ) = −(ρ_heavy − ρ_light) η L_x / 2` (λ dividing the width `L_x`), so
/// `η = −2 ∫ρ_h cos(2πx/λ) / ((ρ_heavy − ρ_light) L_x)`. Integrates the whole field, so
/// particle noise averages out (used for the linear growth rate,
/// docs/validation.md#linear-growth-rate).
pub fn interface_mode(
    mesh: &Mesh,
    basis: &LagrangeTriangle,
    rho: &DgField,
    densities: [f64; 2],
    wavelength: f64,
) -> f64 {
    let tables = CellTables::new(basis, basis.degree + 8);
    let n = basis.dim();
    let k = 2.0 * std::f64::consts::PI / wavelength;
    let integral: f64 = (0..mesh.num_cells())
        .into_par_iter()
        .map(|c| {
            let g = mesh.cell_geometry(c);
            let v = rho.cell(c);
            let mut s = 0.0;
            for q in 0..tables.num_points() {
                let x = g.to_physical(tables.rule.points[q]);
                let phi = tables.phi_at(q);
                let r: f64 = (0..n).map(|i| phi[i] * v[i]).sum();
                s += tables.weight(q, g) * r * (k * x[0]).cos();
            }
            s
        })
        .sum();
    let width = mesh.domain[1][0] - mesh.domain[0][0];
    let [rl, rh] = densities;
    -2.0 * integral / ((rh - rl) * width)
}
