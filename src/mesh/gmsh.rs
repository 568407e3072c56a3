//! Reader of Gmsh MSH 4.1 meshes (ASCII and binary) into a plain, dimension-aware
//! [`GmshMesh`]: node coordinates, linear simplices (triangles in 2D, tetrahedra in 3D) with
//! their region tag, tagged facets (lines in 2D, triangles in 3D), physical names and periodic
//! links. [`read_msh`] reads a 2D mesh, [`read_msh_3d`] a 3D one; both run the same code,
//! generic over the dimension `D`.
//!
//! The `$Entities`, `$Nodes` and `$Elements` sections are parsed by the `mshio` crate. This
//! module parses the rest itself, from the raw bytes:
//! * `$MeshFormat` first, so that a wrong version is reported with the version found, and
//!   header values that `mshio` cannot handle are refused before it sees them;
//! * `$PhysicalNames` (ASCII in both encodings) and `$Periodic` (ASCII or binary), which
//!   `mshio` skips;
//! * the node *tags* of every `$Nodes` block: `mshio` keeps them only when the tags are sparse
//!   and otherwise assumes that they follow the block order, which the format does not promise.
//!
//! What is kept and what is ignored (the 3D reader in brackets):
//! * the cells: triangles, type 2, of every surface \[tetrahedra, type 4, of every volume\]; a
//!   cell's tag is the physical tag of its surface \[volume\], or 0 when that belongs to no
//!   physical group;
//! * the facets: lines, type 1, of curves \[triangles, type 2, of surfaces\] that belong to a
//!   physical group, as tagged facets (on the boundary or inside, e.g. an interface); facet
//!   elements of other curves \[surfaces\] are ignored, and so are elements of lower dimension
//!   (points, type 15 \[and lines\]) and physical points (which need no name);
//! * only the nodes used by the cells, renumbered `0..n` in the order of `$Nodes`.
//!
//! Everything else is refused with a [`GmshError`] that names the file and the section:
//! element types other than the linear cell type among the elements of the mesh's dimension
//! (e.g. quadrangles, second-order triangles \[hexahedra, prisms, second-order tetrahedra\]),
//! elements of a higher dimension (tetrahedra in a 2D read), facet elements of higher order on
//! a physical curve \[surface\], physical groups (of dimension 1 to 3) without a name, entities
//! in two physical groups, degenerate cells (`|D! measure| ≤ 1e-12 · (longest edge)^D`),
//! overlapping cells (two on the same side of their common facet: a folded or inverted cell),
//! facets shared by more than two cells, tagged facet elements that are not facets of the
//! cells, triangles outside a plane `z = const` (2D), nodes referenced but not defined,
//! versions other than 4.1 and files that are not MSH files. Negatively oriented cells
//! (clockwise triangles, left-handed tetrahedra) are turned positive (the convention of
//! `mesh/mod.rs`).

use std::collections::HashMap;
use std::path::Path;

use super::{AffineSimplex, ReferenceCell, Tetrahedron, Triangle};

/// Marks the missing second cell of a boundary edge in [`Edges::cells`].
pub const NO_CELL: u32 = u32::MAX;

/// A mesh read from a Gmsh MSH 4.1 file, with cells of type `C` in dimension `D` (default: a
/// triangle mesh, as [`read_msh`] gives; [`read_msh_3d`] gives tetrahedra).
#[derive(Clone, Debug, PartialEq)]
pub struct GmshMesh<const D: usize = 2, C: ReferenceCell<D> = Triangle> {
    /// Topological dimension of the cells (2: triangles, 3: tetrahedra).
    pub dim: usize,
    /// Coordinates `(x, y, z)` of the nodes used by the cells, numbered `0..n`.
    pub points: Vec<[f64; 3]>,
    /// Gmsh node tag of each point (for messages that refer to the file).
    pub node_tags: Vec<u64>,
    /// Linear cells (indices into `points`), positively oriented: counter-clockwise triangles
    /// in the x–y plane, right-handed tetrahedra.
    pub cells: Vec<C::VertexArray<u32>>,
    /// Physical tag of each cell's surface (volume); 0 when it is in no physical group.
    pub cell_tags: Vec<i32>,
    /// Facet elements of physical curves (surfaces), as indices into `points`; every one is a
    /// facet of `cells`.
    pub facets: Vec<[u32; D]>,
    /// Physical tag of each facet's curve (surface).
    pub facet_tags: Vec<i32>,
    /// The `$PhysicalNames` section.
    pub physical_names: Vec<PhysicalName>,
    /// The `$Periodic` section.
    pub periodic: Vec<PeriodicLink>,
}

/// One entry of `$PhysicalNames`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PhysicalName {
    /// Dimension of the group (0 points, 1 curves, 2 surfaces, 3 volumes).
    pub dim: usize,
    /// Physical tag.
    pub tag: i32,
    /// Name (without quotes).
    pub name: String,
}

/// One entity link of `$Periodic`: the mesh of entity `slave` is a copy of that of `master`.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicLink {
    /// Dimension of the two entities (0 points, 1 curves, 2 surfaces).
    pub dim: usize,
    /// Tag of the slave (copied) entity.
    pub slave: i32,
    /// Tag of the master entity.
    pub master: i32,
    /// Affine map from master to slave coordinates: a 4 × 4 matrix by rows (homogeneous
    /// coordinates), when the file gives one.
    pub affine: Option<[f64; 16]>,
    /// Corresponding nodes `[slave, master]` (indices into [`GmshMesh::points`]).
    pub nodes: Vec<[u32; 2]>,
}

/// Edge connectivity of a triangle mesh (see [`edge_connectivity`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Edges {
    /// End vertices of each edge, smaller index first; edges are sorted by this pair.
    pub vertices: Vec<[u32; 2]>,
    /// The triangles on each edge, in increasing order; `[c, NO_CELL]` on the boundary.
    pub cells: Vec<[u32; 2]>,
    /// Local index of the edge in each of its triangles (the edge opposite local vertex `j`
    /// joins local vertices `(j+1)%3` and `(j+2)%3`, as in `mesh/mod.rs`).
    pub local: Vec<[u8; 2]>,
    /// For each triangle, its three edges; entry `j` is the edge opposite local vertex `j`.
    pub cell_edges: Vec<[u32; 3]>,
}

impl Edges {
    /// Number of edges.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }
    /// Whether there are no edges.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }
    /// The edge joining vertices `a` and `b` (either order), if there is one.
    pub fn find(&self, a: u32, b: u32) -> Option<usize> {
        let key = [a.min(b), a.max(b)];
        self.vertices.binary_search(&key).ok()
    }
    /// Whether edge `e` has a single triangle.
    pub fn is_boundary(&self, e: usize) -> bool {
        self.cells[e][1] == NO_CELL
    }
}

