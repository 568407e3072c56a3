//! Locating particles: a uniform-grid cell locator for global searches, and straight-path
//! tracking across facet planes with periodic, closed (reflecting) and open boundaries
//! (docs/method.md#tracking-through-the-mesh, method.md#particle-boundaries).

use crate::mesh::{barycentric, Mesh, ReferenceCell, Triangle};

/// What happens to a particle path that reaches a (non-periodic) boundary side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParticleBoundary {
    /// Specular reflection of the remaining displacement.
    Closed,
    /// The particle leaves the domain and is removed.
    Open,
}

/// A particle that could not be located.
#[derive(Debug, Clone, thiserror::Error)]
#[error("particle {particle} at ({x:.6e}, {y:.6e}) could not be located in the mesh")]
pub struct LocateError {
    /// Particle index.
    pub particle: usize,
    /// Position x.
    pub x: f64,
    /// Position y.
    pub y: f64,
}

/// Uniform grid over the domain; each bin lists the cells whose bounding box overlaps it.
#[derive(Clone, Debug)]
pub struct CellLocator {
    origin: [f64; 2],
    inv_h: [f64; 2],
    bins: [usize; 2],
    offsets: Vec<u32>,
    cells: Vec<u32>,
}

/// Barycentric tolerance for "inside a cell".
const INSIDE_TOL: f64 = 1e-12;

impl CellLocator {
    /// Builds the grid with about one cell per bin.
    pub fn new(mesh: &Mesh) -> Self {
        let [lo, hi] = mesh.domain;
        let nc = mesh.num_cells().max(1) as f64;
        let aspect = (hi[0] - lo[0]) / (hi[1] - lo[1]);
        let by = ((nc / aspect).sqrt().ceil() as usize).max(1);
        let bx = ((nc / by as f64).ceil() as usize).max(1);
        let bins = [bx, by];
        let inv_h = [bx as f64 / (hi[0] - lo[0]), by as f64 / (hi[1] - lo[1])];
        let bin_of = |x: f64, a: usize| -> usize {
            (((x - lo[a]) * inv_h[a]).floor().max(0.0) as usize).min(bins[a] - 1)
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); bx * by];
        for (c, cell) in mesh.cells.iter().enumerate() {
            let mut blo = [f64::INFINITY; 2];
            let mut bhi = [f64::NEG_INFINITY; 2];
            for &v in cell {
                let p = mesh.vertices[v as usize];
                for a in 0..2 {
                    blo[a] = blo[a].min(p[a]);
                    bhi[a] = bhi[a].max(p[a]);
                }
            }
            let eps = 1e-9 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
            for j in bin_of(blo[1] - eps, 1)..=bin_of(bhi[1] + eps, 1) {
                for i in bin_of(blo[0] - eps, 0)..=bin_of(bhi[0] + eps, 0) {
                    lists[j * bx + i].push(c as u32);
                }
            }
        }
        let mut offsets = vec![0u32];
        let mut cells = Vec::new();
        for l in lists {
            cells.extend(l);
            offsets.push(cells.len() as u32);
        }
        CellLocator {
            origin: lo,
            inv_h,
            bins,
            offsets,
            cells,
        }
    }

    /// A cell containing `x` (within a small tolerance), or `None` outside the mesh.
    pub fn find(&self, mesh: &Mesh, x: [f64; 2]) -> Option<usize> {
        let mut b = [0usize; 2];
        for a in 0..2 {
            let f = ((x[a] - self.origin[a]) * self.inv_h[a]).floor();
            if f < -1.0 || f > self.bins[a] as f64 {
                return None;
            }
            b[a] = (f.max(0.0) as usize).min(self.bins[a] - 1);
        }
        let bin = b[1] * self.bins[0] + b[0];
        let mut best = None;
        let mut best_min = f64::NEG_INFINITY;
        for &c in &self.cells[self.offsets[bin] as usize..self.offsets[bin + 1] as usize] {
            let l = barycentric(mesh.cell_geometry(c as usize).to_reference(x));
            let m = l[0].min(l[1]).min(l[2]);
            if m >= 0.0 {
                return Some(c as usize);
            }
            if m > best_min {
                best_min = m;
                best = Some(c as usize);
            }
        }
        if best_min >= -INSIDE_TOL {
            best
        } else {
            None
        }
    }
}

/// Straight-path particle tracking through the mesh.
#[derive(Clone, Debug)]
pub struct Tracker {
    /// Global-search fallback.
    pub locator: CellLocator,
    /// Behaviour at the boundary facets of each facet tag (index into `Mesh::facet_tags`;
    /// tags beyond the list and untagged facets are closed).
    pub boundaries: Vec<ParticleBoundary>,
}

/// Result of tracking one path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrackResult {
    /// The end point and its host cell.
    Inside {
        /// Host cell.
        cell: usize,
        /// End position.
        x: [f64; 2],
    },
    /// The path left through an open boundary.
    Escaped,
    /// Tracking failed (the end point is outside the mesh).
    Lost,
}

impl Tracker {
    /// A tracker with the given boundary behaviour per facet tag (index into
    /// `Mesh::facet_tags`; for a structured mesh the order left, right, bottom, top).
    pub fn new(mesh: &Mesh, boundaries: &[ParticleBoundary]) -> Self {
        Tracker {
            locator: CellLocator::new(mesh),
            boundaries: boundaries.to_vec(),
        }
    }

