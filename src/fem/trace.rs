//! Trace (facet) spaces on the mesh skeleton: discontinuous `DGT P_k` (one set of nodes per
//! facet) and continuous `CG P_k` restricted to the facets (vertex and edge dofs shared),
//! numbered over periodic representatives (docs/method.md#function-spaces).

use crate::mesh::Mesh;

/// Which trace space.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceKind {
    /// `DGT P_k`: `k + 1` nodes per facet, discontinuous between facets.
    Discontinuous,
    /// `CG P_k` on the skeleton: vertex dofs shared by all facets at the vertex.
    Continuous,
}

/// Scalar trace space with a per-cell dof map.
///
/// For cell `c`, `cell_dofs(c)` lists its (unique) global dofs; `facet_node(c, j, r)` gives the
/// position in that list of node `r` (canonical order `A → B`) of local facet `j`.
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
    cell_dofs: Vec<u32>,
    facet_node: Vec<u8>,
    facet_dofs: Vec<u32>,
}

impl TraceSpace {
    /// `DGT P_k`.
    pub fn discontinuous(mesh: &Mesh, k: usize) -> Self {
        let m = k + 1;
        let nc = mesh.num_cells();
        let mut cell_dofs = Vec::with_capacity(nc * 3 * m);
        let mut facet_node = Vec::with_capacity(nc * 3 * m);
        for c in 0..nc {
            for j in 0..3 {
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
            dofs_per_cell: 3 * m,
            cell_dofs,
            facet_node,
            facet_dofs,
        }
    }

    /// `CG P_k` restricted to the skeleton (`k ≥ 1`).
    pub fn continuous(mesh: &Mesh, k: usize) -> Self {
        assert!(k >= 1);
        let m = k + 1;
        let nv = mesh.num_vertex_indices();
        let edge = |f: usize, r: usize| (nv + mesh.facet_index(f) * (k - 1) + (r - 1)) as u32;
        let nc = mesh.num_cells();
        let per_cell = 3 * k;
        let mut cell_dofs = Vec::with_capacity(nc * per_cell);
        let mut facet_node = Vec::with_capacity(nc * 3 * m);
        for c in 0..nc {
            let cell = mesh.cells[c];
            for v in cell {
                cell_dofs.push(mesh.vertex_index(v as usize) as u32);
            }
            for j in 0..3 {
                let f = mesh.cell_facets[c][j] as usize;
                for r in 1..k {
                    cell_dofs.push(edge(f, r));
                }
            }
            for j in 0..3 {
                let flipped = mesh.facet_geometry(c)[j].flipped;
                let (a, b) = if flipped {
                    ((j + 2) % 3, (j + 1) % 3)
                } else {
                    ((j + 1) % 3, (j + 2) % 3)
                };
                for r in 0..m {
                    let local = if r == 0 {
                        a
                    } else if r == k {
                        b
                    } else {
                        3 + j * (k - 1) + (r - 1)
                    };
                    facet_node.push(local as u8);
                }
            }
        }
        let facet_dofs = (0..mesh.facets.len())
            .flat_map(|f| {
                let [a, b] = mesh.facets[f].vertices;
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
            cell_dofs,
            facet_node,
            facet_dofs,
        }
    }

    /// Nodes per facet, `k + 1`.
    #[inline]
    pub fn nodes_per_facet(&self) -> usize {
        self.degree + 1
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
        let m = self.degree + 1;
        self.facet_node[(c * 3 + j) * m + r] as usize
    }
    /// The facet-node table of cell `c`: entry `j m + r` (`m` = [`TraceSpace::nodes_per_facet`])
    /// is [`TraceSpace::facet_node`]`(c, j, r)`.
    #[inline]
    pub fn cell_facet_nodes(&self, c: usize) -> &[u8] {
        let s = 3 * (self.degree + 1);
        &self.facet_node[c * s..(c + 1) * s]
    }
    /// Global dofs of facet `f` in canonical node order.
    #[inline]
    pub fn facet_dofs(&self, f: usize) -> &[u32] {
        let m = self.degree + 1;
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
}
