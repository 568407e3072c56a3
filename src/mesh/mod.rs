//! Triangle meshes: topology (cell → vertex, cell → facet, facet → cell), affine cell geometry,
//! named facet and cell tags, and periodic identification (docs/method.md#mesh-and-notation).
//!
//! Conventions
//! * Cells are counter-clockwise triangles `[v0, v1, v2]`; local facet `j` is the edge opposite
//!   local vertex `j`, i.e. it joins local vertices `(j+1)%3` and `(j+2)%3`.
//! * Every facet has a **canonical orientation** `A → B` with `A` lexicographically smaller than
//!   `B` (x first, then y). Facet-space nodes are ordered along `A → B`, so both neighbouring
//!   cells (and the two facets of a periodic pair, since a translation preserves the order) see
//!   the same node order.
//! * Tags. Facets may carry a [`Tag`] (a side of a structured mesh, or a Gmsh physical curve);
//!   boundary conditions are given per tag name. Every cell has a region (a Gmsh physical
//!   surface; one region `domain` for structured meshes).
//! * Periodic boundaries are handled by identification: every facet and vertex has a
//!   *representative* (itself, or its partner across a periodic translation), and trace spaces
//!   number their dofs by representative. A [`Mesh`] is built from [`MeshData`] by one
//!   constructor, [`Mesh::new`], whatever the mesh source (structured generator or Gmsh file).

mod affine;
mod structured;

pub mod gmsh;
pub mod reference;

pub use affine::{AffineSimplex, Tetrahedron};
pub use reference::{ReferenceCell, Simplex, Triangle};
pub use structured::{cuboid, rectangle, Diagonal, BOX_SIDES};

use std::collections::HashMap;

/// Sentinel for "no cell" in facet → cell connectivity (boundary facets). Private meaning only.
pub(crate) const NO_CELL: u32 = u32::MAX;

/// The four sides of a structured rectangle mesh, whose facets carry the tags `left`, `right`,
/// `bottom`, `top` (ids 1–4, in this order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// x = x0
    Left,
    /// x = x1
    Right,
    /// y = y0
    Bottom,
    /// y = y1
    Top,
}

impl Side {
    /// All four sides, in the order left, right, bottom, top.
    pub const ALL: [Side; 4] = [Side::Left, Side::Right, Side::Bottom, Side::Top];
    /// The axis normal to this side (0 = x, 1 = y).
    pub fn axis(self) -> usize {
        match self {
            Side::Left | Side::Right => 0,
            Side::Bottom | Side::Top => 1,
        }
    }
    /// The tag name of this side.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
            Side::Bottom => "bottom",
            Side::Top => "top",
        }
    }
    /// Position in [`Side::ALL`] (also the index of the side's tag in a structured mesh).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// A named group of mesh entities: a side of a structured mesh, or a Gmsh physical group.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tag {
    /// Integer id (the Gmsh physical tag; 1–4 for the sides of a structured mesh).
    pub id: i32,
    /// Name, unique among the facet tags (resp. the regions) of a mesh.
    pub name: String,
}

/// A mesh facet (edge in 2D, triangle in 3D).
#[derive(Clone, Debug)]
pub struct Facet<const D: usize = 2> {
    /// Vertex indices in canonical order: sorted lexicographically by their coordinates (in 2D
    /// the orientation `A → B`).
    pub vertices: [u32; D],
    /// Adjacent cells; `cells[1] == NO_CELL` on the boundary.
    pub cells: [u32; 2],
    /// Local facet index of this facet in `cells[0]` and `cells[1]`.
    pub local: [u8; 2],
    /// Index into [`Mesh::facet_tags`] of the facet's tag, if it has one.
    pub tag: Option<u32>,
    /// Periodic partner facet (boundary facets of a periodic pair only).
    pub partner: Option<u32>,
}

/// A periodic translation: the boundary facets at `x + translation` of boundary facets at `x`
/// are identified with them (the translated copies are the *images*, the others the
/// *sources*, which represent both).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeriodicTranslation<const D: usize = 2> {
    /// `x_image − x_source`.
    pub translation: [f64; D],
}

/// Everything [`Mesh::from_data`] needs: vertices, cells, tags and periodic translations, in
/// dimension `D` with cells of type `C` (default: triangles).
#[derive(Clone, Debug, Default)]
pub struct MeshData<const D: usize = 2, C: ReferenceCell<D> = Triangle> {
    /// Vertex coordinates.
    pub vertices: Vec<[f64; D]>,
    /// Cells (any orientation; they are made positive: counter-clockwise triangles,
    /// right-handed tetrahedra).
    pub cells: Vec<C::VertexArray<u32>>,
    /// Region of each cell (index into `regions`); empty: every cell in region 0.
    pub cell_regions: Vec<u32>,
    /// Region tags; empty: one region `domain` (id 1).
    pub regions: Vec<Tag>,
    /// Tagged facets: their vertices (any order) and the index into `facet_tags` (boundary or
    /// interior).
    pub tagged_facets: Vec<([u32; D], u32)>,
    /// Facet tags.
    pub facet_tags: Vec<Tag>,
    /// Periodic translations, identified in this order.
    pub periodic: Vec<PeriodicTranslation<D>>,
}

