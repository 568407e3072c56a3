//! Trace (facet) spaces on the mesh skeleton: discontinuous `DGT P_k` (one set of nodes per
//! facet) and continuous `CG P_k` restricted to the facets (vertex and edge dofs shared),
//! numbered over periodic representatives (docs/method.md#function-spaces).

use crate::mesh::{Mesh, ReferenceCell};
use std::collections::HashMap;

/// Which trace space.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceKind {
    /// `DGT P_k`: `dim P_k` nodes per facet, discontinuous between facets.
    Discontinuous,
    /// `CG P_k` on the skeleton: vertex (and, on triangle facets, edge) dofs shared by all
    /// facets that contain them.
    Continuous,
}

/// Scalar trace space with a per-cell dof map, on the facets of a mesh of any dimension
/// (edges of triangles, triangles of tetrahedra).
///
/// For cell `c`, `cell_dofs(c)` lists its (unique) global dofs; `facet_node(c, j, r)` gives the
/// position in that list of node `r` of local facet `j`. Facet nodes are numbered in the
/// facet's canonical vertex order (`mesh::Facet::vertices`): on an edge `A → B` the interval
/// nodes `t_r = r / k`; on a triangle `(V₀, V₁, V₂)` the nodes of `fem::LagrangeTriangle` mapped
/// by `V₀ + ξ₀ (V₁ − V₀) + ξ₁ (V₂ − V₀)`, so both cells of a facet see the same nodes.
#[derive(Clone, Debug)]
pub struct TraceSpace {
    /// Polynomial degree on each facet.
    pub degree: usize,
    /// Which space.
    pub kind: TraceKind,
    /// Number of global dofs.
    pub num_dofs: usize,
    /// Dofs per cell.
    pub dofs_per_cell: usize,
    facets_per_cell: usize,
    nodes_per_facet: usize,
    cell_dofs: Vec<u32>,
    facet_node: Vec<u8>,
    facet_dofs: Vec<u32>,
}

/// An edge of a tetrahedral mesh: its representative end points (smaller first) and its
/// midpoint on a grid of [`MIDPOINT_GRID`] steps per box edge, wrapped along periodic axes.
type EdgeKey = (u32, u32, [i64; 3]);

/// Steps per box length of the edge-midpoint grid (coarse enough to absorb round-off).
const MIDPOINT_GRID: f64 = (1u64 << 30) as f64;

/// `dim P_k` on a simplex of dimension `d` (`d = 1`: `k + 1`, `d = 2`: `(k+1)(k+2)/2`).
fn dim_pk_on(d: usize, k: usize) -> usize {
    (1..=d).fold(1, |acc, i| acc * (k + i) / i)
}

/// Whether vertex `a` precedes vertex `b` in the lexicographic order of their coordinates (the
/// order of the facets' canonical vertices, which a periodic translation preserves).
fn lex_less<const D: usize, C: ReferenceCell<D>>(mesh: &Mesh<D, C>, a: u32, b: u32) -> bool {
    let (x, y) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
    for d in 0..D {
        if x[d] != y[d] {
            return x[d] < y[d];
        }
    }
    false
}

impl TraceSpace {
    /// `DGT P_k`.
    pub fn discontinuous<const D: usize, C: ReferenceCell<D>>(mesh: &Mesh<D, C>, k: usize) -> Self {
        let m = dim_pk_on(D - 1, k);
        let nfc = C::NUM_FACETS;
        let nc = mesh.num_cells();
        let mut cell_dofs = Vec::with_capacity(nc * nfc * m);
        let mut facet_node = Vec::with_capacity(nc * nfc * m);
        for c in 0..nc {
            for j in 0..nfc {
                let fi = mesh.facet_index(mesh.cell_facets[c][j] as usize);
                for r in 0..m {
                    cell_dofs.push((fi * m + r) as u32);
                    facet_node.push((j * m + r) as u8);
                }
            }
        }
        let facet_dofs = (0..mesh.facets.len())
            .flat_map(|f| {
                let fi = mesh.facet_index(f);
                (0..m).map(move |r| (fi * m + r) as u32)
            })
            .collect();
        TraceSpace {
            degree: k,
            kind: TraceKind::Discontinuous,
            num_dofs: mesh.num_facet_indices() * m,
            dofs_per_cell: nfc * m,
            facets_per_cell: nfc,
            nodes_per_facet: m,
            cell_dofs,
            facet_node,
            facet_dofs,
        }
    }

