//! Locating particles: a uniform-grid cell locator for global searches, and straight-path
//! tracking across facet planes with periodic, closed (reflecting) and open boundaries
//! (docs/method.md#tracking-through-the-mesh, method.md#particle-boundaries).

use crate::mesh::{Mesh, ReferenceCell};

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
#[error(
    "particle {particle} at ({}) could not be located in the mesh",
    format_point(position)
)]
pub struct LocateError {
    /// Particle index.
    pub particle: usize,
    /// The position that lies outside the mesh (one entry per coordinate).
    pub position: Vec<f64>,
}

fn format_point(x: &[f64]) -> String {
    let parts: Vec<String> = x.iter().map(|v| format!("{v:.6e}")).collect();
    parts.join(", ")
}

/// Uniform grid over the domain of a `D`-dimensional mesh; each bin lists the cells whose
/// bounding box overlaps it.
#[derive(Clone, Debug)]
pub struct CellLocator<const D: usize = 2> {
    origin: [f64; D],
    inv_h: [f64; D],
    bins: [usize; D],
    offsets: Vec<u32>,
    cells: Vec<u32>,
}

/// Barycentric tolerance for "inside a cell".
const INSIDE_TOL: f64 = 1e-12;

/// Bin counts with about `nc` bins of about equal extent in every direction over a box of
/// edge lengths `len`: from the last axis down, `b_a = ⌈(r / Π_{i<a} (len_i / len_a))^{1/(a+1)}⌉`
/// with `r` the bins left to share, `b_0 = ⌈r⌉` (in 2D: `b_y = ⌈√(nc / aspect)⌉`,
/// `b_x = ⌈nc / b_y⌉`).
fn bin_counts<const D: usize>(nc: f64, len: [f64; D]) -> [usize; D] {
    let mut bins = [1usize; D];
    let mut r = nc;
    for a in (1..D).rev() {
        let mut ratio = 1.0;
        for l in &len[..a] {
            ratio *= l / len[a];
        }
        let share = r / ratio;
        let root = match a + 1 {
            2 => share.sqrt(),
            3 => share.cbrt(),
            e => share.powf(1.0 / e as f64),
        };
        bins[a] = (root.ceil() as usize).max(1);
        r /= bins[a] as f64;
    }
    bins[0] = (r.ceil() as usize).max(1);
    bins
}