/// Why a Gmsh file was refused. Every message starts with the file and the section.
#[derive(Debug, thiserror::Error)]
pub enum GmshError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The system error.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start like an MSH file.
    #[error("{file}: not a Gmsh MSH file ({reason})")]
    NotMsh {
        /// The file.
        file: String,
        /// What was found instead.
        reason: String,
    },
    /// An MSH version other than 4.1.
    #[error(
        "{file}: $MeshFormat: MSH version {found} is not supported; pmflow reads MSH 4.1 \
         (gmsh -format msh41, or Mesh.MshFileVersion = 4.1;)"
    )]
    Version {
        /// The file.
        file: String,
        /// The version number as written in the file.
        found: String,
    },
    /// A section that does not follow the MSH 4.1 format.
    #[error("{file}: {section}: {message}")]
    Malformed {
        /// The file.
        file: String,
        /// The section, e.g. `$Nodes`.
        section: String,
        /// What is wrong.
        message: String,
    },
    /// An element type pmflow cannot use.
    #[error(
        "{file}: $Elements: element type {code} ({name}) is not supported; pmflow reads linear \
         triangles (2D meshes) and linear tetrahedra (3D meshes)"
    )]
    UnsupportedElement {
        /// The file.
        file: String,
        /// Gmsh element type number.
        code: i32,
        /// Its description.
        name: String,
    },
    /// A physical group that has no entry in `$PhysicalNames`.
    #[error(
        "{file}: $PhysicalNames: physical group {tag} of dimension {dim} has no name; name every \
         physical group, e.g. Physical Curve(\"wall\") = {{…}};"
    )]
    UnnamedPhysicalGroup {
        /// The file.
        file: String,
        /// Dimension of the group.
        dim: usize,
        /// Its physical tag.
        tag: i32,
    },
    /// A cell of (nearly) zero measure: `|D! measure| ≤ 1e-12 · (longest edge)^D` (a
    /// triangle's doubled area, a tetrahedron's volume times 6).
    #[error(
        "{file}: $Elements: {} {element} is degenerate (signed {} {area:e})",
        cell_word(*.dim), measure_word(*.dim)
    )]
    DegenerateElement {
        /// The file.
        file: String,
        /// Gmsh element tag.
        element: u64,
        /// Its signed measure (area of a triangle, volume of a tetrahedron).
        area: f64,
        /// Dimension of the cell (2: triangle, 3: tetrahedron).
        dim: usize,
    },
    /// A node tag used but not defined in `$Nodes`.
    #[error("{file}: {section}: {referrer} uses node {node}, which $Nodes does not define")]
    UndefinedNode {
        /// The file.
        file: String,
        /// The section of the reference.
        section: String,
        /// Who refers to the node, e.g. `element 12`.
        referrer: String,
        /// The node tag.
        node: u64,
    },
    /// An edge with more than two triangles. From [`edge_connectivity`] alone, `file` is
    /// `None` and `nodes` are vertex indices; from [`read_msh`] they are the file and Gmsh
    /// node tags.
    #[error(
        "{}edge between nodes {} and {} is shared by {count} triangles; an edge may belong to \
         at most two cells",
        in_file(.file), .nodes[0], .nodes[1]
    )]
    SharedEdge {
        /// The file, when known.
        file: Option<String>,
        /// The two end nodes.
        nodes: [u64; 2],
        /// Number of triangles on the edge.
        count: usize,
    },
    /// A triangle face with more than two tetrahedra (3D meshes).
    #[error(
        "{file}: $Elements: face with nodes {} is shared by {count} tetrahedra; a face may belong \
         to at most two cells",
        node_list(.nodes)
    )]
    SharedFace {
        /// The file.
        file: String,
        /// The three Gmsh node tags of the face.
        nodes: [u64; 3],
        /// Number of tetrahedra on the face.
        count: usize,
    },
    /// A cell that repeats a vertex (given to [`edge_connectivity`]).
    #[error("cell {cell} repeats a vertex: {vertices:?}")]
    RepeatedVertex {
        /// Cell index.
        cell: usize,
        /// Its vertices.
        vertices: [u32; 3],
    },
}

impl<const D: usize, C: AffineSimplex<D>> GmshMesh<D, C> {
    /// The pmflow [`Mesh`](super::Mesh) of this file: the cells with their regions (the
    /// physical surfaces in 2D, volumes in 3D; cells in no group form an unnamed region), the
    /// facet elements of physical curves (surfaces) as tagged facets, and one periodic
    /// translation per distinct translation of the curve (surface) links of `$Periodic` (from
    /// the link's affine map, else from its first node pair). In 3D, the points keep all three
    /// coordinates; in 2D, `z` is dropped.
    ///
    /// # Errors
    /// Whatever [`Mesh::from_data`](super::Mesh::from_data) refuses, and a periodic link whose
    /// nodes the translations do not identify.
    pub fn to_mesh(&self) -> Result<super::Mesh<D, C>, super::MeshError> {
        use super::{MeshData, MeshError, PeriodicTranslation, Tag};
        let mut vertices: Vec<[f64; D]> = self
            .points
            .iter()
            .map(|p| std::array::from_fn(|a| p[a]))
            .collect();
        // Gmsh places a periodic copy's nodes at the master's plus the translation only to
        // about 1e-12; put them there exactly (in link order: masters before their copies), so
        // that the two facets of a periodic pair have the same geometry to the last bit.
        let scale0 = bounding_scale(&vertices);
        for link in &self.periodic {
            let Some(t) = link_translation(link, &vertices) else {
                continue;
            };
            for &[s, m] in &link.nodes {
                let y = vertices[m as usize];
                let snapped: [f64; D] = std::array::from_fn(|a| y[a] + t[a]);
                let x = vertices[s as usize];
                if distance(x, snapped) <= 1e-9 * scale0 {
                    vertices[s as usize] = snapped;
                }
            }
        }
        let name_of = |dim: usize, tag: i32| {
            self.physical_names
                .iter()
                .find(|n| n.dim == dim && n.tag == tag)
                .map(|n| n.name.clone())
        };
        // regions, in order of first appearance of their physical tag
        let mut regions: Vec<Tag> = Vec::new();
        let mut region_of: HashMap<i32, u32> = HashMap::new();
        let mut cell_regions = Vec::with_capacity(self.cells.len());
        for &t in &self.cell_tags {
            let r = *region_of.entry(t).or_insert_with(|| {
                regions.push(Tag {
                    id: t,
                    name: name_of(D, t).unwrap_or_default(),
                });
                (regions.len() - 1) as u32
            });
            cell_regions.push(r);
        }
        let mut facet_tags: Vec<Tag> = Vec::new();
        let mut tag_of: HashMap<i32, u32> = HashMap::new();
        let mut tagged_facets = Vec::with_capacity(self.facets.len());
        for (&facet, &t) in self.facets.iter().zip(&self.facet_tags) {
            let i = *tag_of.entry(t).or_insert_with(|| {
                facet_tags.push(Tag {
                    id: t,
                    name: name_of(D - 1, t)
                        .unwrap_or_else(|| format!("{} group {t}", entity_word(D - 1))),
                });
                (facet_tags.len() - 1) as u32
            });
            tagged_facets.push((facet, i));
        }
        let scale = bounding_scale(&vertices);
        let mut periodic: Vec<PeriodicTranslation<D>> = Vec::new();
        for link in self.periodic.iter().filter(|l| l.dim + 1 == D) {
            let Some(translation) = link_translation(link, &vertices) else {
                continue;
            };
            let known = periodic
                .iter()
                .any(|p| distance(p.translation, translation) <= 1e-9 * scale);
            if !known {
                periodic.push(PeriodicTranslation { translation });
            }
        }
        let mesh = super::Mesh::from_data(MeshData {
            vertices,
            cells: self.cells.clone(),
            cell_regions,
            regions,
            tagged_facets,
            facet_tags,
            periodic,
        })?;
        for link in &self.periodic {
            for &[s, m] in &link.nodes {
                if mesh.vertex_index(s as usize) != mesh.vertex_index(m as usize) {
                    return Err(MeshError::Invalid(format!(
                        "$Periodic: node {} (of {} {}) is not a translated copy of node {} on a \
                         boundary facet",
                        self.node_tags[s as usize],
                        entity_word(link.dim),
                        link.slave,
                        self.node_tags[m as usize]
                    )));
                }
            }
        }
        Ok(mesh)
    }
}

/// The translation of a periodic link in the first `D` coordinates: its affine map's, else
/// that of its first node pair (`None` without either).
fn link_translation<const D: usize>(
    link: &PeriodicLink,
    vertices: &[[f64; D]],
) -> Option<[f64; D]> {
    match (&link.affine, link.nodes.first()) {
        (Some(m), _) => Some(std::array::from_fn(|a| m[4 * a + 3])),
        (None, Some(&[s, m])) => {
            let (x, y) = (vertices[s as usize], vertices[m as usize]);
            Some(std::array::from_fn(|a| x[a] - y[a]))
        }
        (None, None) => None,
    }
}