    /// Moves a point from `x` (in the closure of `cell`) along the straight displacement `d`,
    /// crossing facets: interior facets change the host cell, periodic facets also translate
    /// the point, closed walls reflect the remaining displacement and open walls end the path.
    pub fn track(
        &self,
        mesh: &Mesh,
        mut cell: usize,
        mut x: [f64; 2],
        mut d: [f64; 2],
    ) -> TrackResult {
        const MAX_CROSSINGS: usize = 10_000;
        for _ in 0..MAX_CROSSINGS {
            if d[0] == 0.0 && d[1] == 0.0 {
                return TrackResult::Inside { cell, x };
            }
            // fraction t of the remaining displacement at which each facet plane is reached
            let cv = mesh.cells[cell];
            let fg = mesh.facet_geometry(cell);
            // the earliest facet reached before the end of the move, compared as fractions
            // h/rate without dividing (rate > 0): most moves end in their cell, where no
            // division is needed at all
            let (mut h_exit, mut rate_exit) = (1.0, 1.0);
            let mut j_exit = usize::MAX;
            for j in 0..Triangle::NUM_FACETS {
                let n = fg[j].normal;
                let rate = d[0] * n[0] + d[1] * n[1];
                if rate <= 0.0 {
                    continue;
                }
                // a point of facet j: its first vertex
                let p = mesh.vertices[cv[Triangle::facet_vertex(j, 0)] as usize];
                let h = (n[0] * (p[0] - x[0]) + n[1] * (p[1] - x[1])).max(0.0);
                if h * rate_exit < h_exit * rate {
                    h_exit = h;
                    rate_exit = rate;
                    j_exit = j;
                }
            }
            if j_exit == usize::MAX {
                let x_end = [x[0] + d[0], x[1] + d[1]];
                return TrackResult::Inside { cell, x: x_end };
            }
            let t_exit = (h_exit / rate_exit).min(1.0);
            x = [x[0] + t_exit * d[0], x[1] + t_exit * d[1]];
            d = [(1.0 - t_exit) * d[0], (1.0 - t_exit) * d[1]];
            match mesh.neighbour(cell, j_exit) {
                Some((next, shift)) => {
                    cell = next;
                    x = [x[0] + shift[0], x[1] + shift[1]];
                }
                None => {
                    let f = mesh.cell_facets[cell][j_exit] as usize;
                    let bc = mesh.facets[f]
                        .tag
                        .and_then(|t| self.boundaries.get(t as usize).copied())
                        .unwrap_or(ParticleBoundary::Closed);
                    match bc {
                        ParticleBoundary::Open => return TrackResult::Escaped,
                        ParticleBoundary::Closed => {
                            let n = fg[j_exit].normal;
                            let dn = d[0] * n[0] + d[1] * n[1];
                            d = [d[0] - 2.0 * dn * n[0], d[1] - 2.0 * dn * n[1]];
                        }
                    }
                }
            }
        }
        // pathological ping-pong: fall back to a global search at the straight end point
        let x_end = [x[0] + d[0], x[1] + d[1]];
        self.relocate(mesh, x_end)
    }

    /// Global search for `x`, wrapping periodic coordinates into the domain first.
    pub fn relocate(&self, mesh: &Mesh, mut x: [f64; 2]) -> TrackResult {
        for a in 0..2 {
            if mesh.periodic[a] {
                let lo = mesh.domain[0][a];
                let len = mesh.domain[1][a] - lo;
                x[a] = lo + (x[a] - lo).rem_euclid(len);
            }
        }
        match self.locator.find(mesh, x) {
            Some(cell) => TrackResult::Inside { cell, x },
            None => TrackResult::Lost,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{rectangle, Diagonal};

    #[test]
    fn locator_finds_every_centroid() {
        let mesh = rectangle(
            [[0.0, 0.0], [2.0, 1.0]],
            [7, 5],
            Diagonal::Crossed,
            [false; 2],
        )
        .unwrap();
        let loc = CellLocator::new(&mesh);
        for c in 0..mesh.num_cells() {
            let x = mesh.cell_geometry(c).to_physical([1.0 / 3.0, 1.0 / 3.0]);
            assert_eq!(loc.find(&mesh, x), Some(c));
        }
        assert_eq!(loc.find(&mesh, [2.5, 0.5]), None);
    }

    #[test]
    fn closed_wall_reflection_unit_test() {
        // docs/method.md#particle-boundaries: particle at (0.975, 0.475), u = (1, 0), dt = 0.05, closed right wall
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [10, 10],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let tr = Tracker::new(&mesh, &[ParticleBoundary::Closed; 4]);
        let x0 = [0.975, 0.475];
        let c0 = tr.locator.find(&mesh, x0).unwrap();
        match tr.track(&mesh, c0, x0, [0.05, 0.0]) {
            TrackResult::Inside { x, cell } => {
                assert!((x[0] - 0.975).abs() < 1e-14 && (x[1] - 0.475).abs() < 1e-14);
                let l = barycentric(mesh.cell_geometry(cell).to_reference(x));
                assert!(l.iter().all(|v| *v > -1e-12));
            }
            r => panic!("unexpected {r:?}"),
        }
    }

    #[test]
    fn open_wall_removes() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [10, 10],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let mut b = [ParticleBoundary::Closed; 4];
        b[1] = ParticleBoundary::Open;
        let tr = Tracker::new(&mesh, &b);
        let x0 = [0.96, 0.5];
        let c0 = tr.locator.find(&mesh, x0).unwrap();
        assert_eq!(tr.track(&mesh, c0, x0, [0.05, 0.05]), TrackResult::Escaped);
    }
}