/// Affine map `x = x0 + J ξ` of one cell from its reference cell, in dimension `D` (the mesh
/// uses `D = 2`: the reference triangle (0,0),(1,0),(0,1)).
///
/// The maps are loops over `D` whose floating-point operations run in the order of the
/// written-out 2D formulas (each sum starts with its first product), so `D = 2` results are
/// bit-identical to them.
#[derive(Clone, Copy, Debug)]
pub struct CellGeometry<const D: usize> {
    /// Image of the reference origin.
    pub x0: [f64; D],
    /// Jacobian `J` (row-major, `J[r][c] = ∂x_r/∂ξ_c`).
    pub jac: [[f64; D]; D],
    /// Inverse Jacobian.
    pub jinv: [[f64; D]; D],
    /// `det J` (> 0: `D!` times the cell's measure; twice the area of a triangle).
    pub det: f64,
    /// Cell diameter `h_K`: the longest edge.
    pub diameter: f64,
}

impl<const D: usize> CellGeometry<D> {
    /// Reference coordinates of a physical point: `ξ = J⁻¹ (x − x0)`.
    #[inline]
    pub fn to_reference(&self, x: [f64; D]) -> [f64; D] {
        let mut d = [0.0; D];
        for c in 0..D {
            d[c] = x[c] - self.x0[c];
        }
        let mut xi = [0.0; D];
        for r in 0..D {
            let mut s = self.jinv[r][0] * d[0];
            for c in 1..D {
                s += self.jinv[r][c] * d[c];
            }
            xi[r] = s;
        }
        xi
    }
    /// Physical coordinates of a reference point: `x = x0 + J ξ`.
    #[inline]
    pub fn to_physical(&self, xi: [f64; D]) -> [f64; D] {
        let mut x = [0.0; D];
        for r in 0..D {
            let mut s = self.x0[r];
            for c in 0..D {
                s += self.jac[r][c] * xi[c];
            }
            x[r] = s;
        }
        x
    }
    /// Physical gradient from a reference gradient: `∇φ = J^{-T} ∇_ξ φ`.
    #[inline]
    pub fn push_gradient(&self, g: [f64; D]) -> [f64; D] {
        let mut out = [0.0; D];
        for c in 0..D {
            let mut s = self.jinv[0][c] * g[0];
            for r in 1..D {
                s += self.jinv[r][c] * g[r];
            }
            out[c] = s;
        }
        out
    }
    /// Measure |K| of a simplex cell, `det J / D!`.
    #[inline]
    pub fn measure(&self) -> f64 {
        let mut factorial = 1.0;
        for k in 2..=D {
            factorial *= k as f64;
        }
        self.det / factorial
    }
}

impl CellGeometry<2> {
    /// Area |K| (`det J / 2`, equal to [`CellGeometry::measure`] bit for bit).
    #[inline]
    pub fn area(&self) -> f64 {
        0.5 * self.det
    }
}

/// Barycentric coordinates `(λ0, λ1, λ2)` of reference coordinates `ξ` on the triangle
/// ([`ReferenceCell::barycentric`] of [`Triangle`]).
#[inline]
pub fn barycentric(xi: [f64; 2]) -> [f64; 3] {
    Triangle::barycentric(xi)
}

/// Geometry of local facet `j` of a cell, seen from that cell.
#[derive(Clone, Copy, Debug)]
pub struct FacetGeometry<const D: usize = 2> {
    /// Outward unit normal w.r.t. the cell.
    pub normal: [f64; D],
    /// Facet measure (length of an edge, area of a triangle).
    pub length: f64,
    /// Whether the facet's canonical vertex order is an odd permutation of its local order
    /// ([`ReferenceCell::facet_vertices`]). In 2D: whether the canonical orientation `A → B`
    /// runs from local vertex `(j+2)%3` to `(j+1)%3`, against the cell's counter-clockwise
    /// direction, which fixes the orientation completely; a triangle facet seen from a
    /// tetrahedron also needs its rotation, which [`FacetGeometry::permutation`] gives.
    pub flipped: bool,
    /// The permutation from the local to the canonical vertex order, as its lexicographic rank
    /// in `0..D!` ([`reference::permutation_rank`]): canonical vertex `k` of the facet is local
    /// facet vertex `π(k)` (position in [`ReferenceCell::facet_vertices`]) with
    /// `π = permutation_of_rank(permutation)`. Its parity is `flipped`; in 2D it equals
    /// `flipped as u8`.
    pub permutation: u8,
}

impl<const D: usize> FacetGeometry<D> {
    /// Number of orientations a facet can have seen from a cell, `D!` (the permutations of
    /// its `D` vertices): 2 for an edge, 6 for a triangle.
    pub const NUM_ORIENTATIONS: usize = reference::factorial(D);

    /// The orientation index in `0..D!` that selects a facet table slot
    /// (`fem::FacetTables`); in 2D it is `flipped as usize`.
    #[inline(always)]
    pub fn orientation(&self) -> usize {
        self.permutation as usize
    }

    /// The local facet vertex (position in [`ReferenceCell::facet_vertices`]) of each canonical
    /// facet vertex.
    pub fn canonical_to_local(&self) -> [usize; D] {
        reference::permutation_of_rank(self.orientation())
    }
}