/// Euclidean distance by repeated `hypot` (in 2D exactly `(x0 − y0).hypot(x1 − y1)`).
fn distance<const D: usize>(x: [f64; D], y: [f64; D]) -> f64 {
    (0..D).fold(0.0, |s: f64, a| s.hypot(x[a] - y[a]))
}

/// The largest extent of the bounding box.
fn bounding_scale<const D: usize>(vertices: &[[f64; D]]) -> f64 {
    let [lo, hi] = super::bounding_box(vertices);
    (0..D).fold(f64::NEG_INFINITY, |s, a| s.max(hi[a] - lo[a]))
}

fn in_file(file: &Option<String>) -> String {
    match file {
        Some(f) => format!("{f}: $Elements: "),
        None => String::new(),
    }
}

/// `a, b and c`: node tags for messages.
fn node_list(nodes: &[u64]) -> String {
    let items: Vec<String> = nodes.iter().map(u64::to_string).collect();
    match items.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
        _ => items.join(""),
    }
}

/// The cell of a mesh of dimension `dim`, for messages.
fn cell_word(dim: usize) -> &'static str {
    if dim == 3 {
        "tetrahedron"
    } else {
        "triangle"
    }
}

/// What the measure of a cell of dimension `dim` is called, for messages.
fn measure_word(dim: usize) -> &'static str {
    if dim == 3 {
        "volume"
    } else {
        "area"
    }
}

/// Reads a Gmsh MSH 4.1 file (ASCII or binary) of a 2D triangle mesh. See the module
/// documentation for what is kept and what is refused.
pub fn read_msh(path: &Path) -> Result<GmshMesh, GmshError> {
    let (file, bytes) = read_file(path)?;
    from_bytes(&file, &bytes)
}

/// Reads a Gmsh MSH 4.1 file (ASCII or binary) of a 3D tetrahedral mesh. See the module
/// documentation for what is kept and what is refused.
pub fn read_msh_3d(path: &Path) -> Result<GmshMesh<3, Tetrahedron>, GmshError> {
    let (file, bytes) = read_file(path)?;
    from_bytes_3d(&file, &bytes)
}

/// The file's name (for messages) and its bytes.
fn read_file(path: &Path) -> Result<(String, Vec<u8>), GmshError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| GmshError::Io {
        file: file.clone(),
        source,
    })?;
    Ok((file, bytes))
}

/// Reads an MSH 4.1 file of a 2D triangle mesh from memory; `file` names it in error
/// messages.
pub fn from_bytes(file: &str, bytes: &[u8]) -> Result<GmshMesh, GmshError> {
    read_simplices(file, bytes)
}

/// Reads an MSH 4.1 file of a 3D tetrahedral mesh from memory; `file` names it in error
/// messages.
pub fn from_bytes_3d(file: &str, bytes: &[u8]) -> Result<GmshMesh<3, Tetrahedron>, GmshError> {
    read_simplices(file, bytes)
}

/// The reader of both dimensions.
fn read_simplices<const D: usize, C: AffineSimplex<D>>(
    file: &str,
    bytes: &[u8],
) -> Result<GmshMesh<D, C>, GmshError> {
    let header = parse_header(file, bytes)?;
    let sections = split_sections(file, bytes, header.body_start)?;
    let physical_names = match find_section(file, &sections, "PhysicalNames")? {
        Some(s) => parse_physical_names(file, s.body)?,
        None => Vec::new(),
    };
    let nodes = find_section(file, &sections, "Nodes")?
        .ok_or_else(|| malformed(file, "$Nodes", "missing section"))?;
    let node_tags = scan_node_tags(header.reader(file, "$Nodes", nodes.body))?;
    let elements = find_section(file, &sections, "Elements")?
        .ok_or_else(|| malformed(file, "$Elements", "missing section"))?;
    check_element_header(header.reader(file, "$Elements", elements.body))?;
    let msh = parse_with_mshio(file, bytes, &sections)?;
    let mut mesh = build::<D, C>(file, &msh, &node_tags, physical_names)?;
    if let Some(s) = find_section(file, &sections, "Periodic")? {
        let links = parse_periodic(header.reader(file, "$Periodic", s.body))?;
        mesh.periodic = resolve_periodic(file, links, &mesh, &node_tags)?;
    }
    Ok(mesh)
}

// ---------------------------------------------------------------------------------------------
// Raw sections

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

struct Header {
    encoding: Encoding,
    size_t: usize,
    body_start: usize,
}

impl Header {
    fn reader<'a>(&self, file: &'a str, section: &'static str, bytes: &'a [u8]) -> Reader<'a> {
        Reader {
            bytes,
            pos: 0,
            encoding: self.encoding,
            size_t: self.size_t,
            file,
            section,
        }
    }
}

fn malformed(file: &str, section: &str, message: impl Into<String>) -> GmshError {
    GmshError::Malformed {
        file: file.to_string(),
        section: section.to_string(),
        message: message.into(),
    }
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r')
}

fn skip_space(bytes: &[u8], mut pos: usize) -> usize {
    while pos < bytes.len() && is_space(bytes[pos]) {
        pos += 1;
    }
    pos
}

/// The rest of the line from `pos` (without the line break) and the position after it.
fn line(bytes: &[u8], pos: usize) -> (&[u8], usize) {
    let rest = bytes.get(pos..).unwrap_or(&[]);
    match rest.iter().position(|&b| b == b'\n') {
        Some(n) => (trim_cr(&rest[..n]), pos + n + 1),
        None => (trim_cr(rest), bytes.len()),
    }
}

fn trim_cr(s: &[u8]) -> &[u8] {
    s.strip_suffix(b"\r").unwrap_or(s)
}

fn printable(s: &[u8]) -> String {
    let s: String = String::from_utf8_lossy(s).chars().take(40).collect();
    s.escape_debug().to_string()
}

fn parse_header(file: &str, bytes: &[u8]) -> Result<Header, GmshError> {
    let start = skip_space(bytes, 0);
    let (first, pos) = line(bytes, start);
    if first.trim_ascii() != b"$MeshFormat" {
        return Err(GmshError::NotMsh {
            file: file.to_string(),
            reason: if first.is_empty() {
                "empty file".to_string()
            } else {
                format!("it starts with \"{}\", not $MeshFormat", printable(first))
            },
        });
    }
    let (fields, mut pos) = line(bytes, pos);
    let fields: Vec<&[u8]> = fields
        .split(|&b| is_space(b))
        .filter(|t| !t.is_empty())
        .collect();
    let section = "$MeshFormat";
    let Some(version) = fields.first() else {
        return Err(malformed(file, section, "no version number"));
    };
    if *version != b"4.1" {
        return Err(GmshError::Version {
            file: file.to_string(),
            found: printable(version),
        });
    }
    if fields.len() != 3 {
        return Err(malformed(
            file,
            section,
            "expected \"4.1 <file-type> <data-size>\"",
        ));
    }
    let binary = match fields[1] {
        b"0" => false,
        b"1" => true,
        other => {
            return Err(malformed(
                file,
                section,
                format!(
                    "file type \"{}\" is neither 0 (ASCII) nor 1 (binary)",
                    printable(other)
                ),
            ))
        }
    };
    let size_t = match fields[2] {
        b"8" => 8,
        b"4" => 4,
        other => {
            return Err(malformed(
                file,
                section,
                format!(
                    "data size \"{}\" is not supported (4 or 8)",
                    printable(other)
                ),
            ))
        }
    };
    let encoding = if binary {
        let one = bytes.get(pos..pos + 4).ok_or_else(|| {
            malformed(file, section, "file ends before the binary endianness mark")
        })?;
        pos += 4;
        match one {
            [1, 0, 0, 0] => Encoding::Little,
            [0, 0, 0, 1] => Encoding::Big,
            _ => {
                return Err(malformed(
                    file,
                    section,
                    "binary endianness mark is not the integer 1",
                ))
            }
        }
    } else {
        Encoding::Ascii
    };
    let end = skip_space(bytes, pos);
    let (tag, body_start) = line(bytes, end);
    if tag.trim_ascii() != b"$EndMeshFormat" {
        return Err(malformed(
            file,
            section,
            "no $EndMeshFormat after the format line",
        ));
    }
    Ok(Header {
        encoding,
        size_t,
        body_start,
    })
}