    /// `CG P_k` restricted to the skeleton (`k ≥ 1`; on tetrahedra `k ≤ 3`).
    ///
    /// # Panics
    /// For `k = 0`, a dimension other than 2 or 3, or `k > 3` in 3D.
    pub fn continuous<const D: usize, C: ReferenceCell<D>>(mesh: &Mesh<D, C>, k: usize) -> Self {
        assert!(k >= 1);
        match D {
            2 => Self::continuous_on_edges(mesh, k),
            3 => Self::continuous_on_triangles(mesh, k),
            _ => panic!("continuous trace spaces exist in 2D and 3D"),
        }
    }

    /// [`TraceSpace::continuous`] on the edges of a triangle mesh: cell dofs are the three
    /// vertices, then the `k − 1` interior nodes of each facet in its canonical direction.
    fn continuous_on_edges<const D: usize, C: ReferenceCell<D>>(
        mesh: &Mesh<D, C>,
        k: usize,
    ) -> Self {
        let m = k + 1;
        let nv = mesh.num_vertex_indices();
        let nfc = C::NUM_FACETS;
        let edge = |f: usize, r: usize| (nv + mesh.facet_index(f) * (k - 1) + (r - 1)) as u32;
        let nc = mesh.num_cells();
        let per_cell = nfc * k;
        let mut cell_dofs = Vec::with_capacity(nc * per_cell);
        let mut facet_node = Vec::with_capacity(nc * nfc * m);
        for c in 0..nc {
            let cell = mesh.cells[c];
            for &v in cell.as_ref() {
                cell_dofs.push(mesh.vertex_index(v as usize) as u32);
            }
            for j in 0..nfc {
                let f = mesh.cell_facets[c][j] as usize;
                for r in 1..k {
                    cell_dofs.push(edge(f, r));
                }
            }
            for j in 0..nfc {
                let flipped = mesh.facet_geometry(c)[j].flipped;
                let fv = C::facet_vertices(j);
                let (a, b) = if flipped {
                    (fv[1], fv[0])
                } else {
                    (fv[0], fv[1])
                };
                for r in 0..m {
                    let local = if r == 0 {
                        a
                    } else if r == k {
                        b
                    } else {
                        nfc + j * (k - 1) + (r - 1)
                    };
                    facet_node.push(local as u8);
                }
            }
        }
        let facet_dofs = (0..mesh.facets.len())
            .flat_map(|f| {
                let v = mesh.facets[f].vertices;
                let (a, b) = (v[0], v[D - 1]);
                (0..m).map(move |r| {
                    if r == 0 {
                        mesh.vertex_index(a as usize) as u32
                    } else if r == k {
                        mesh.vertex_index(b as usize) as u32
                    } else {
                        edge(f, r)
                    }
                })
            })
            .collect();
        TraceSpace {
            degree: k,
            kind: TraceKind::Continuous,
            num_dofs: nv + mesh.num_facet_indices() * (k - 1),
            dofs_per_cell: per_cell,
            facets_per_cell: nfc,
            nodes_per_facet: m,
            cell_dofs,
            facet_node,
            facet_dofs,
        }
    }