/// A conforming simplex mesh in dimension `D` (default: a triangle mesh) with facet tags,
/// cell regions and optional periodic identification.
#[derive(Clone)]
pub struct Mesh<const D: usize = 2, C: ReferenceCell<D> = Triangle> {
    /// Vertex coordinates.
    pub vertices: Vec<[f64; D]>,
    /// Cell → vertex connectivity (positively oriented: counter-clockwise triangles).
    pub cells: Vec<C::VertexArray<u32>>,
    /// Cell → facet connectivity; entry `j` is the facet opposite local vertex `j`.
    pub cell_facets: Vec<C::FacetArray<u32>>,
    /// Facets.
    pub facets: Vec<Facet<D>>,
    /// Facet tags ([`Facet::tag`] indexes this list).
    pub facet_tags: Vec<Tag>,
    /// Region tags ([`Mesh::cell_regions`] indexes this list).
    pub regions: Vec<Tag>,
    /// Region of each cell.
    pub cell_regions: Vec<u32>,
    /// Axis-aligned bounding box `[lo, hi]` (in 2D `[[x0, y0], [x1, y1]]`).
    pub domain: [[f64; D]; 2],
    /// Axis directions of a periodic translation by the bounding box's extent: global point
    /// searches wrap these coordinates into the box.
    pub periodic: [bool; D],
    /// Periodic translations that identified at least one facet pair.
    pub periodic_translations: Vec<PeriodicTranslation<D>>,
    geometry: Vec<CellGeometry<D>>,
    facet_geometry: Vec<C::FacetArray<FacetGeometry<D>>>,
    /// Translation applied to a point crossing facet `f` into its periodic partner.
    facet_shift: HashMap<u32, [f64; D]>,
    /// Representative (after periodic identification) of each facet.
    facet_rep: Vec<u32>,
    /// Compact index of each representative facet, `u32::MAX` for non-representatives.
    facet_rep_index: Vec<u32>,
    num_facet_reps: usize,
    /// Representative of each vertex after periodic identification.
    vertex_rep: Vec<u32>,
    vertex_rep_index: Vec<u32>,
    num_vertex_reps: usize,
}

impl<const D: usize, C: ReferenceCell<D>> std::fmt::Debug for Mesh<D, C> {
    /// A summary: sizes, tags and periodicity (not the arrays).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mesh")
            .field("dimension", &D)
            .field("vertices", &self.vertices.len())
            .field("cells", &self.cells.len())
            .field("facets", &self.facets.len())
            .field("facet_tags", &self.facet_tags)
            .field("regions", &self.regions)
            .field("domain", &self.domain)
            .field("periodic_translations", &self.periodic_translations)
            .finish()
    }
}

/// Errors building a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// A cell with zero (or non-finite) measure.
    #[error("cell {cell} is degenerate (area {area:e})")]
    DegenerateCell {
        /// Cell index.
        cell: usize,
        /// Its signed measure (area in 2D, volume in 3D).
        area: f64,
    },
    /// Invalid generator parameters or mesh data.
    #[error("{0}")]
    Invalid(String),
    /// Periodic identification failed.
    #[error("periodic identification by {translation:?} failed: {reason}")]
    Periodic {
        /// The translation.
        translation: Vec<f64>,
        /// What went wrong.
        reason: String,
    },
}

impl Mesh {
    /// A mesh of a box-shaped domain from vertices and cells (any orientation): boundary
    /// facets get the tags `left`, `right`, `bottom`, `top` of the side of the bounding box
    /// they lie on (none if on no side), and the sides normal to each flagged axis are
    /// identified periodically. A convenience over [`Mesh::new`] for meshes of a rectangle.
    pub fn from_cells(
        vertices: Vec<[f64; 2]>,
        cells: Vec<[u32; 3]>,
        periodic: [bool; 2],
    ) -> Result<Mesh, MeshError> {
        let [lo, hi] = bounding_box(&vertices);
        let scale = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let tol = 1e-10 * scale;
        let edges =
            gmsh::edge_connectivity(&cells).map_err(|e| MeshError::Invalid(e.to_string()))?;
        let mut tagged_facets = Vec::new();
        for e in 0..edges.len() {
            if !edges.is_boundary(e) {
                continue;
            }
            let [a, b] = edges.vertices[e];
            let (p, q) = (vertices[a as usize], vertices[b as usize]);
            let on = |x: f64, y: f64, c: f64| (x - c).abs() < tol && (y - c).abs() < tol;
            let side = if on(p[0], q[0], lo[0]) {
                Side::Left
            } else if on(p[0], q[0], hi[0]) {
                Side::Right
            } else if on(p[1], q[1], lo[1]) {
                Side::Bottom
            } else if on(p[1], q[1], hi[1]) {
                Side::Top
            } else {
                continue;
            };
            tagged_facets.push(([a, b], side.index() as u32));
        }
        let data = MeshData {
            periodic: box_translations([lo, hi], periodic),
            vertices,
            cells,
            tagged_facets,
            facet_tags: side_tags(),
            ..MeshData::default()
        };
        Mesh::new(data)
    }

    /// Builds a triangle mesh: [`Mesh::from_data`] in 2D.
    ///
    /// # Errors
    /// As [`Mesh::from_data`].
    pub fn new(data: MeshData) -> Result<Mesh, MeshError> {
        Mesh::from_data(data)
    }

    /// Total area.
    pub fn area(&self) -> f64 {
        self.geometry.iter().map(|g| g.area()).sum()
    }
}

/// `(a, b, …)`: vertex indices for messages.
fn vertex_list(v: &[u32]) -> String {
    let items: Vec<String> = v.iter().map(u32::to_string).collect();
    format!("({})", items.join(", "))
}