impl<const D: usize> CellLocator<D> {
    /// Builds the grid with about one cell per bin.
    pub fn new<C: ReferenceCell<D>>(mesh: &Mesh<D, C>) -> Self {
        let [lo, hi] = mesh.domain;
        let nc = mesh.num_cells().max(1) as f64;
        let len: [f64; D] = std::array::from_fn(|a| hi[a] - lo[a]);
        let bins = bin_counts(nc, len);
        let inv_h: [f64; D] = std::array::from_fn(|a| bins[a] as f64 / len[a]);
        let bin_of = |x: f64, a: usize| -> usize {
            (((x - lo[a]) * inv_h[a]).floor().max(0.0) as usize).min(bins[a] - 1)
        };
        let total: usize = bins.iter().product();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); total];
        let eps = 1e-9 * len.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for (c, cell) in mesh.cells.iter().enumerate() {
            let mut blo = [f64::INFINITY; D];
            let mut bhi = [f64::NEG_INFINITY; D];
            for &v in cell.as_ref() {
                let p = mesh.vertices[v as usize];
                for a in 0..D {
                    blo[a] = blo[a].min(p[a]);
                    bhi[a] = bhi[a].max(p[a]);
                }
            }
            let first: [usize; D] = std::array::from_fn(|a| bin_of(blo[a] - eps, a));
            let last: [usize; D] = std::array::from_fn(|a| bin_of(bhi[a] + eps, a));
            // every bin of the box first..=last (axis 0 fastest)
            let mut b = first;
            loop {
                lists[Self::flat(&bins, b)].push(c as u32);
                let mut a = 0;
                while a < D && b[a] == last[a] {
                    b[a] = first[a];
                    a += 1;
                }
                if a == D {
                    break;
                }
                b[a] += 1;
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

    /// Flat index of bin `b` (axis 0 fastest).
    #[inline]
    fn flat(bins: &[usize; D], b: [usize; D]) -> usize {
        let mut i = 0;
        for a in (0..D).rev() {
            i = i * bins[a] + b[a];
        }
        i
    }

    /// A cell containing `x` (within a small tolerance), or `None` outside the mesh.
    pub fn find<C: ReferenceCell<D>>(&self, mesh: &Mesh<D, C>, x: [f64; D]) -> Option<usize> {
        let mut b = [0usize; D];
        for a in 0..D {
            let f = ((x[a] - self.origin[a]) * self.inv_h[a]).floor();
            if f < -1.0 || f > self.bins[a] as f64 {
                return None;
            }
            b[a] = (f.max(0.0) as usize).min(self.bins[a] - 1);
        }
        let bin = Self::flat(&self.bins, b);
        let mut best = None;
        let mut best_min = f64::NEG_INFINITY;
        for &c in &self.cells[self.offsets[bin] as usize..self.offsets[bin + 1] as usize] {
            let l = C::barycentric(mesh.cell_geometry(c as usize).to_reference(x));
            let l = l.as_ref();
            let m = l[1..].iter().fold(l[0], |m, v| m.min(*v));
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

/// Straight-path particle tracking through a `D`-dimensional mesh.
#[derive(Clone, Debug)]
pub struct Tracker<const D: usize = 2> {
    /// Global-search fallback.
    pub locator: CellLocator<D>,
    /// Behaviour at the boundary facets of each facet tag (index into `Mesh::facet_tags`;
    /// tags beyond the list and untagged facets are closed).
    pub boundaries: Vec<ParticleBoundary>,
}

/// Result of tracking one path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrackResult<const D: usize = 2> {
    /// The end point and its host cell.
    Inside {
        /// Host cell.
        cell: usize,
        /// End position.
        x: [f64; D],
    },
    /// The path left through an open boundary.
    Escaped,
    /// Tracking failed (the end point is outside the mesh).
    Lost,
}

/// `a · b`, summed in coordinate order (in 2D `a₀b₀ + a₁b₁`).
#[inline(always)]
fn dot<const D: usize>(a: [f64; D], b: [f64; D]) -> f64 {
    let mut s = a[0] * b[0];
    for i in 1..D {
        s += a[i] * b[i];
    }
    s
}

impl<const D: usize> Tracker<D> {
    /// A tracker with the given boundary behaviour per facet tag (index into
    /// `Mesh::facet_tags`; for a structured mesh the order of its side tags, e.g. left, right,
    /// bottom, top).
    pub fn new<C: ReferenceCell<D>>(mesh: &Mesh<D, C>, boundaries: &[ParticleBoundary]) -> Self {
        Tracker {
            locator: CellLocator::new(mesh),
            boundaries: boundaries.to_vec(),
        }
    }

    /// Moves a point from `x` (in the closure of `cell`) along the straight displacement `d`,
    /// crossing facets: interior facets change the host cell, periodic facets also translate
    /// the point, closed walls reflect the remaining displacement across the facet's plane
    /// (any orientation) and open walls end the path.
    pub fn track<C: ReferenceCell<D>>(
        &self,
        mesh: &Mesh<D, C>,
        mut cell: usize,
        mut x: [f64; D],
        mut d: [f64; D],
    ) -> TrackResult<D> {
        const MAX_CROSSINGS: usize = 10_000;
        for _ in 0..MAX_CROSSINGS {
            if d.iter().all(|v| *v == 0.0) {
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
            for j in 0..C::NUM_FACETS {
                let n = fg[j].normal;
                let rate = dot(d, n);
                if rate <= 0.0 {
                    continue;
                }
                // a point of facet j: its first vertex
                let p = mesh.vertices[cv[C::facet_vertices(j)[0]] as usize];
                let h = dot(n, std::array::from_fn(|a| p[a] - x[a])).max(0.0);
                if h * rate_exit < h_exit * rate {
                    h_exit = h;
                    rate_exit = rate;
                    j_exit = j;
                }
            }
            if j_exit == usize::MAX {
                let x_end = std::array::from_fn(|a| x[a] + d[a]);
                return TrackResult::Inside { cell, x: x_end };
            }
            let t_exit = (h_exit / rate_exit).min(1.0);
            x = std::array::from_fn(|a| x[a] + t_exit * d[a]);
            d = std::array::from_fn(|a| (1.0 - t_exit) * d[a]);
            match mesh.neighbour(cell, j_exit) {
                Some((next, shift)) => {
                    cell = next;
                    x = std::array::from_fn(|a| x[a] + shift[a]);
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
                            let dn = dot(d, n);
                            d = std::array::from_fn(|a| d[a] - 2.0 * dn * n[a]);
                        }
                    }
                }
            }
        }
        // pathological ping-pong: fall back to a global search at the straight end point
        let x_end = std::array::from_fn(|a| x[a] + d[a]);
        self.relocate(mesh, x_end)
    }

    /// Global search for `x`, wrapping periodic coordinates into the domain first.
    pub fn relocate<C: ReferenceCell<D>>(
        &self,
        mesh: &Mesh<D, C>,
        mut x: [f64; D],
    ) -> TrackResult<D> {
        for a in 0..D {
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
    use crate::mesh::{barycentric, rectangle, Diagonal};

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