struct Section<'a> {
    name: &'a str,
    body: &'a [u8],
    start: usize,
    end: usize,
}

/// Splits the file after `$EndMeshFormat` into `$Name … $EndName` sections.
fn split_sections<'a>(
    file: &str,
    bytes: &'a [u8],
    mut pos: usize,
) -> Result<Vec<Section<'a>>, GmshError> {
    let mut sections = Vec::new();
    loop {
        pos = skip_space(bytes, pos);
        if pos >= bytes.len() {
            return Ok(sections);
        }
        let start = pos;
        let (head, body_start) = line(bytes, pos);
        let head = head.trim_ascii_end();
        let name = head
            .strip_prefix(b"$")
            .filter(|n| !n.is_empty() && n.iter().all(|b| b.is_ascii_alphanumeric()))
            .and_then(|n| std::str::from_utf8(n).ok())
            .ok_or_else(|| {
                let after = sections
                    .last()
                    .map_or("$MeshFormat".to_string(), |s: &Section| {
                        format!("${}", s.name)
                    });
                malformed(
                    file,
                    &after,
                    format!(
                        "expected a $Section line after it, found \"{}\"",
                        printable(head)
                    ),
                )
            })?;
        let end_tag = format!("$End{name}");
        let Some(n) = find_end_tag(&bytes[body_start..], end_tag.as_bytes()) else {
            return Err(malformed(
                file,
                &format!("${name}"),
                format!("no {end_tag} (truncated file?)"),
            ));
        };
        let body = &bytes[body_start..body_start + n];
        pos = body_start + n + end_tag.len();
        sections.push(Section {
            name,
            body,
            start,
            end: pos,
        });
    }
}

/// Position of the first `tag` that starts a line (or the body) in `bytes`.
fn find_end_tag(bytes: &[u8], tag: &[u8]) -> Option<usize> {
    let mut from = 0;
    while from < bytes.len() {
        let i = from + bytes[from..].iter().position(|&b| b == b'$')?;
        if bytes[i..].starts_with(tag) && (i == 0 || is_space(bytes[i - 1])) {
            return Some(i);
        }
        from = i + 1;
    }
    None
}

/// The single section called `name`, if any.
fn find_section<'a, 'b>(
    file: &str,
    sections: &'b [Section<'a>],
    name: &str,
) -> Result<Option<&'b Section<'a>>, GmshError> {
    let mut found = sections.iter().filter(|s| s.name == name);
    let first = found.next();
    if found.next().is_some() {
        // mshio refuses repeated sections too; say so before it does.
        return Err(malformed(
            file,
            &format!("${name}"),
            "the section appears more than once",
        ));
    }
    Ok(first)
}

/// Reads numbers from a section body, in the file's encoding.
#[derive(Clone, Copy)]
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
    size_t: usize,
    file: &'a str,
    section: &'static str,
}

impl<'a> Reader<'a> {
    fn error(&self, message: impl Into<String>) -> GmshError {
        malformed(self.file, self.section, message)
    }
    fn token(&mut self, what: &str) -> Result<&'a [u8], GmshError> {
        let start = skip_space(self.bytes, self.pos);
        let mut end = start;
        while end < self.bytes.len() && !is_space(self.bytes[end]) {
            end += 1;
        }
        if end == start {
            return Err(self.error(format!("section ends before {what}")));
        }
        self.pos = end;
        Ok(&self.bytes[start..end])
    }
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], GmshError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(self.error(format!("section ends before {what}")));
        };
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn parse<T: std::str::FromStr>(&mut self, what: &str) -> Result<T, GmshError> {
        let t = self.token(what)?;
        std::str::from_utf8(t)
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| {
                self.error(format!(
                    "{what}: \"{}\" is not a valid number",
                    printable(t)
                ))
            })
    }
    fn int_bytes<const N: usize>(&mut self, what: &str) -> Result<[u8; N], GmshError> {
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.encoding == Encoding::Big {
            a.reverse();
        }
        Ok(a)
    }
    /// A `size_t` value.
    fn size(&mut self, what: &str) -> Result<u64, GmshError> {
        match (self.encoding, self.size_t) {
            (Encoding::Ascii, _) => self.parse(what),
            (_, 4) => Ok(u32::from_le_bytes(self.int_bytes::<4>(what)?) as u64),
            _ => Ok(u64::from_le_bytes(self.int_bytes::<8>(what)?)),
        }
    }
    /// An `int` value.
    fn int(&mut self, what: &str) -> Result<i32, GmshError> {
        match self.encoding {
            Encoding::Ascii => self.parse(what),
            _ => Ok(i32::from_le_bytes(self.int_bytes::<4>(what)?)),
        }
    }
    /// A `double` value.
    fn double(&mut self, what: &str) -> Result<f64, GmshError> {
        match self.encoding {
            Encoding::Ascii => self.parse(what),
            _ => Ok(f64::from_le_bytes(self.int_bytes::<8>(what)?)),
        }
    }
    /// Skips `n` values of `bytes` bytes each (binary) or `n` tokens (ASCII).
    fn skip(&mut self, n: u64, bytes: usize, what: &str) -> Result<(), GmshError> {
        if self.encoding == Encoding::Ascii {
            for _ in 0..n {
                self.token(what)?;
            }
            Ok(())
        } else {
            let total = usize::try_from(n)
                .ok()
                .and_then(|n| n.checked_mul(bytes))
                .ok_or_else(|| self.error(format!("section ends before {what}")))?;
            self.take(total, what).map(|_| ())
        }
    }
    /// Bytes left (a bound on how many values can follow, for reserving memory).
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos.min(self.bytes.len())
    }
    /// A count read from the file, checked against the bytes left (at least `min_bytes` per
    /// item) so that garbage cannot make us reserve huge amounts of memory or loop for long.
    fn count(&mut self, what: &str, min_bytes: usize) -> Result<usize, GmshError> {
        let n = self.size(what)?;
        match usize::try_from(n) {
            Ok(n) if n.saturating_mul(min_bytes) <= self.remaining() => Ok(n),
            _ => Err(self.error(format!("{what} {n} exceeds what the section holds"))),
        }
    }
}

fn parse_physical_names(file: &str, body: &[u8]) -> Result<Vec<PhysicalName>, GmshError> {
    // $PhysicalNames is ASCII in both encodings (MSH 4.1 reference).
    let section = "$PhysicalNames";
    let mut r = Reader {
        bytes: body,
        pos: 0,
        encoding: Encoding::Ascii,
        size_t: 8,
        file,
        section,
    };
    let n = r.count("number of names", 6)?;
    let mut names: Vec<PhysicalName> = Vec::with_capacity(n);
    for i in 0..n {
        let what = format!("name {} of {n}", i + 1);
        let dim: usize = r.parse(&what)?;
        let tag: i32 = r.parse(&what)?;
        let start = skip_space(body, r.pos);
        if body.get(start) != Some(&b'"') {
            return Err(r.error(format!("{what}: expected a quoted name")));
        }
        let len = body[start + 1..]
            .iter()
            .position(|&b| b == b'"' || b == b'\n')
            .filter(|&l| body[start + 1 + l] == b'"')
            .ok_or_else(|| r.error(format!("{what}: unterminated quoted name")))?;
        let raw = &body[start + 1..start + 1 + len];
        r.pos = start + len + 2;
        let name = std::str::from_utf8(raw)
            .map_err(|_| r.error(format!("{what}: the name is not UTF-8")))?
            .to_string();
        if dim > 3 {
            return Err(r.error(format!("{what}: dimension {dim} is not 0, 1, 2 or 3")));
        }
        if name.trim().is_empty() {
            return Err(GmshError::UnnamedPhysicalGroup {
                file: file.to_string(),
                dim,
                tag,
            });
        }
        if let Some(o) = names
            .iter()
            .find(|o| o.dim == dim && (o.tag == tag || o.name == name))
        {
            return Err(r.error(if o.tag == tag {
                format!("physical group {tag} of dimension {dim} is named twice (\"{}\" and \"{name}\")", o.name)
            } else {
                format!(
                    "the name \"{name}\" is given to physical groups {} and {tag} of dimension {dim}",
                    o.tag
                )
            }));
        }
        names.push(PhysicalName { dim, tag, name });
    }
    if r.token("end").is_ok() {
        return Err(r.error(format!("more than the {n} names announced")));
    }
    Ok(names)
}