impl<const D: usize, C: AffineSimplex<D>> Mesh<D, C> {
    /// Builds topology, geometry, tags and periodic identification from `data`, in any
    /// dimension (the one constructor of every mesh, structured or read from a file).
    ///
    /// # Errors
    /// Degenerate cells, facets shared by more than two cells, tagged facets that are not
    /// facets of the cells, inconsistent tag indices, and periodic translations whose image
    /// facets have no source facet.
    pub fn from_data(data: MeshData<D, C>) -> Result<Self, MeshError> {
        let MeshData {
            vertices,
            mut cells,
            mut cell_regions,
            mut regions,
            mut tagged_facets,
            facet_tags,
            periodic,
        } = data;
        let domain = bounding_box(&vertices);
        let nv = vertices.len();
        for (c, cell) in cells.iter_mut().enumerate() {
            if cell.as_ref().iter().any(|&v| v as usize >= nv) {
                return Err(MeshError::Invalid(format!(
                    "cell {c} refers to vertex {} of {nv}",
                    cell.as_ref().iter().max().copied().unwrap_or(0)
                )));
            }
            let x = C::vertex_array(|i| vertices[cell[i] as usize]);
            let measure = C::signed_measure(&x);
            if measure == 0.0 || !measure.is_finite() {
                return Err(MeshError::DegenerateCell {
                    cell: c,
                    area: measure,
                });
            }
            if measure < 0.0 {
                C::reorient(cell);
            }
        }
        if regions.is_empty() {
            regions.push(Tag {
                id: 1,
                name: "domain".into(),
            });
        }
        if cell_regions.is_empty() {
            cell_regions = vec![0; cells.len()];
        }
        if cell_regions.len() != cells.len()
            || cell_regions.iter().any(|&r| r as usize >= regions.len())
        {
            return Err(MeshError::Invalid(
                "cell regions do not match the cells and region tags".into(),
            ));
        }
        check_unique_names(&facet_tags, "facet")?;
        check_unique_names(&regions, "region")?;
        // Facets from sorted vertex tuples.
        let mut keys: Vec<([u32; D], u32, u8)> = Vec::with_capacity(cells.len() * C::NUM_FACETS);
        for (c, cell) in cells.iter().enumerate() {
            for j in 0..C::NUM_FACETS {
                let local = C::facet_vertices(j);
                let mut key: [u32; D] = std::array::from_fn(|i| cell[local[i]]);
                key.sort_unstable();
                keys.push((key, c as u32, j as u8));
            }
        }
        keys.sort_unstable();
        // Tagged facets, sorted by the same key for a merge with the cells' facets.
        let mut tag_keys: Vec<([u32; D], u32)> = Vec::with_capacity(tagged_facets.len());
        for (v, t) in tagged_facets.drain(..) {
            let mut key = v;
            key.sort_unstable();
            let repeated = key.windows(2).any(|w| w[0] == w[1]);
            if v.iter().any(|&a| a as usize >= nv) || repeated || t as usize >= facet_tags.len() {
                return Err(MeshError::Invalid(format!(
                    "tagged facet {} with tag index {t} is not valid",
                    vertex_list(&v)
                )));
            }
            tag_keys.push((key, t));
        }
        tag_keys.sort_unstable();
        tag_keys.dedup();
        let mut next_tag = 0;
        let mut facets: Vec<Facet<D>> = Vec::with_capacity(keys.len() / 2 + 1);
        let mut cell_facets = vec![C::facet_array(|_| 0u32); cells.len()];
        let mut i = 0;
        while i < keys.len() {
            let (key, c, j) = keys[i];
            // canonical order: lexicographic by coordinates
            let mut canonical = key;
            canonical.sort_by(|&a, &b| lex_cmp(&vertices[a as usize], &vertices[b as usize]));
            if next_tag < tag_keys.len() && tag_keys[next_tag].0 < key {
                return Err(MeshError::Invalid(format!(
                    "tagged facet {} is not a facet of the cells",
                    vertex_list(&tag_keys[next_tag].0)
                )));
            }
            let mut tag = None;
            if next_tag < tag_keys.len() && tag_keys[next_tag].0 == key {
                tag = Some(tag_keys[next_tag].1);
                next_tag += 1;
                if next_tag < tag_keys.len() && tag_keys[next_tag].0 == key {
                    return Err(MeshError::Invalid(format!(
                        "facet {} carries two tags, `{}` and `{}`",
                        vertex_list(&key),
                        facet_tags[tag_keys[next_tag - 1].1 as usize].name,
                        facet_tags[tag_keys[next_tag].1 as usize].name
                    )));
                }
            }
            let f = facets.len() as u32;
            let mut facet = Facet {
                vertices: canonical,
                cells: [c, NO_CELL],
                local: [j, 0],
                tag,
                partner: None,
            };
            cell_facets[c as usize][j as usize] = f;
            if i + 1 < keys.len() && keys[i + 1].0 == key {
                let (_, c2, j2) = keys[i + 1];
                if i + 2 < keys.len() && keys[i + 2].0 == key {
                    return Err(MeshError::Invalid(format!(
                        "non-manifold facet {}: shared by more than two cells",
                        vertex_list(&key)
                    )));
                }
                facet.cells[1] = c2;
                facet.local[1] = j2;
                cell_facets[c2 as usize][j2 as usize] = f;
                i += 2;
            } else {
                i += 1;
            }
            facets.push(facet);
        }
        if let Some((k, _)) = tag_keys.get(next_tag) {
            return Err(MeshError::Invalid(format!(
                "tagged facet {} is not a facet of the cells",
                vertex_list(k)
            )));
        }
        let geometry: Vec<CellGeometry<D>> = cells
            .iter()
            .map(|cell| C::cell_geometry(&C::vertex_array(|i| vertices[cell[i] as usize])))
            .collect();
        let facet_geometry: Vec<C::FacetArray<FacetGeometry<D>>> = cells
            .iter()
            .zip(&cell_facets)
            .map(|(cell, cf)| {
                let x = C::vertex_array(|i| vertices[cell[i] as usize]);
                C::facet_array(|j| {
                    let local = C::facet_vertices(j);
                    let (normal, length) = C::facet_normal(&x, j);
                    let canonical = &facets[cf[j] as usize].vertices;
                    // parity of the permutation local order → canonical order
                    let position: [usize; D] = std::array::from_fn(|i| {
                        let v = cell[local[i]];
                        canonical.iter().position(|&w| w == v).unwrap_or(i)
                    });
                    let mut inversions = 0;
                    for a in 0..D {
                        for b in a + 1..D {
                            inversions += usize::from(position[a] > position[b]);
                        }
                    }
                    // its inverse: the local facet vertex of each canonical vertex
                    let mut local_of = [0; D];
                    for (i, &k) in position.iter().enumerate() {
                        local_of[k] = i;
                    }
                    FacetGeometry {
                        normal,
                        length,
                        flipped: inversions % 2 == 1,
                        permutation: reference::permutation_rank(&local_of) as u8,
                    }
                })
            })
            .collect();
        let mut mesh = Mesh {
            facet_rep: (0..facets.len() as u32).collect(),
            facet_rep_index: Vec::new(),
            num_facet_reps: 0,
            vertex_rep: (0..vertices.len() as u32).collect(),
            vertex_rep_index: Vec::new(),
            num_vertex_reps: 0,
            vertices,
            cells,
            cell_facets,
            facets,
            facet_tags,
            regions,
            cell_regions,
            domain,
            periodic: [false; D],
            periodic_translations: Vec::new(),
            geometry,
            facet_geometry,
            facet_shift: HashMap::new(),
        };
        for t in periodic {
            mesh.identify_periodic(t)?;
        }
        mesh.number_representatives();
        Ok(mesh)
    }