    /// [`TraceSpace::continuous`] on the triangle facets of a tetrahedral mesh: cell dofs are
    /// the four vertices, the `k − 1` interior nodes of each of the six edges (ordered from the
    /// lexicographically smaller end point, so periodic copies agree), then the interior
    /// nodes of each facet (one for `k = 3`).
    fn continuous_on_triangles<const D: usize, C: ReferenceCell<D>>(
        mesh: &Mesh<D, C>,
        k: usize,
    ) -> Self {
        assert!(
            k <= 3,
            "continuous traces on triangles are implemented for k <= 3"
        );
        let nvc = C::NUM_VERTICES;
        let nfc = C::NUM_FACETS;
        let m = dim_pk_on(2, k);
        let (ne_node, ni) = (k - 1, m - 3 - 3 * (k - 1));
        // local edges (a, b), a < b, and the global edge of each local edge of each cell
        let local_edges: Vec<(usize, usize)> = (0..nvc)
            .flat_map(|a| (a + 1..nvc).map(move |b| (a, b)))
            .collect();
        let nv = mesh.num_vertex_indices();
        let rep = |v: u32| mesh.vertex_index(v as usize) as u32;
        // an edge is its representative end points and its midpoint, wrapped into the box
        // along the periodic directions (two edges may join the same pair of representative
        // vertices when a periodic direction has two cells)
        let edge_key = |p: u32, q: u32| -> EdgeKey {
            let (rp, rq) = (rep(p), rep(q));
            let (x, y) = (mesh.vertices[p as usize], mesh.vertices[q as usize]);
            let [lo, hi] = mesh.domain;
            let mut mid = [0i64; 3];
            for d in 0..D.min(3) {
                let len = hi[d] - lo[d];
                let t = (0.5 * (x[d] + y[d]) - lo[d]) / len;
                let q = (t * MIDPOINT_GRID).round() as i64;
                mid[d] = if mesh.periodic[d] {
                    q.rem_euclid(MIDPOINT_GRID as i64)
                } else {
                    q
                };
            }
            (rp.min(rq), rp.max(rq), mid)
        };
        let mut edges: HashMap<EdgeKey, u32> = HashMap::new();
        let nc = mesh.num_cells();
        let mut cell_edges = Vec::with_capacity(nc * local_edges.len());
        for c in 0..nc {
            let cv = mesh.cells[c];
            for &(a, b) in &local_edges {
                let next = edges.len() as u32;
                cell_edges.push(*edges.entry(edge_key(cv[a], cv[b])).or_insert(next));
            }
        }
        let ne = edges.len();
        let edge_base = nv;
        let face_base = nv + ne * ne_node;
        // position of interior node t (1..k) of the edge p → q in the edge's storage order
        let along = |p: u32, q: u32, t: usize| {
            if lex_less(mesh, p, q) {
                t - 1
            } else {
                k - 1 - t
            }
        };
        let per_cell = nvc + local_edges.len() * ne_node + nfc * ni;
        let mut cell_dofs = Vec::with_capacity(nc * per_cell);
        let mut facet_node = Vec::with_capacity(nc * nfc * m);
        for c in 0..nc {
            let cv = mesh.cells[c];
            for &v in cv.as_ref() {
                cell_dofs.push(rep(v));
            }
            for le in 0..local_edges.len() {
                // stored from the lexicographically smaller end point (`along`)
                let e = cell_edges[c * local_edges.len() + le] as usize;
                for i in 0..ne_node {
                    cell_dofs.push((edge_base + e * ne_node + i) as u32);
                }
            }
            for j in 0..nfc {
                let fi = mesh.facet_index(mesh.cell_facets[c][j] as usize);
                for i in 0..ni {
                    cell_dofs.push((face_base + fi * ni + i) as u32);
                }
            }
            let local_of = |v: u32| cv.as_ref().iter().position(|&w| w == v).unwrap();
            for j in 0..nfc {
                let fv = mesh.facets[mesh.cell_facets[c][j] as usize].vertices;
                for r in 0..m {
                    let pos = if r < 3 {
                        local_of(fv[r])
                    } else if r < 3 + 3 * ne_node {
                        let (e, t) = ((r - 3) / ne_node, (r - 3) % ne_node + 1);
                        let (p, q) = (fv[(e + 1) % 3], fv[(e + 2) % 3]);
                        let (lp, lq) = (local_of(p), local_of(q));
                        let le = local_edges
                            .iter()
                            .position(|&(a, b)| (a, b) == (lp.min(lq), lp.max(lq)))
                            .unwrap();
                        nvc + le * ne_node + along(p, q, t)
                    } else {
                        nvc + local_edges.len() * ne_node + j * ni + (r - 3 - 3 * ne_node)
                    };
                    facet_node.push(pos as u8);
                }
            }
        }
        let facet_dofs = (0..mesh.facets.len())
            .flat_map(|f| {
                let fv = mesh.facets[f].vertices;
                let fi = mesh.facet_index(f);
                let edges = &edges;
                (0..m).map(move |r| {
                    if r < 3 {
                        rep(fv[r])
                    } else if r < 3 + 3 * ne_node {
                        let (e, t) = ((r - 3) / ne_node, (r - 3) % ne_node + 1);
                        let (p, q) = (fv[(e + 1) % 3], fv[(e + 2) % 3]);
                        let g = edges[&edge_key(p, q)] as usize;
                        (edge_base + g * ne_node + along(p, q, t)) as u32
                    } else {
                        (face_base + fi * ni + (r - 3 - 3 * ne_node)) as u32
                    }
                })
            })
            .collect();
        TraceSpace {
            degree: k,
            kind: TraceKind::Continuous,
            num_dofs: face_base + mesh.num_facet_indices() * ni,
            dofs_per_cell: per_cell,
            facets_per_cell: nfc,
            nodes_per_facet: m,
            cell_dofs,
            facet_node,
            facet_dofs,
        }
    }