/// Node tags of every `$Nodes` block, in file order.
fn scan_node_tags(mut r: Reader) -> Result<Vec<Vec<u64>>, GmshError> {
    let blocks = r.count("number of node blocks", 2)?;
    let total = r.size("number of nodes")?;
    let _min = r.size("smallest node tag")?;
    let _max = r.size("largest node tag")?;
    if total == 0 {
        return Err(r.error("the mesh has no nodes"));
    }
    let mut all = Vec::with_capacity(blocks);
    let mut sum = 0u64;
    for b in 0..blocks {
        let what = format!("node block {} of {blocks}", b + 1);
        let _dim = r.int(&what)?;
        let _entity = r.int(&what)?;
        let parametric = r.int(&what)?;
        if parametric != 0 {
            return Err(r.error(format!("{what}: parametric nodes are not supported")));
        }
        let n = r.count(&what, 2)?;
        let mut tags = Vec::with_capacity(n);
        for _ in 0..n {
            tags.push(r.size(&what)?);
        }
        r.skip(3 * n as u64, 8, &format!("the coordinates of {what}"))?;
        sum += n as u64;
        all.push(tags);
    }
    if sum != total {
        return Err(r.error(format!(
            "the blocks hold {sum} nodes, the header announces {total}"
        )));
    }
    Ok(all)
}

/// Refuses `$Elements` headers that `mshio` does not check (an empty section).
fn check_element_header(mut r: Reader) -> Result<(), GmshError> {
    let _blocks = r.size("number of element blocks")?;
    let total = r.size("number of elements")?;
    if total == 0 {
        return Err(r.error("the mesh has no elements"));
    }
    Ok(())
}

type Msh = mshio::MshFile<u64, i32, f64>;

fn parse_with_mshio(file: &str, bytes: &[u8], sections: &[Section]) -> Result<Msh, GmshError> {
    let parsed = std::panic::catch_unwind(|| {
        mshio::parse_msh_bytes(bytes).map_err(|e| {
            // Section of the innermost error position, and the context chain as the message.
            let backtrace = e.filtered_backtrace();
            let offset = backtrace
                .first()
                .map(|(rest, _)| bytes.len().saturating_sub(rest.len()))
                .unwrap_or(0);
            let section = sections
                .iter()
                .find(|s| s.start <= offset && offset <= s.end)
                .map_or("$MeshFormat".to_string(), |s| format!("${}", s.name));
            let mut chain: Vec<String> =
                backtrace.iter().rev().map(|(_, k)| k.to_string()).collect();
            chain.dedup();
            malformed(
                file,
                &section,
                format!("{} (byte {offset})", chain.join(": ")),
            )
        })
    });
    match parsed {
        Ok(result) => result,
        Err(_) => Err(malformed(
            file,
            "$MeshFormat",
            "the mshio parser panicked on this file",
        )),
    }
}

// ---------------------------------------------------------------------------------------------
// Building the mesh

/// Gmsh node tag → index into the file-order node list.
enum NodeIndex {
    Dense(Vec<u32>),
    Sparse(HashMap<u64, u32>),
}

impl NodeIndex {
    fn new(file: &str, blocks: &[Vec<u64>]) -> Result<NodeIndex, GmshError> {
        let n: usize = blocks.iter().map(Vec::len).sum();
        let max = blocks.iter().flatten().copied().max().unwrap_or(0);
        let duplicate =
            |tag: u64| malformed(file, "$Nodes", format!("node {tag} is defined twice"));
        if n >= u32::MAX as usize {
            return Err(malformed(
                file,
                "$Nodes",
                format!("{n} nodes are more than pmflow can index"),
            ));
        }
        if max <= 2 * n as u64 + 1024 {
            let mut map = vec![u32::MAX; max as usize + 1];
            for (i, &t) in blocks.iter().flatten().enumerate() {
                if map[t as usize] != u32::MAX {
                    return Err(duplicate(t));
                }
                map[t as usize] = i as u32;
            }
            Ok(NodeIndex::Dense(map))
        } else {
            let mut map = HashMap::with_capacity(n);
            for (i, &t) in blocks.iter().flatten().enumerate() {
                if map.insert(t, i as u32).is_some() {
                    return Err(duplicate(t));
                }
            }
            Ok(NodeIndex::Sparse(map))
        }
    }
    #[inline]
    fn get(&self, tag: u64) -> Option<u32> {
        match self {
            NodeIndex::Dense(m) => m.get(tag as usize).copied().filter(|&i| i != u32::MAX),
            NodeIndex::Sparse(m) => m.get(&tag).copied(),
        }
    }
}

/// Gmsh's description of an element type (for messages) and its dimension where known.
fn element_kind(code: i32) -> (Option<usize>, String) {
    let (dim, name) = match code {
        1 => (1, "2-node line"),
        2 => (2, "3-node triangle"),
        3 => (2, "4-node quadrangle"),
        4 => (3, "4-node tetrahedron"),
        5 => (3, "8-node hexahedron"),
        6 => (3, "6-node prism"),
        7 => (3, "5-node pyramid"),
        8 => (1, "3-node second-order line"),
        9 => (2, "6-node second-order triangle"),
        10 => (2, "9-node second-order quadrangle"),
        11 => (3, "10-node second-order tetrahedron"),
        12 => (3, "27-node second-order hexahedron"),
        13 => (3, "18-node second-order prism"),
        14 => (3, "14-node second-order pyramid"),
        15 => (0, "1-node point"),
        16 => (2, "8-node second-order quadrangle"),
        17 => (3, "20-node second-order hexahedron"),
        18 => (3, "15-node second-order prism"),
        19 => (3, "13-node second-order pyramid"),
        20 => (2, "9-node third-order incomplete triangle"),
        21 => (2, "10-node third-order triangle"),
        22 => (2, "12-node fourth-order incomplete triangle"),
        23 => (2, "15-node fourth-order triangle"),
        24 => (2, "15-node fifth-order incomplete triangle"),
        25 => (2, "21-node fifth-order triangle"),
        26 => (1, "4-node third-order line"),
        27 => (1, "5-node fourth-order line"),
        28 => (1, "6-node fifth-order line"),
        29 => (3, "20-node third-order tetrahedron"),
        30 => (3, "35-node fourth-order tetrahedron"),
        31 => (3, "56-node fifth-order tetrahedron"),
        _ => return (None, "a high-order or special element".to_string()),
    };
    (Some(dim), name.to_string())
}

fn entity_word(dim: usize) -> &'static str {
    ["point", "curve", "surface", "volume"]
        .get(dim)
        .copied()
        .unwrap_or("entity")
}

