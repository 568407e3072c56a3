//! Rayleigh–Taylor diagnostics of a two-phase density field (docs/method.md#diagnostics): the
//! bubble front and spike tip of the mean-density contour (the `bubble_y`, `spike_y` columns of
//! `diagnostics.csv`) and the amplitude of a cos mode of the interface (the linear growth rate of
//! `app::growth`, docs/validation.md#linear-growth-rate). Functions of the mesh, the basis and
//! `ρ_h`: the time step (`flow::two_phase`) knows nothing of the case it runs.
//!
//! Every function works in 2D and 3D: the vertical is the last coordinate (y in 2D, z in 3D),
//! the horizontal extremes are taken along x, and an interface mode is a cosine along x (or y
//! in 3D).

use super::config::{
    BoxLayout, BoxTwoPhaseTables, FluidConfig, HeavySide, InitialLayout, TwoPhaseTables,
};
use crate::fem::{CellBasis, CellTables, DgField, LagrangeTriangle};
use crate::flow::two_phase::{FlowCell, TwoPhase};
use crate::mesh::{Mesh, ReferenceCell};
use rayon::prelude::*;

/// `[ρ_light, ρ_heavy]` of a two-phase case's `[fluid]` table.
pub fn densities<G>(fluid: &FluidConfig<G>) -> [f64; 2] {
    [fluid.rho_light, fluid.rho_heavy]
}

/// Extremes of the mean-density contour of `ρ_h` and of the two fluids it separates, taken on
/// the continuous piecewise-linear field of the vertex averages of `ρ_h` (a DG field can jump
/// across the contour between cells), so that each is exact for that field. "y" is the
/// vertical (the last coordinate: z in 3D), "x" the first coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContourExtremes {
    /// Highest `y` of the contour (`bubble_y`: the light fluid's front rising into heavy).
    pub bubble_y: f64,
    /// Lowest `y` of the contour (`spike_y`).
    pub spike_y: f64,
    /// Largest `x` of the heavy region `{ρ̃ ≥ ρ_mean}` (`heavy_x_max`: a heavy front moving
    /// right).
    pub heavy_x_max: f64,
    /// Smallest `x` of the light region `{ρ̃ ≤ ρ_mean}` (`light_x_min`).
    pub light_x_min: f64,
    /// Largest `y` of the heavy region (`heavy_y_max`: the height of a heavy column).
    pub heavy_y_max: f64,
}

/// The edges of a simplex cell as local vertex pairs: `(j, j + 1 mod 3)` on a triangle, all six
/// pairs on a tetrahedron.
fn cell_edges(num_vertices: usize) -> Vec<(usize, usize)> {
    if num_vertices == 3 {
        return vec![(0, 1), (1, 2), (2, 0)];
    }
    (0..num_vertices)
        .flat_map(|a| (a + 1..num_vertices).map(move |b| (a, b)))
        .collect()
}