    /// Identifies every boundary facet whose translate by `−t` is a boundary facet (the image
    /// and its source), and their vertices in order (a translation keeps the canonical
    /// order).
    fn identify_periodic(&mut self, t: PeriodicTranslation<D>) -> Result<(), MeshError> {
        let tr = t.translation;
        let [lo, hi] = self.domain;
        let scale = (0..D).fold(f64::NEG_INFINITY, |s, a| s.max(hi[a] - lo[a]));
        let tol = 1e-9 * scale;
        let failed = |reason: String| MeshError::Periodic {
            translation: tr.to_vec(),
            reason,
        };
        let norm = tr.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !tr.iter().all(|v| v.is_finite()) || norm <= tol {
            return Err(failed("the translation must be finite and nonzero".into()));
        }
        let key =
            |x: [f64; D]| -> [i64; D] { std::array::from_fn(|a| (x[a] / tol).round() as i64) };
        let boundary: Vec<u32> = (0..self.facets.len() as u32)
            .filter(|&f| {
                let facet = &self.facets[f as usize];
                facet.cells[1] == NO_CELL && facet.partner.is_none()
            })
            .collect();
        let mut by_midpoint: HashMap<[i64; D], u32> = HashMap::with_capacity(boundary.len());
        for &f in &boundary {
            by_midpoint.insert(key(self.facet_midpoint(f as usize)), f);
        }
        // the 3^D neighbouring keys, the unshifted one first
        let offsets: Vec<[i64; D]> = (0..3usize.pow(D as u32))
            .map(|n| {
                std::array::from_fn(|a| {
                    let digit = n / 3usize.pow((D - 1 - a) as u32) % 3;
                    [0, -1, 1][digit]
                })
            })
            .collect();
        let find = |m: [f64; D]| -> Option<u32> {
            let k = key(m);
            offsets.iter().find_map(|o| {
                let probe: [i64; D] = std::array::from_fn(|a| k[a] + o[a]);
                by_midpoint.get(&probe).copied()
            })
        };
        let mut pairs = Vec::new();
        for &f in &boundary {
            let m = self.facet_midpoint(f as usize);
            let Some(s) = find(std::array::from_fn(|a| m[a] - tr[a])) else {
                continue;
            };
            if s == f {
                continue;
            }
            // the vertices must match too
            let (fv, sv) = (
                self.facets[f as usize].vertices,
                self.facets[s as usize].vertices,
            );
            for (v, w) in fv.into_iter().zip(sv) {
                let (x, y) = (self.vertices[v as usize], self.vertices[w as usize]);
                let d = (0..D)
                    .map(|a| (x[a] - tr[a] - y[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d > tol {
                    return Err(failed(format!(
                        "facet {f} (midpoint {m:?}) and facet {s} match at their midpoints \
                         but not at vertex {v}"
                    )));
                }
            }
            pairs.push((f, s));
        }
        if pairs.is_empty() {
            return Err(failed("no boundary facet has a translated copy".into()));
        }
        for &(f, s) in &pairs {
            if self.facets[s as usize].partner.is_some()
                || self.facets[f as usize].partner.is_some()
            {
                return Err(failed(format!("facet {f} or {s} is already periodic")));
            }
            self.facets[f as usize].partner = Some(s);
            self.facets[s as usize].partner = Some(f);
            self.facet_rep[f as usize] = s;
            self.facet_shift.insert(f, tr.map(|v| -v));
            self.facet_shift.insert(s, tr);
            let (fv, sv) = (
                self.facets[f as usize].vertices,
                self.facets[s as usize].vertices,
            );
            for (v, w) in fv.into_iter().zip(sv) {
                self.vertex_rep[v as usize] = w;
            }
        }
        // Compose with earlier identifications (corners of bi-periodic meshes).
        for v in 0..self.vertices.len() {
            let mut r = self.vertex_rep[v];
            let mut hops = 0;
            while self.vertex_rep[r as usize] != r {
                r = self.vertex_rep[r as usize];
                hops += 1;
                if hops > self.vertices.len() {
                    return Err(failed(format!(
                        "vertex {v} is identified with itself in a cycle"
                    )));
                }
            }
            self.vertex_rep[v] = r;
        }
        for a in 0..D {
            let extent = hi[a] - lo[a];
            let along_axis = (0..D).all(|b| b == a || tr[b] == 0.0);
            if along_axis && (tr[a].abs() - extent).abs() <= tol {
                self.periodic[a] = true;
            }
        }
        self.periodic_translations.push(t);
        Ok(())
    }
}

impl<const D: usize, C: ReferenceCell<D>> Mesh<D, C> {
    fn number_representatives(&mut self) {
        self.facet_rep_index = vec![u32::MAX; self.facets.len()];
        let mut n = 0u32;
        for f in 0..self.facets.len() {
            if self.facet_rep[f] as usize == f {
                self.facet_rep_index[f] = n;
                n += 1;
            }
        }
        self.num_facet_reps = n as usize;
        self.vertex_rep_index = vec![u32::MAX; self.vertices.len()];
        let mut n = 0u32;
        for v in 0..self.vertices.len() {
            if self.vertex_rep[v] as usize == v {
                self.vertex_rep_index[v] = n;
                n += 1;
            }
        }
        self.num_vertex_reps = n as usize;
    }

    /// Number of cells.
    pub fn num_cells(&self) -> usize {
        self.cells.len()
    }
    /// Centroid of every cell (in cell order).
    pub fn cell_centroids(&self) -> Vec<[f64; D]> {
        let n = C::NUM_VERTICES as f64;
        self.cells
            .iter()
            .map(|cell| {
                let mut p = [0.0; D];
                for &v in cell.as_ref() {
                    let q = self.vertices[v as usize];
                    for a in 0..D {
                        p[a] += q[a] / n;
                    }
                }
                p
            })
            .collect()
    }
    /// Affine geometry of cell `c`.
    #[inline]
    pub fn cell_geometry(&self, c: usize) -> &CellGeometry<D> {
        &self.geometry[c]
    }
    /// Geometry of the facets of cell `c` (outward normals, measures, orientation).
    #[inline]
    pub fn facet_geometry(&self, c: usize) -> &C::FacetArray<FacetGeometry<D>> {
        &self.facet_geometry[c]
    }
    /// Midpoint (centroid) of facet `f`.
    pub fn facet_midpoint(&self, f: usize) -> [f64; D] {
        let mut m = [0.0; D];
        for &v in &self.facets[f].vertices {
            let p = self.vertices[v as usize];
            for a in 0..D {
                m[a] += p[a];
            }
        }
        let w = 1.0 / D as f64;
        m.map(|s| w * s)
    }
    /// Compact index (over periodic representatives) of the facet `f`; the index used by
    /// facet (trace) spaces.
    #[inline]
    pub fn facet_index(&self, f: usize) -> usize {
        self.facet_rep_index[self.facet_rep[f] as usize] as usize
    }
    /// Number of facets after periodic identification.
    pub fn num_facet_indices(&self) -> usize {
        self.num_facet_reps
    }
    /// Compact index (over periodic representatives) of vertex `v`.
    #[inline]
    pub fn vertex_index(&self, v: usize) -> usize {
        self.vertex_rep_index[self.vertex_rep[v] as usize] as usize
    }
    /// Number of vertices after periodic identification.
    pub fn num_vertex_indices(&self) -> usize {
        self.num_vertex_reps
    }
    /// The cell across local facet `j` of cell `c`, with the translation to apply to a point
    /// crossing a periodic boundary; `None` on a non-periodic boundary.
    #[inline]
    pub fn neighbour(&self, c: usize, j: usize) -> Option<(usize, [f64; D])> {
        let f = &self.facets[self.cell_facets[c][j] as usize];
        if f.cells[1] != NO_CELL {
            let other = if f.cells[0] as usize == c {
                f.cells[1]
            } else {
                f.cells[0]
            };
            return Some((other as usize, [0.0; D]));
        }
        let p = f.partner? as usize;
        let shift = self.facet_shift[&self.cell_facets[c][j]];
        Some((self.facets[p].cells[0] as usize, shift))
    }
    /// Whether facet `f` lies on a non-periodic part of the boundary.
    #[inline]
    pub fn is_exterior(&self, f: usize) -> bool {
        let facet = &self.facets[f];
        facet.cells[1] == NO_CELL && facet.partner.is_none()
    }
    /// Index into [`Mesh::facet_tags`] of the facet tag named `name`.
    pub fn facet_tag_index(&self, name: &str) -> Option<usize> {
        self.facet_tags.iter().position(|t| t.name == name)
    }
    /// The tag of facet `f`, if it has one.
    pub fn facet_tag(&self, f: usize) -> Option<&Tag> {
        self.facets[f].tag.map(|t| &self.facet_tags[t as usize])
    }
    /// Smallest cell diameter.
    pub fn min_diameter(&self) -> f64 {
        self.geometry
            .iter()
            .map(|g| g.diameter)
            .fold(f64::INFINITY, f64::min)
    }
    /// Total measure (area, volume) of the cells.
    pub fn measure(&self) -> f64 {
        self.geometry.iter().map(|g| g.measure()).sum()
    }
}

/// The tags `left`, `right`, `bottom`, `top` (ids 1–4) of a structured mesh's sides.
pub fn side_tags() -> Vec<Tag> {
    Side::ALL
        .iter()
        .map(|s| Tag {
            id: s.index() as i32 + 1,
            name: s.name().to_string(),
        })
        .collect()
}

/// The periodic translations of a box `[lo, hi]` in the flagged axis directions (x first).
pub fn box_translations(domain: [[f64; 2]; 2], periodic: [bool; 2]) -> Vec<PeriodicTranslation> {
    let [lo, hi] = domain;
    (0..2)
        .filter(|&a| periodic[a])
        .map(|a| {
            let mut translation = [0.0; 2];
            translation[a] = hi[a] - lo[a];
            PeriodicTranslation { translation }
        })
        .collect()
}

/// Axis-aligned bounding box `[lo, hi]` of a point set.
pub(crate) fn bounding_box<const D: usize>(vertices: &[[f64; D]]) -> [[f64; D]; 2] {
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for v in vertices {
        for a in 0..D {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    [lo, hi]
}

fn check_unique_names(tags: &[Tag], what: &str) -> Result<(), MeshError> {
    let mut seen = std::collections::HashSet::new();
    for t in tags {
        if !seen.insert(t.name.as_str()) {
            return Err(MeshError::Invalid(format!(
                "two {what} tags are named `{}`",
                t.name
            )));
        }
    }
    Ok(())
}

/// Lexicographic order of points (x first, then y, …).
fn lex_cmp<const D: usize>(p: &[f64; D], q: &[f64; D]) -> std::cmp::Ordering {
    for a in 0..D {
        match p[a].partial_cmp(&q[a]) {
            Some(std::cmp::Ordering::Equal) | None => continue,
            Some(o) => return o,
        }
    }
    std::cmp::Ordering::Equal
}

/// The mesh rebuilt with the local vertices of every cell in a different order (cycling through
/// the 24 orderings of a tetrahedron's vertices, the 6 of a triangle's), so that the facets
/// are seen in every orientation; the periodic translations are kept, the tags dropped.
#[cfg(test)]
pub(crate) fn with_permuted_cells<const D: usize, C: AffineSimplex<D>>(
    m: &Mesh<D, C>,
) -> Mesh<D, C> {
    let n = C::NUM_VERTICES;
    let orderings = reference::factorial(n);
    let cells = m
        .cells
        .iter()
        .enumerate()
        .map(|(c, cell)| {
            let mut rank = (7 * c + c / 3) % orderings;
            let mut unused: Vec<u32> = cell.as_ref().to_vec();
            C::vertex_array(|k| {
                let base = reference::factorial(n - 1 - k);
                let v = unused.remove(rank / base);
                rank %= base;
                v
            })
        })
        .collect();
    let data = MeshData {
        vertices: m.vertices.clone(),
        cells,
        cell_regions: Vec::new(),
        regions: Vec::new(),
        tagged_facets: Vec::new(),
        facet_tags: Vec::new(),
        periodic: m.periodic_translations.clone(),
    };
    Mesh::from_data(data).expect("a renumbered valid mesh is valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_areas() {
        for (diag, per_rect) in [
            (Diagonal::Right, 2),
            (Diagonal::Left, 2),
            (Diagonal::LeftRight, 2),
            (Diagonal::Crossed, 4),
        ] {
            let m = rectangle([[0.0, 0.0], [2.0, 1.0]], [4, 3], diag, [false; 2]).unwrap();
            assert_eq!(m.num_cells(), 12 * per_rect);
            assert!((m.area() - 2.0).abs() < 1e-14);
            // Euler: V - E + F = 1 for a disc
            assert_eq!(
                m.vertices.len() as i64 - m.facets.len() as i64 + m.num_cells() as i64,
                1
            );
            let nb = m.facets.iter().filter(|f| f.tag.is_some()).count();
            assert_eq!(nb, 2 * (4 + 3));
        }
    }

    #[test]
    fn outward_normals_sum_to_zero() {
        let m = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [3, 3],
            Diagonal::Crossed,
            [false; 2],
        )
        .unwrap();
        for c in 0..m.num_cells() {
            let mut s = [0.0; 2];
            for fg in m.facet_geometry(c) {
                s[0] += fg.normal[0] * fg.length;
                s[1] += fg.normal[1] * fg.length;
            }
            assert!(s[0].abs() < 1e-14 && s[1].abs() < 1e-14);
        }
    }

    #[test]
    fn generic_cell_maps_equal_the_written_out_2d_formulas() {
        let m = rectangle(
            [[0.0, 0.0], [1.3, 0.7]],
            [5, 3],
            Diagonal::Crossed,
            [false; 2],
        )
        .unwrap();
        for c in 0..m.num_cells() {
            let g = m.cell_geometry(c);
            let (j, k, x0) = (g.jac, g.jinv, g.x0);
            for p in [[0.1, 0.2], [0.7, 0.05], [1.0 / 3.0, 1.0 / 3.0], [0.9, -0.4]] {
                let d = [p[0] - x0[0], p[1] - x0[1]];
                let to_ref = [
                    k[0][0] * d[0] + k[0][1] * d[1],
                    k[1][0] * d[0] + k[1][1] * d[1],
                ];
                let to_phys = [
                    x0[0] + j[0][0] * p[0] + j[0][1] * p[1],
                    x0[1] + j[1][0] * p[0] + j[1][1] * p[1],
                ];
                let push = [
                    k[0][0] * p[0] + k[1][0] * p[1],
                    k[0][1] * p[0] + k[1][1] * p[1],
                ];
                let bits = |a: [f64; 2]| a.map(f64::to_bits);
                assert_eq!(bits(g.to_reference(p)), bits(to_ref));
                assert_eq!(bits(g.to_physical(p)), bits(to_phys));
                assert_eq!(bits(g.push_gradient(p)), bits(push));
            }
            assert_eq!(g.measure().to_bits(), g.area().to_bits());
        }
    }

    #[test]
    fn periodic_identification() {
        let m = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [4, 5],
            Diagonal::Right,
            [true, true],
        )
        .unwrap();
        // bi-periodic: facets = E - (boundary facets)/2, vertices = 4*5
        assert_eq!(m.num_vertex_indices(), 20);
        let nb = 2 * (4 + 5);
        assert_eq!(m.num_facet_indices(), m.facets.len() - nb / 2);
        // neighbour across a periodic boundary
        for c in 0..m.num_cells() {
            for j in 0..Triangle::NUM_FACETS {
                assert!(m.neighbour(c, j).is_some());
            }
        }
    }

    /// Both cells of every interior (and periodic) facet of `m` map each canonical facet point
    /// (barycentric in the canonical vertex order) to the same physical point; returns the
    /// orientations seen.
    fn check_canonical_points<const D: usize, C: AffineSimplex<D>>(m: &Mesh<D, C>) -> Vec<usize> {
        let v = C::vertices();
        // barycentric coordinates on the facet (the last one completes the sum to 1)
        let lambdas: Vec<[f64; D]> = [[0.2, 0.3], [0.7, 0.1], [0.05, 0.15]]
            .iter()
            .map(|l| {
                let mut lambda = [0.0; D];
                lambda[..D - 1].copy_from_slice(&l[..D - 1]);
                lambda[D - 1] = 1.0 - l[..D - 1].iter().sum::<f64>();
                lambda
            })
            .collect();
        let scale = (0..D).fold(0.0f64, |s, a| s.max(m.domain[1][a] - m.domain[0][a]));
        // physical point of the canonical facet point λ seen from local facet j of cell c
        let point = |c: usize, j: usize, lambda: &[f64; D]| -> [f64; D] {
            let fg = m.facet_geometry(c)[j];
            let local = C::facet_vertices(j);
            let facet = &m.facets[m.cell_facets[c][j] as usize];
            let pi = fg.canonical_to_local();
            let mut xi = [0.0; D];
            for k in 0..D {
                // canonical vertex k is local facet vertex π(k)
                assert_eq!(
                    m.cells[c][local[pi[k]]], facet.vertices[k],
                    "cell {c} facet {j}"
                );
                for a in 0..D {
                    xi[a] += lambda[k] * v[local[pi[k]]][a];
                }
            }
            m.cell_geometry(c).to_physical(xi)
        };
        let mut seen = Vec::new();
        for c in 0..m.num_cells() {
            for j in 0..C::NUM_FACETS {
                let fg = m.facet_geometry(c)[j];
                // the parity of the permutation is `flipped`
                let pi = fg.canonical_to_local();
                let inversions = (0..D)
                    .flat_map(|a| (a + 1..D).map(move |b| (a, b)))
                    .filter(|&(a, b)| pi[a] > pi[b])
                    .count();
                assert_eq!(inversions % 2 == 1, fg.flipped);
                seen.push(fg.orientation());
                let Some((o, shift)) = m.neighbour(c, j) else {
                    continue;
                };
                let f = m.cell_facets[c][j] as usize;
                let facet = &m.facets[f];
                let jo = match facet.partner {
                    Some(p) => m.facets[p as usize].local[0],
                    None if facet.cells[0] as usize == c => facet.local[1],
                    None => facet.local[0],
                } as usize;
                for lambda in &lambdas {
                    let (x, y) = (point(c, j, lambda), point(o, jo, lambda));
                    for a in 0..D {
                        assert!(
                            (x[a] + shift[a] - y[a]).abs() <= 1e-14 * scale,
                            "cell {c} facet {j} / cell {o} facet {jo}: {x:?} + {shift:?} vs {y:?}"
                        );
                    }
                }
            }
        }
        seen.sort_unstable();
        seen.dedup();
        seen
    }

    #[test]
    fn both_cells_of_a_facet_map_canonical_points_alike() {
        for periodic in [[false; 3], [true, false, true]] {
            let m = cuboid([[0.0, -1.0, 0.5], [1.0, 2.0, 1.5]], [2, 3, 2], periodic).unwrap();
            check_canonical_points(&m);
            // every cell renumbered: all six orientations occur, and still agree
            let m = with_permuted_cells(&m);
            assert_eq!(check_canonical_points(&m), [0, 1, 2, 3, 4, 5]);
        }
        // 2D: the orientation is the flipped bit, and the points agree too
        for diag in [Diagonal::Right, Diagonal::Crossed] {
            let m = rectangle([[0.0, 0.0], [2.0, 1.0]], [4, 3], diag, [true, false]).unwrap();
            for c in 0..m.num_cells() {
                for fg in m.facet_geometry(c) {
                    assert_eq!(fg.orientation(), fg.flipped as usize);
                }
            }
            assert_eq!(check_canonical_points(&with_permuted_cells(&m)), [0, 1]);
        }
    }
}