/// Physical tag of every entity `(dim, tag)` in `$Entities` (`None`: in no physical group).
fn entity_groups(file: &str, msh: &Msh) -> Result<HashMap<(usize, i32), Option<i32>>, GmshError> {
    let mut map = HashMap::new();
    let Some(e) = &msh.data.entities else {
        return Ok(map);
    };
    let all = e
        .points
        .iter()
        .map(|p| (0, p.tag, &p.physical_tags))
        .chain(e.curves.iter().map(|c| (1, c.tag, &c.physical_tags)))
        .chain(e.surfaces.iter().map(|s| (2, s.tag, &s.physical_tags)))
        .chain(e.volumes.iter().map(|v| (3, v.tag, &v.physical_tags)));
    for (dim, tag, groups) in all {
        let group = match groups.as_slice() {
            [] => None,
            [g] => Some(*g),
            _ if dim == 0 => None, // physical points are ignored
            _ => {
                return Err(malformed(
                    file,
                    "$Entities",
                    format!(
                    "{} {tag} belongs to {} physical groups {groups:?}; pmflow needs at most one",
                    entity_word(dim),
                    groups.len()
                ),
                ))
            }
        };
        if map.insert((dim, tag), group).is_some() {
            return Err(malformed(
                file,
                "$Entities",
                format!("{} {tag} is defined twice", entity_word(dim)),
            ));
        }
    }
    Ok(map)
}

fn build<const D: usize, C: AffineSimplex<D>>(
    file: &str,
    msh: &Msh,
    node_tags: &[Vec<u64>],
    physical_names: Vec<PhysicalName>,
) -> Result<GmshMesh<D, C>, GmshError> {
    // Coordinates in file order, with the tags from our own scan of $Nodes.
    let nodes = msh
        .data
        .nodes
        .as_ref()
        .ok_or_else(|| malformed(file, "$Nodes", "missing section"))?;
    if nodes.node_blocks.len() != node_tags.len()
        || nodes
            .node_blocks
            .iter()
            .zip(node_tags)
            .any(|(b, t)| b.nodes.len() != t.len())
    {
        return Err(malformed(
            file,
            "$Nodes",
            "the node blocks could not be read consistently",
        ));
    }
    let index = NodeIndex::new(file, node_tags)?;
    let all_tags: Vec<u64> = node_tags.iter().flatten().copied().collect();
    let coords: Vec<[f64; 3]> = nodes
        .node_blocks
        .iter()
        .flat_map(|b| b.nodes.iter().map(|n| [n.x, n.y, n.z]))
        .collect();

    // Physical groups: every group of a curve, surface or volume needs a name.
    let groups = entity_groups(file, msh)?;
    let mut used: Vec<(usize, i32)> = groups
        .iter()
        .filter_map(|(&(dim, _), g)| g.filter(|_| dim >= 1).map(|tag| (dim, tag)))
        .collect();
    used.sort_unstable();
    for (dim, tag) in used {
        {
            if !physical_names.iter().any(|p| p.dim == dim && p.tag == tag) {
                return Err(GmshError::UnnamedPhysicalGroup {
                    file: file.to_string(),
                    dim,
                    tag,
                });
            }
        }
    }
    let has_entities = msh.data.entities.is_some();
    let shape = Shape::of(D);

    // Elements.
    let elements = msh
        .data
        .elements
        .as_ref()
        .ok_or_else(|| malformed(file, "$Elements", "missing section"))?;
    let mut cell_nodes: Vec<C::VertexArray<u32>> = Vec::new();
    let mut cell_elem: Vec<u64> = Vec::new();
    let mut cell_tags: Vec<i32> = Vec::new();
    let mut facet_nodes: Vec<[u32; D]> = Vec::new();
    let mut facet_elem: Vec<u64> = Vec::new();
    let mut facet_tags: Vec<i32> = Vec::new();
    let lookup = |element: u64, tag: u64| {
        index.get(tag).ok_or_else(|| GmshError::UndefinedNode {
            file: file.to_string(),
            section: "$Elements".to_string(),
            referrer: format!("element {element}"),
            node: tag,
        })
    };
    for block in &elements.element_blocks {
        let code = block.element_type as i32;
        let (kind_dim, name) = element_kind(code);
        let dim = usize::try_from(block.entity_dim)
            .ok()
            .filter(|&d| d <= 3)
            .ok_or_else(|| {
                malformed(
                    file,
                    "$Elements",
                    format!("entity dimension {}", block.entity_dim),
                )
            })?;
        if kind_dim.is_some_and(|k| k != dim) {
            return Err(malformed(
                file,
                "$Elements",
                format!(
                    "a block of {name} elements (type {code}) lies on {} {}, of dimension {dim}",
                    entity_word(dim),
                    block.entity_tag
                ),
            ));
        }
        let group = match groups.get(&(dim, block.entity_tag)) {
            Some(g) => *g,
            None if !has_entities => None,
            None => {
                return Err(malformed(
                    file,
                    "$Elements",
                    format!(
                        "elements lie on {} {}, which $Entities does not define",
                        entity_word(dim),
                        block.entity_tag
                    ),
                ))
            }
        };
        let unsupported = || GmshError::UnsupportedElement {
            file: file.to_string(),
            code,
            name: name.clone(),
        };
        if dim + 1 < D {
            // points (and lines in 3D)
            continue;
        }
        if dim > D {
            return Err(unsupported());
        }
        if dim + 1 == D {
            let Some(group) = group else { continue };
            if block.element_type != shape.facet_type {
                return Err(unsupported());
            }
            for e in &block.elements {
                if e.nodes.len() != D {
                    return Err(unsupported());
                }
                let mut f = [0u32; D];
                for (slot, &n) in f.iter_mut().zip(&e.nodes) {
                    *slot = lookup(e.element_tag, n)?;
                }
                facet_nodes.push(f);
                facet_elem.push(e.element_tag);
                facet_tags.push(group);
            }
        } else {
            if block.element_type != shape.cell_type {
                return Err(unsupported());
            }
            let tag = group.unwrap_or(0);
            cell_nodes.reserve(block.elements.len());
            for e in &block.elements {
                if e.nodes.len() != C::NUM_VERTICES {
                    return Err(unsupported());
                }
                let t = e.element_tag;
                let mut c = C::vertex_array(|_| 0u32);
                for (i, &n) in e.nodes.iter().enumerate() {
                    c[i] = lookup(t, n)?;
                }
                cell_nodes.push(c);
                cell_elem.push(t);
                cell_tags.push(tag);
            }
        }
    }
    if cell_nodes.is_empty() {
        return Err(malformed(
            file,
            "$Elements",
            format!(
                "the mesh has no {} (element type {})",
                shape.cells, shape.cell_code
            ),
        ));
    }

    // Keep the nodes used by the cells, in file order.
    let mut new_index = vec![u32::MAX; coords.len()];
    for t in &cell_nodes {
        for &v in t.as_ref() {
            new_index[v as usize] = 0;
        }
    }
    let mut points = Vec::new();
    let mut kept_tags = Vec::new();
    for (i, slot) in new_index.iter_mut().enumerate() {
        if *slot == 0 {
            *slot = points.len() as u32;
            points.push(coords[i]);
            kept_tags.push(all_tags[i]);
        }
    }
    check_points(file, &points, &kept_tags, D == 2)?;

    // Cells: positively oriented, not degenerate.
    let mut cells = Vec::with_capacity(cell_nodes.len());
    for (t, &elem) in cell_nodes.iter().zip(&cell_elem) {
        let mut c = C::vertex_array(|i| new_index[t[i] as usize]);
        let x = C::vertex_array(|i| -> [f64; D] {
            let p = points[c[i] as usize];
            std::array::from_fn(|a| p[a])
        });
        let measure = C::signed_measure(&x);
        // squared longest edge
        let mut longest: f64 = 0.0;
        for a in 0..C::NUM_VERTICES {
            for b in a + 1..C::NUM_VERTICES {
                let mut d2 = 0.0;
                for k in 0..D {
                    d2 += (x[a][k] - x[b][k]).powi(2);
                }
                longest = longest.max(d2);
            }
        }
        let mut size = longest.powi((D / 2) as i32);
        if D % 2 == 1 {
            size *= longest.sqrt();
        }
        let factorial = (2..=D).fold(1.0, |f, k| f * k as f64);
        if !((factorial * measure).abs() > 1e-12 * size) {
            return Err(GmshError::DegenerateElement {
                file: file.to_string(),
                element: elem,
                area: measure,
                dim: D,
            });
        }
        if measure < 0.0 {
            C::reorient(&mut c);
        }
        cells.push(c);
    }

    // Facets of the cells: at most two cells each, on opposite sides.
    let adjacency = facet_adjacency::<D, C>(&cells).map_err(|e| match e {
        AdjacencyError::Shared { vertices, count } => {
            let nodes: Vec<u64> = vertices.iter().map(|&v| kept_tags[v as usize]).collect();
            match nodes[..] {
                [a, b, c] => GmshError::SharedFace {
                    file: file.to_string(),
                    nodes: [a, b, c],
                    count,
                },
                _ => GmshError::SharedEdge {
                    file: Some(file.to_string()),
                    nodes: [nodes[0], nodes[nodes.len() - 1]],
                    count,
                },
            }
        }
        // a repeated vertex makes a degenerate cell, refused above
        AdjacencyError::Repeated { cell } => GmshError::DegenerateElement {
            file: file.to_string(),
            element: cell_elem[cell],
            area: 0.0,
            dim: D,
        },
        AdjacencyError::TooMany => malformed(
            file,
            "$Elements",
            format!(
                "{} {} are more than pmflow can index",
                cells.len(),
                shape.cells
            ),
        ),
    })?;
    for f in 0..adjacency.vertices.len() {
        let [c0, c1] = adjacency.cells[f];
        if c1 == NO_CELL {
            continue;
        }
        let [l0, l1] = adjacency.local[f];
        if outward_parity::<D, C>(&cells[c0 as usize], l0 as usize)
            == outward_parity::<D, C>(&cells[c1 as usize], l1 as usize)
        {
            let nodes = adjacency.vertices[f].map(|v| kept_tags[v as usize]);
            return Err(malformed(
                file,
                "$Elements",
                format!(
                    "{} {} and {} overlap: both lie on the same side of their {} {}",
                    shape.cells,
                    cell_elem[c0 as usize],
                    cell_elem[c1 as usize],
                    shape.facet_with_nodes,
                    node_list(&nodes)
                ),
            ));
        }
    }

    // Tagged facets: facets of the cells, each tagged once.
    let mut facets = Vec::with_capacity(facet_nodes.len());
    let mut tagged = vec![false; adjacency.vertices.len()];
    for (l, &elem) in facet_nodes.iter().zip(&facet_elem) {
        let v = l.map(|v| new_index[v as usize]);
        let found = if v.contains(&u32::MAX) {
            None
        } else {
            adjacency.find(v)
        };
        let nodes: Vec<String> = l
            .iter()
            .map(|&v| all_tags[v as usize].to_string())
            .collect();
        let what = format!(
            "{} {elem} (nodes {})",
            shape.facet_element,
            nodes.join(", ")
        );
        let Some(f) = found else {
            return Err(malformed(
                file,
                "$Elements",
                format!("{what} is not {} of any {}", shape.a_facet, cell_word(D)),
            ));
        };
        if std::mem::replace(&mut tagged[f], true) {
            return Err(malformed(
                file,
                "$Elements",
                format!("{what} repeats {} that is already tagged", shape.a_facet),
            ));
        }
        facets.push(v);
    }

    Ok(GmshMesh {
        dim: D,
        points,
        node_tags: kept_tags,
        cells,
        cell_tags,
        facets,
        facet_tags,
        physical_names,
        periodic: Vec::new(),
    })
}