/// [`ContourExtremes`] of `rho` (a nodal DG field whose first nodes are the cell's vertices;
/// `densities` = `[ρ_light, ρ_heavy]`, the level is their mean). Within a simplex the field is
/// linear, so the extremes of a coordinate over a region `{ρ̃ ≥ level}` are attained at a
/// vertex in the region or where an edge crosses the level. An empty set gives `±∞`.
pub fn contour_extremes<const D: usize, C: ReferenceCell<D>>(
    mesh: &Mesh<D, C>,
    rho: &DgField,
    densities: [f64; 2],
) -> ContourExtremes {
    let level = 0.5 * (densities[0] + densities[1]);
    let up = D - 1;
    // positive in the heavy fluid, whichever density is larger
    let sign = if densities[1] >= densities[0] {
        1.0
    } else {
        -1.0
    };
    let nv = mesh.num_vertex_indices();
    let mut sum = vec![0.0; nv];
    let mut count = vec![0u32; nv];
    for (c, cell) in mesh.cells.iter().enumerate() {
        let v = rho.cell(c);
        for (a, &vert) in cell.as_ref().iter().enumerate() {
            let vi = mesh.vertex_index(vert as usize);
            sum[vi] += v[a];
            count[vi] += 1;
        }
    }
    let avg: Vec<f64> = sum.iter().zip(&count).map(|(s, n)| s / *n as f64).collect();
    let none = ContourExtremes {
        bubble_y: f64::NEG_INFINITY,
        spike_y: f64::INFINITY,
        heavy_x_max: f64::NEG_INFINITY,
        light_x_min: f64::INFINITY,
        heavy_y_max: f64::NEG_INFINITY,
    };
    let edges = cell_edges(C::NUM_VERTICES);
    (0..mesh.num_cells())
        .into_par_iter()
        .map(|c| {
            let cell = mesh.cells[c];
            let cell = cell.as_ref();
            let mut e = none;
            let r = |a: usize| avg[mesh.vertex_index(cell[a] as usize)] - level;
            for &(a, b) in &edges {
                let (ra, rb) = (r(a), r(b));
                let (xa, xb) = (
                    mesh.vertices[cell[a] as usize],
                    mesh.vertices[cell[b] as usize],
                );
                if (ra <= 0.0 && rb > 0.0) || (ra > 0.0 && rb <= 0.0) {
                    let t = ra / (ra - rb);
                    let y = xa[up] + t * (xb[up] - xa[up]);
                    let x = xa[0] + t * (xb[0] - xa[0]);
                    e.spike_y = e.spike_y.min(y);
                    e.bubble_y = e.bubble_y.max(y);
                    e.heavy_x_max = e.heavy_x_max.max(x);
                    e.heavy_y_max = e.heavy_y_max.max(y);
                    e.light_x_min = e.light_x_min.min(x);
                }
            }
            for (a, &vert) in cell.iter().enumerate() {
                let xa = mesh.vertices[vert as usize];
                let s = sign * r(a);
                if s >= 0.0 {
                    e.heavy_x_max = e.heavy_x_max.max(xa[0]);
                    e.heavy_y_max = e.heavy_y_max.max(xa[up]);
                }
                if s <= 0.0 {
                    e.light_x_min = e.light_x_min.min(xa[0]);
                }
            }
            e
        })
        .reduce(
            || none,
            |a, b| ContourExtremes {
                bubble_y: a.bubble_y.max(b.bubble_y),
                spike_y: a.spike_y.min(b.spike_y),
                heavy_x_max: a.heavy_x_max.max(b.heavy_x_max),
                light_x_min: a.light_x_min.min(b.light_x_min),
                heavy_y_max: a.heavy_y_max.max(b.heavy_y_max),
            },
        )
}

/// `v_rms = (∫_Ω |u_h|² / |Ω|)^½` of a velocity field (basis `basis`, `D` components), in a
/// fixed-order sum (the logged value is the same on any number of threads).
pub fn velocity_rms<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
    mesh: &Mesh<D, C>,
    basis: &B,
    tables: &CellTables<D>,
    u: &DgField,
) -> f64 {
    let n = basis.dim();
    let [integral, volume] = crate::fem::cell_sum2(mesh.num_cells(), |c| {
        let g = mesh.cell_geometry(c);
        let v = u.cell(c);
        let mut s = 0.0;
        for q in 0..tables.num_points() {
            let phi = tables.phi_at(q);
            let mut w = [0.0; D];
            for i in 0..n {
                for (d, wd) in w.iter_mut().enumerate() {
                    *wd += phi[i] * v[D * i + d];
                }
            }
            let mut norm2 = w[0] * w[0];
            for wd in &w[1..] {
                norm2 += wd * wd;
            }
            s += tables.weight(q, g) * norm2;
        }
        [s, g.measure()]
    });
    (integral / volume).sqrt()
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
    InterfaceMode::new(mesh, basis, densities, wavelength, 0, HeavySide::Above).amplitude(mesh, rho)
}

/// The `mode_amplitude` of a run ([`interface_mode`] with its tables kept, for either side of
/// the heavy fluid: with the heavy fluid below, `η = +2 ∫ρ_h cos(2πx/λ) / ((ρ_heavy − ρ_light) L_x)`).
/// In 3D the mode is `cos(2π x_a/λ)` along a horizontal axis `a` and `L_x` becomes the
/// horizontal area `L_x L_y` (the other mode integrates to zero against it).
pub struct InterfaceMode<const D: usize = 2> {
    tables: CellTables<D>,
    nodes: usize,
    wavenumber: f64,
    axis: usize,
    /// `∓2` by the side of the heavy fluid.
    sign: f64,
    /// `(ρ_heavy − ρ_light)` times the horizontal extent of the domain.
    denominator: f64,
}

impl<const D: usize> InterfaceMode<D> {
    /// The mode `cos(2π x_axis/λ)` of the cell basis `basis` on `mesh`.
    pub fn new<C: ReferenceCell<D>, B: CellBasis<D>>(
        mesh: &Mesh<D, C>,
        basis: &B,
        densities: [f64; 2],
        wavelength: f64,
        axis: usize,
        heavy: HeavySide,
    ) -> Self {
        let extent = (0..D - 1)
            .map(|d| mesh.domain[1][d] - mesh.domain[0][d])
            .fold(1.0, |a, b| a * b);
        let [rl, rh] = densities;
        let sign = match heavy {
            HeavySide::Above => -2.0,
            HeavySide::Below => 2.0,
        };
        InterfaceMode {
            tables: CellTables::new(basis, basis.degree() + 8),
            nodes: basis.dim(),
            wavenumber: 2.0 * std::f64::consts::PI / wavelength,
            axis,
            sign,
            denominator: (rh - rl) * extent,
        }
    }