    /// Nodes per facet, `dim P_k` on the facet (`k + 1` on edges).
    #[inline]
    pub fn nodes_per_facet(&self) -> usize {
        self.nodes_per_facet
    }
    /// Global dofs of cell `c`.
    #[inline]
    pub fn cell_dofs(&self, c: usize) -> &[u32] {
        &self.cell_dofs[c * self.dofs_per_cell..(c + 1) * self.dofs_per_cell]
    }
    /// All cell dofs, `num_cells × dofs_per_cell`, row-major.
    pub fn all_cell_dofs(&self) -> &[u32] {
        &self.cell_dofs
    }
    /// Position in `cell_dofs(c)` of node `r` of local facet `j`.
    #[inline]
    pub fn facet_node(&self, c: usize, j: usize, r: usize) -> usize {
        let m = self.nodes_per_facet;
        self.facet_node[(c * self.facets_per_cell + j) * m + r] as usize
    }
    /// The facet-node table of cell `c`: entry `j m + r` (`m` = [`TraceSpace::nodes_per_facet`])
    /// is [`TraceSpace::facet_node`]`(c, j, r)`.
    #[inline]
    pub fn cell_facet_nodes(&self, c: usize) -> &[u8] {
        let s = self.facets_per_cell * self.nodes_per_facet;
        &self.facet_node[c * s..(c + 1) * s]
    }
    /// Global dofs of facet `f` in canonical node order.
    #[inline]
    pub fn facet_dofs(&self, f: usize) -> &[u32] {
        let m = self.nodes_per_facet;
        &self.facet_dofs[f * m..(f + 1) * m]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{rectangle, Diagonal};

    #[test]
    fn both_sides_agree_on_facet_dofs() {
        for per in [[false, false], [true, true]] {
            let mesh = rectangle([[0.0, 0.0], [1.0, 1.0]], [3, 4], Diagonal::Crossed, per).unwrap();
            for k in 1..=3 {
                for space in [
                    TraceSpace::discontinuous(&mesh, k),
                    TraceSpace::continuous(&mesh, k),
                ] {
                    for c in 0..mesh.num_cells() {
                        for j in 0..3 {
                            let f = mesh.cell_facets[c][j] as usize;
                            for r in 0..=k {
                                let d = space.cell_dofs(c)[space.facet_node(c, j, r)];
                                assert_eq!(d, space.facet_dofs(f)[r]);
                            }
                        }
                    }
                    let mut used = vec![false; space.num_dofs];
                    for &d in space.all_cell_dofs() {
                        used[d as usize] = true;
                    }
                    assert!(used.iter().all(|u| *u));
                }
            }
        }
    }

    /// Physical position of node `r` of facet `f` (canonical order; see [`TraceSpace`]).
    fn node_position(
        mesh: &Mesh<3, crate::mesh::Tetrahedron>,
        f: usize,
        r: usize,
        k: usize,
    ) -> [f64; 3] {
        let basis = crate::fem::LagrangeTriangle::new(k);
        let xi = basis.nodes[r];
        let v = mesh.facets[f].vertices.map(|i| mesh.vertices[i as usize]);
        std::array::from_fn(|d| v[0][d] + xi[0] * (v[1][d] - v[0][d]) + xi[1] * (v[2][d] - v[0][d]))
    }

    #[test]
    fn triangle_facet_traces_agree_across_tetrahedra() {
        use crate::mesh::cuboid;
        for per in [[false; 3], [true, true, false], [true; 3]] {
            let mesh = cuboid([[0.0, 0.0, 0.0], [1.0, 2.0, 1.0]], [2, 3, 2], per).unwrap();
            let len = [1.0, 2.0, 1.0];
            for k in 1..=3 {
                for space in [
                    TraceSpace::discontinuous(&mesh, k),
                    TraceSpace::continuous(&mesh, k),
                ] {
                    let m = (k + 1) * (k + 2) / 2;
                    assert_eq!(space.nodes_per_facet(), m);
                    // the same dof from both cells of every facet
                    for c in 0..mesh.num_cells() {
                        for j in 0..4 {
                            let f = mesh.cell_facets[c][j] as usize;
                            for r in 0..m {
                                let d = space.cell_dofs(c)[space.facet_node(c, j, r)];
                                assert_eq!(d, space.facet_dofs(f)[r], "{:?} k {k}", space.kind);
                            }
                        }
                    }
                    // one dof, one physical node (up to the periodic translations)
                    let mut at: Vec<Option<[f64; 3]>> = vec![None; space.num_dofs];
                    for f in 0..mesh.facets.len() {
                        for r in 0..m {
                            let x = node_position(&mesh, f, r, k);
                            let d = space.facet_dofs(f)[r] as usize;
                            match at[d] {
                                None => at[d] = Some(x),
                                Some(y) => {
                                    for a in 0..3 {
                                        let mut e = (x[a] - y[a]).abs();
                                        if per[a] {
                                            e = e.min((e - len[a]).abs());
                                        }
                                        assert!(
                                            e < 1e-12,
                                            "{:?} k {k}: dof {d} at {x:?} and {y:?}",
                                            space.kind
                                        );
                                    }
                                }
                            }
                        }
                    }
                    assert!(
                        at.iter().all(|x| x.is_some()),
                        "{:?} k {k}: unused dofs",
                        space.kind
                    );
                    let mut used = vec![false; space.num_dofs];
                    for &d in space.all_cell_dofs() {
                        used[d as usize] = true;
                    }
                    assert!(used.iter().all(|u| *u));
                    if space.kind == TraceKind::Continuous && per == [false; 3] {
                        // vertices, k − 1 per edge, (k−1)(k−2)/2 per face; Euler's formula
                        // V − E + F − T = 1 counts the edges of the box
                        let (v, f, t) = (3 * 4 * 3, mesh.facets.len(), mesh.num_cells());
                        let e = v + f - t - 1;
                        let expected = v + e * (k - 1) + f * (k - 1) * (k - 2) / 2;
                        assert_eq!(space.num_dofs, expected, "k {k}");
                    }
                }
            }
        }
    }
}