/// The element types and the words for messages of the cells and facets of one dimension.
struct Shape {
    /// Cell element type.
    cell_type: mshio::ElementType,
    /// Its Gmsh number.
    cell_code: i32,
    /// Facet element type.
    facet_type: mshio::ElementType,
    /// Cells, plural.
    cells: &'static str,
    /// What a facet element is.
    facet_element: &'static str,
    /// A facet of a cell, with its article.
    a_facet: &'static str,
    /// A facet, followed by its nodes.
    facet_with_nodes: &'static str,
}

impl Shape {
    /// Triangles in 2D, tetrahedra in 3D.
    fn of(dim: usize) -> Shape {
        if dim == 3 {
            Shape {
                cell_type: mshio::ElementType::Tet4,
                cell_code: 4,
                facet_type: mshio::ElementType::Tri3,
                cells: "tetrahedra",
                facet_element: "triangle",
                a_facet: "a face",
                facet_with_nodes: "face with nodes",
            }
        } else {
            Shape {
                cell_type: mshio::ElementType::Tri3,
                cell_code: 2,
                facet_type: mshio::ElementType::Lin2,
                cells: "triangles",
                facet_element: "line",
                a_facet: "an edge",
                facet_with_nodes: "edge between nodes",
            }
        }
    }
}

/// Whether the vertex order of local facet `j` of a positively oriented cell, turned to the
/// outward orientation, is an odd permutation of its sorted vertex indices. The local order
/// (mesh/reference.rs) is outward for every facet of a triangle and for the even facets of a
/// tetrahedron (it is the cyclic shift of the cell's order by `j`, of parity `j D`). The two
/// cells of a facet lie on opposite sides of it exactly when their outward orders of it differ
/// by an odd permutation.
fn outward_parity<const D: usize, C: ReferenceCell<D>>(
    cell: &C::VertexArray<u32>,
    j: usize,
) -> bool {
    let local = C::facet_vertices(j);
    let mut odd = (j * D) % 2 == 1;
    for a in 0..D {
        for b in a + 1..D {
            if cell[local[a]] > cell[local[b]] {
                odd = !odd;
            }
        }
    }
    odd
}

/// Finite coordinates and, for a 2D mesh (`planar`), all in one plane `z = const`.
fn check_points(
    file: &str,
    points: &[[f64; 3]],
    tags: &[u64],
    planar: bool,
) -> Result<(), GmshError> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (p, &tag) in points.iter().zip(tags) {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(malformed(
                file,
                "$Nodes",
                format!("node {tag} has coordinates {p:?}"),
            ));
        }
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    if planar && hi[2] - lo[2] > 1e-12 * extent {
        return Err(malformed(
            file,
            "$Nodes",
            format!(
                "the triangles are not in a plane z = const (z from {} to {}); pmflow's 2D meshes \
                 lie in the x–y plane",
                lo[2], hi[2]
            ),
        ));
    }
    Ok(())
}

/// A `$Periodic` entity link as written in the file (Gmsh node tags).
struct RawLink {
    dim: i32,
    slave: i32,
    master: i32,
    affine: Vec<f64>,
    pairs: Vec<[u64; 2]>,
}

fn parse_periodic(mut r: Reader) -> Result<Vec<RawLink>, GmshError> {
    // numPeriodicLinks(size_t), then per link: entityDim(int) entityTag(int)
    // entityTagMaster(int) numAffine(size_t) value(double)… numCorrespondingNodes(size_t)
    // nodeTag(size_t) nodeTagMaster(size_t)…
    let n = r.count("number of periodic links", 4)?;
    let mut links = Vec::with_capacity(n);
    for i in 0..n {
        let what = format!("periodic link {} of {n}", i + 1);
        let dim = r.int(&what)?;
        let slave = r.int(&what)?;
        let master = r.int(&what)?;
        let na = r.count(&format!("number of affine values of {what}"), 1)?;
        if na != 0 && na != 16 {
            return Err(r.error(format!("{what}: {na} affine values (expected 0 or 16)")));
        }
        let mut affine = Vec::with_capacity(na);
        for _ in 0..na {
            affine.push(r.double(&what)?);
        }
        let np = r.count(&format!("number of node pairs of {what}"), 2)?;
        let mut pairs = Vec::with_capacity(np);
        for _ in 0..np {
            let s = r.size(&what)?;
            let m = r.size(&what)?;
            pairs.push([s, m]);
        }
        links.push(RawLink {
            dim,
            slave,
            master,
            affine,
            pairs,
        });
    }
    if r.encoding == Encoding::Ascii && r.token("end").is_ok() {
        return Err(r.error(format!("more than the {n} links announced")));
    }
    Ok(links)
}