    /// The amplitude `η` of the density field `rho`.
    pub fn amplitude<C: ReferenceCell<D>>(&self, mesh: &Mesh<D, C>, rho: &DgField) -> f64 {
        let tables = &self.tables;
        let n = self.nodes;
        let k = self.wavenumber;
        let axis = self.axis;
        // a fixed-order sum: the logged amplitude is the same on any number of threads
        let integral = crate::fem::cell_sum(mesh.num_cells(), |c| {
            let g = mesh.cell_geometry(c);
            let v = rho.cell(c);
            let mut s = 0.0;
            for q in 0..tables.num_points() {
                let x = g.to_physical(tables.rule.points[q]);
                let phi = tables.phi_at(q);
                let r: f64 = (0..n).map(|i| phi[i] * v[i]).sum();
                s += tables.weight(q, g) * r * (k * x[axis]).cos();
            }
            s
        });
        self.sign * integral / self.denominator
    }
}

/// The values a two-phase run logs after each step besides the step's own report
/// (docs/design.md#output-folder: `bubble_y`, `spike_y`, then `vrms`, `heavy_x_max`,
/// `light_x_min`, `heavy_y_max`, `mode_amplitude`, and in 3D `mode_amplitude_y`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepDiagnostics {
    /// Extremes of the mean-density contour.
    pub extremes: ContourExtremes,
    /// `v_rms` of the Stokes cell velocity.
    pub vrms: f64,
    /// Amplitude of the interface mode along x (cases with an `[interface]`).
    pub mode_amplitude: Option<f64>,
    /// Amplitude of the interface mode along y (3D cases with an `[interface]`).
    pub mode_amplitude_y: Option<f64>,
}

/// What [`StepDiagnostics`] needs of a case, built once per run.
pub struct RunDiagnostics<const D: usize = 2> {
    /// `[ρ_light, ρ_heavy]`.
    pub densities: [f64; 2],
    tables: CellTables<D>,
    modes: Vec<InterfaceMode<D>>,
}

impl RunDiagnostics<2> {
    /// The diagnostics of a two-phase case `tables` on the simulation's mesh and basis.
    pub fn new(tables: TwoPhaseTables<'_>, sim: &TwoPhase) -> Self {
        let modes = match tables.layout {
            InitialLayout::Interface(it) => vec![(it.wavelength, it.heavy)],
            InitialLayout::HeavyBoxes(_) => vec![],
        };
        RunDiagnostics::with_modes(densities(tables.fluid), &modes, sim)
    }
}

impl RunDiagnostics<3> {
    /// The diagnostics of a 3D two-phase case `tables`: the modes along x and y.
    pub fn new_3d<C: FlowCell<3>>(tables: BoxTwoPhaseTables<'_>, sim: &TwoPhase<3, C>) -> Self {
        let modes = match tables.layout {
            BoxLayout::Interface(it) => {
                vec![(it.wavelength[0], it.heavy), (it.wavelength[1], it.heavy)]
            }
            BoxLayout::HeavyBoxes(_) => vec![],
        };
        RunDiagnostics::with_modes(densities(tables.fluid), &modes, sim)
    }
}

impl<const D: usize> RunDiagnostics<D> {
    /// The diagnostics with the interface modes `(wavelength, heavy side)` along x, y, ….
    pub fn with_modes<C: FlowCell<D>>(
        densities: [f64; 2],
        modes: &[(f64, HeavySide)],
        sim: &TwoPhase<D, C>,
    ) -> Self {
        let modes = modes
            .iter()
            .enumerate()
            .map(|(axis, &(wavelength, heavy))| {
                InterfaceMode::new(&sim.mesh, &sim.basis, densities, wavelength, axis, heavy)
            })
            .collect();
        RunDiagnostics {
            densities,
            tables: CellTables::new(&sim.basis, 2 * sim.basis.degree()),
            modes,
        }
    }

    /// The diagnostics of the current state of `sim`.
    pub fn evaluate<C: FlowCell<D>>(&self, sim: &TwoPhase<D, C>) -> StepDiagnostics {
        let s = &sim.state;
        let mode = |a: usize| self.modes.get(a).map(|m| m.amplitude(&sim.mesh, &s.rho));
        StepDiagnostics {
            extremes: contour_extremes(&sim.mesh, &s.rho, self.densities),
            vrms: velocity_rms(&sim.mesh, &sim.basis, &self.tables, &s.velocity),
            mode_amplitude: mode(0),
            mode_amplitude_y: mode(1),
        }
    }
}