fn resolve_periodic<const D: usize, C: ReferenceCell<D>>(
    file: &str,
    links: Vec<RawLink>,
    mesh: &GmshMesh<D, C>,
    node_tags: &[Vec<u64>],
) -> Result<Vec<PeriodicLink>, GmshError> {
    let section = "$Periodic";
    let defined = NodeIndex::new(file, node_tags)?;
    let kept = NodeIndex::new(file, std::slice::from_ref(&mesh.node_tags))?;
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in &mesh.points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let scale = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    let mut out = Vec::with_capacity(links.len());
    for l in links {
        let dim = usize::try_from(l.dim)
            .ok()
            .filter(|&d| d <= 2)
            .ok_or_else(|| {
                malformed(file, section, format!("link of entity dimension {}", l.dim))
            })?;
        let who = format!(
            "the link of {} {} to {} {}",
            entity_word(dim),
            l.slave,
            entity_word(dim),
            l.master
        );
        let affine: Option<[f64; 16]> = l.affine.as_slice().try_into().ok();
        let mut nodes = Vec::with_capacity(l.pairs.len());
        for [s, m] in l.pairs {
            let mut pair = [0u32; 2];
            for (slot, tag) in pair.iter_mut().zip([s, m]) {
                *slot = match kept.get(tag) {
                    Some(i) => i,
                    None if defined.get(tag).is_some() => {
                        return Err(malformed(
                            file,
                            section,
                            format!(
                                "{who} uses node {tag}, which is not a vertex of any {}",
                                cell_word(D)
                            ),
                        ))
                    }
                    None => {
                        return Err(GmshError::UndefinedNode {
                            file: file.to_string(),
                            section: section.to_string(),
                            referrer: who,
                            node: tag,
                        })
                    }
                };
            }
            if let Some(t) = &affine {
                let x = mesh.points[pair[1] as usize];
                let y = mesh.points[pair[0] as usize];
                let mut d2 = 0.0;
                for r in 0..3 {
                    let img =
                        t[4 * r] * x[0] + t[4 * r + 1] * x[1] + t[4 * r + 2] * x[2] + t[4 * r + 3];
                    d2 += (img - y[r]).powi(2);
                }
                if !(d2.sqrt() <= 1e-8 * scale) {
                    return Err(malformed(
                        file,
                        section,
                        format!(
                            "{who}: the affine map sends master node {m} to {:e} away from its \
                             slave node {s}",
                            d2.sqrt()
                        ),
                    ));
                }
            }
            nodes.push(pair);
        }
        out.push(PeriodicLink {
            dim,
            slave: l.slave,
            master: l.master,
            affine,
            nodes,
        });
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Edge connectivity

/// Unique edges of a triangle mesh, edge → triangles and triangle → edges, by sorting the
/// `(min, max)` vertex pairs of all triangle sides. Refuses edges with more than two triangles
/// and triangles that repeat a vertex; orientation is not looked at.
pub fn edge_connectivity(cells: &[[u32; 3]]) -> Result<Edges, GmshError> {
    let adjacency = facet_adjacency::<2, Triangle>(cells).map_err(|e| match e {
        AdjacencyError::TooMany => GmshError::Malformed {
            file: "edge_connectivity".to_string(),
            section: "cells".to_string(),
            message: format!("{} triangles are more than pmflow can index", cells.len()),
        },
        AdjacencyError::Repeated { cell } => GmshError::RepeatedVertex {
            cell,
            vertices: cells[cell],
        },
        AdjacencyError::Shared { vertices, count } => GmshError::SharedEdge {
            file: None,
            nodes: [vertices[0], vertices[1]].map(u64::from),
            count,
        },
    })?;
    Ok(Edges {
        vertices: adjacency.vertices,
        cells: adjacency.cells,
        local: adjacency.local,
        cell_edges: adjacency.cell_facets,
    })
}

/// Facet connectivity of a simplex mesh in any dimension ([`Edges`] is its public 2D form).
struct Adjacency<const D: usize, C: ReferenceCell<D>> {
    /// Vertices of each facet, sorted; facets are sorted by them.
    vertices: Vec<[u32; D]>,
    /// The cells on each facet, in increasing order; `[c, NO_CELL]` on the boundary.
    cells: Vec<[u32; 2]>,
    /// Local index of the facet in each of its cells.
    local: Vec<[u8; 2]>,
    /// For each cell, its facets; entry `j` is the facet opposite local vertex `j`.
    cell_facets: Vec<C::FacetArray<u32>>,
}

impl<const D: usize, C: ReferenceCell<D>> Adjacency<D, C> {
    /// The facet with vertices `v` (any order), if there is one.
    fn find(&self, mut v: [u32; D]) -> Option<usize> {
        v.sort_unstable();
        self.vertices.binary_search(&v).ok()
    }
}

/// Why [`facet_adjacency`] refused the cells (vertex indices; the callers word the error).
enum AdjacencyError {
    /// More cells than `u32` indices can number with their local facets.
    TooMany,
    /// Cell `cell` repeats a vertex.
    Repeated { cell: usize },
    /// A facet of more than two cells.
    Shared { vertices: Vec<u32>, count: usize },
}

/// Unique facets, facet → cells and cell → facets, by sorting the vertex tuples of all local
/// facets. Refuses facets with more than two cells and cells that repeat a vertex; orientation
/// is not looked at.
fn facet_adjacency<const D: usize, C: ReferenceCell<D>>(
    cells: &[C::VertexArray<u32>],
) -> Result<Adjacency<D, C>, AdjacencyError> {
    let nf = C::NUM_FACETS;
    if cells.len() > u32::MAX as usize / nf {
        return Err(AdjacencyError::TooMany);
    }
    // (sorted facet vertices, nf · cell + local facet)
    let mut sides: Vec<([u32; D], u32)> = Vec::with_capacity(nf * cells.len());
    for (c, cell) in cells.iter().enumerate() {
        let v = cell.as_ref();
        if (1..v.len()).any(|i| v[..i].contains(&v[i])) {
            return Err(AdjacencyError::Repeated { cell: c });
        }
        for j in 0..nf {
            let local = C::facet_vertices(j);
            let mut key: [u32; D] = std::array::from_fn(|i| cell[local[i]]);
            key.sort_unstable();
            sides.push((key, (nf * c + j) as u32));
        }
    }
    sides.sort_unstable();
    let mut adjacency: Adjacency<D, C> = Adjacency {
        vertices: Vec::with_capacity(sides.len() / 2 + 1),
        cells: Vec::with_capacity(sides.len() / 2 + 1),
        local: Vec::with_capacity(sides.len() / 2 + 1),
        cell_facets: vec![C::facet_array(|_| 0u32); cells.len()],
    };
    let mut i = 0;
    while i < sides.len() {
        let key = sides[i].0;
        let mut n = 1;
        while i + n < sides.len() && sides[i + n].0 == key {
            n += 1;
        }
        if n > 2 {
            return Err(AdjacencyError::Shared {
                vertices: key.to_vec(),
                count: n,
            });
        }
        let f = adjacency.vertices.len() as u32;
        let mut cs = [NO_CELL; 2];
        let mut ls = [0u8; 2];
        for k in 0..n {
            let s = sides[i + k].1 as usize;
            cs[k] = (s / nf) as u32;
            ls[k] = (s % nf) as u8;
            adjacency.cell_facets[s / nf][s % nf] = f;
        }
        adjacency.vertices.push(key);
        adjacency.cells.push(cs);
        adjacency.local.push(ls);
        i += n;
    }
    Ok(adjacency)
}
