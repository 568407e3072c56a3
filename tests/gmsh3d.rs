//! The Gmsh MSH 4.1 reader for tetrahedral meshes (`read_msh_3d`, `src/mesh/gmsh.rs`): files
//! written by Gmsh 4.8.4 (`tests/data/gmsh/cube*.msh`, with their `.geo`), a structured cube
//! written by `tests/support/msh_writer.rs` in ASCII and binary, and every refusal, each on a
//! small edit of that cube.

#[path = "support/msh_writer.rs"]
mod msh_writer;

use msh_writer::{cube, ElementBlock, Model, Order, CUBE_FLUID};
use pmflow::mesh::gmsh::{from_bytes, from_bytes_3d, read_msh_3d, GmshError, GmshMesh};
use pmflow::mesh::{cuboid, Mesh, Tetrahedron, BOX_SIDES};
use std::path::{Path, PathBuf};

type Gmsh3 = GmshMesh<3, Tetrahedron>;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gmsh")
        .join(name)
}

fn read(bytes: &[u8]) -> Gmsh3 {
    from_bytes_3d("cube.msh", bytes).unwrap_or_else(|e| panic!("{e}"))
}

fn refuse(bytes: &[u8]) -> GmshError {
    match from_bytes_3d("cube.msh", bytes) {
        Ok(_) => panic!("cube.msh was accepted"),
        Err(e) => e,
    }
}

fn both(model: &Model) -> [Vec<u8>; 2] {
    [model.ascii(), model.binary(Order::Little)]
}

/// Both encodings of `model` are refused with an error that `is` accepts and whose message
/// starts with `message`.
fn refused(model: &Model, is: impl Fn(&GmshError) -> bool, message: &str) {
    for bytes in both(model) {
        let e = refuse(&bytes);
        assert!(is(&e), "{e}");
        assert!(e.to_string().starts_with(message), "{e}");
    }
}

/// Gmsh prints 16 significant digits in ASCII: the binary file has the exact coordinates. It
/// also lists the node pairs of a periodic link in another order in the two encodings.
fn same_up_to_printing(a: &Gmsh3, b: &Gmsh3) {
    let mut a = a.clone();
    for l in &mut a.periodic {
        l.nodes.sort_unstable();
    }
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert!((0..3).all(|k| (p[k] - q[k]).abs() <= 1e-15), "{p:?} {q:?}");
    }
    let mut b = b.clone();
    b.points = a.points.clone();
    for (l, k) in b.periodic.iter_mut().zip(&a.periodic) {
        l.affine = k.affine;
        l.nodes.sort_unstable();
    }
    // field by field, so that a failure does not print whole meshes
    assert!(a.cells == b.cells, "the cells differ");
    assert!(a.facets == b.facets, "the facets differ");
    assert_eq!(a.node_tags, b.node_tags);
    assert_eq!(a.cell_tags, b.cell_tags);
    assert_eq!(a.facet_tags, b.facet_tags);
    assert!(a.periodic == b.periodic, "the periodic links differ");
    assert_eq!(a, b);
}

/// The mesh of the unit cube: volume 1, the region `fluid`, positive cells, every boundary
/// facet tagged with the side whose plane it lies in (and no interior facet tagged), the
/// outward normal of that side, and area 1 per side.
fn check_unit_cube(m: &Mesh<3, Tetrahedron>) {
    assert!((m.measure() - 1.0).abs() < 1e-13, "volume {}", m.measure());
    assert_eq!(m.regions.len(), 1);
    assert_eq!(m.regions[0].name, "fluid");
    assert_eq!(m.regions[0].id, CUBE_FLUID);
    assert!((0..m.num_cells()).all(|c| m.cell_geometry(c).det > 0.0));
    let mut area = [0.0; 6];
    for (f, facet) in m.facets.iter().enumerate() {
        if facet.cells[1] != u32::MAX {
            assert!(facet.tag.is_none(), "interior facet {f} is tagged");
            continue;
        }
        let name = &m.facet_tag(f).expect("every boundary facet is tagged").name;
        let side = BOX_SIDES.iter().position(|s| s == name).unwrap();
        let (axis, at) = (side / 2, (side % 2) as f64);
        for &v in &facet.vertices {
            assert_eq!(m.vertices[v as usize][axis], at, "facet {f} tagged {name}");
        }
        let fg = m.facet_geometry(facet.cells[0] as usize)[facet.local[0] as usize];
        let outward = if side % 2 == 0 { -1.0 } else { 1.0 };
        assert!((fg.normal[axis] - outward).abs() < 1e-14, "{:?}", fg.normal);
        area[side] += fg.length;
    }
    for (side, a) in area.iter().enumerate() {
        assert!((a - 1.0).abs() < 1e-13, "{}: area {a}", BOX_SIDES[side]);
    }
}

#[test]
fn cube_written_by_gmsh() {
    // cube.geo: an OpenCASCADE box, one physical surface per face, the volume "fluid"
    let a = read_msh_3d(&fixture("cube.msh")).unwrap();
    let b = read_msh_3d(&fixture("cube_binary.msh")).unwrap();
    same_up_to_printing(&a, &b);
    assert_eq!(a.dim, 3);
    assert!(a.periodic.is_empty());
    assert!(a.cells.len() > 100);
    let mesh = a.to_mesh().unwrap_or_else(|e| panic!("{e}"));
    check_unit_cube(&mesh);
    assert_eq!(mesh.facet_tags.len(), 6);
    // the binary file's exact coordinates give the same mesh
    check_unit_cube(&b.to_mesh().unwrap());
}

#[test]
fn periodic_cube_written_by_gmsh_pairs_every_periodic_facet() {
    // cube_periodic.geo: right = left + (1, 0, 0), back = front + (0, 1, 0)
    let a = read_msh_3d(&fixture("cube_periodic.msh")).unwrap();
    let b = read_msh_3d(&fixture("cube_periodic_binary.msh")).unwrap();
    same_up_to_printing(&a, &b);
    let surfaces: Vec<(i32, i32)> = a
        .periodic
        .iter()
        .filter(|l| l.dim == 2)
        .map(|l| (l.slave, l.master))
        .collect();
    assert_eq!(surfaces, [(2, 1), (4, 3)]);
    for mesh in [a.to_mesh().unwrap(), b.to_mesh().unwrap()] {
        check_unit_cube(&mesh);
        assert_eq!(mesh.periodic, [true, true, false]);
        let translations: Vec<[f64; 3]> = mesh
            .periodic_translations
            .iter()
            .map(|t| t.translation)
            .collect();
        assert_eq!(translations, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        let mut pairs = 0;
        for f in 0..mesh.facets.len() {
            let facet = &mesh.facets[f];
            if facet.cells[1] != u32::MAX {
                continue;
            }
            let name = mesh.facet_tag(f).unwrap().name.as_str();
            let Some(p) = facet.partner else {
                assert!(
                    name == "bottom" || name == "top",
                    "{name} facet {f} is unpaired"
                );
                assert!(mesh.is_exterior(f));
                continue;
            };
            assert!(name != "bottom" && name != "top");
            pairs += 1;
            // the partner is the translated copy, on the opposite side
            let (m, q) = (mesh.facet_midpoint(f), mesh.facet_midpoint(p as usize));
            let axis = if name == "left" || name == "right" {
                0
            } else {
                1
            };
            for k in 0..3 {
                let shift = if k == axis { 1.0 } else { 0.0 };
                assert!(((q[k] - m[k]).abs() - shift).abs() < 1e-12, "{m:?} {q:?}");
            }
            assert_eq!(mesh.facets[p as usize].partner, Some(f as u32));
            assert_eq!(mesh.facet_index(f), mesh.facet_index(p as usize));
        }
        assert!(pairs > 0);
        assert_eq!(mesh.num_facet_indices(), mesh.facets.len() - pairs / 2);
        // every cell has a neighbour across every facet but those on the bottom and top
        for c in 0..mesh.num_cells() {
            for j in 0..4 {
                let f = mesh.cell_facets[c][j] as usize;
                assert_eq!(mesh.neighbour(c, j).is_none(), mesh.is_exterior(f));
            }
        }
    }
}

#[test]
fn structured_cube_in_ascii_and_binary_is_mesh_cuboid() {
    let model = cube(2);
    let a = read(&model.ascii());
    assert_eq!(a, read(&model.binary(Order::Little)));
    assert_eq!(a, read(&model.binary(Order::Big)));
    assert_eq!(
        (a.points.len(), a.cells.len(), a.facets.len()),
        (27, 48, 48)
    );
    assert!(a.cell_tags.iter().all(|&t| t == CUBE_FLUID));
    let m = a.to_mesh().unwrap();
    check_unit_cube(&m);
    // the same vertices and tetrahedra as the structured generator's
    let s = cuboid([[0.0; 3], [1.0; 3]], [2, 2, 2], [false; 3]).unwrap();
    assert_eq!(m.vertices, s.vertices);
    assert_eq!(m.cells, s.cells);
    assert_eq!(m.facets.len(), s.facets.len());
    for (f, g) in m.facets.iter().zip(&s.facets) {
        assert_eq!(f.vertices, g.vertices);
        let name = |mesh: &Mesh<3, Tetrahedron>, t: Option<u32>| {
            t.map(|t| mesh.facet_tags[t as usize].name.clone())
        };
        assert_eq!(name(&m, f.tag), name(&s, g.tag));
    }
}

#[test]
fn left_handed_tetrahedra_are_turned() {
    let plain = cube(2);
    let mut flipped = plain.clone();
    let tets = flipped
        .element_blocks
        .iter_mut()
        .find(|b| b.etype == 4)
        .unwrap();
    tets.nodes.chunks_mut(4).for_each(|t| t.swap(2, 3));
    let (a, b) = (read(&plain.ascii()), read(&flipped.ascii()));
    assert_eq!(a.cells.len(), b.cells.len());
    for (x, y) in a.cells.iter().zip(&b.cells) {
        let (mut x, mut y) = (*x, *y);
        x.sort();
        y.sort();
        assert_eq!(x, y);
    }
    check_unit_cube(&b.to_mesh().unwrap());
}

fn with_block(model: &Model, block: ElementBlock) -> Model {
    let mut m = model.clone();
    m.element_blocks.push(block);
    m
}

/// The cube with extra nodes (tags 1000, 1001, …) in a second node block.
fn with_nodes(model: &Model, coords: &[[f64; 3]]) -> Model {
    let mut m = model.clone();
    m.node_blocks.push(msh_writer::NodeBlock {
        dim: 3,
        tag: 1,
        tags: (1000..1000 + coords.len() as u64).collect(),
        coords: coords.to_vec(),
    });
    m
}

/// One more element (tag 97, after cube(2)'s 48 triangles and 48 tetrahedra).
fn element(dim: i32, tag: i32, etype: i32, nodes: &[u64]) -> ElementBlock {
    ElementBlock {
        dim,
        tag,
        etype,
        tags: vec![97],
        nodes: nodes.to_vec(),
    }
}

#[test]
fn refuses_unsupported_element_types() {
    let base = cube(2);
    let cases = [
        (
            element(3, 1, 11, &[1, 2, 5, 14, 10, 11, 12, 13, 15, 16]),
            "cube.msh: $Elements: element type 11 (10-node second-order tetrahedron) is not \
             supported; pmflow reads linear triangles (2D meshes) and linear tetrahedra (3D \
             meshes)",
        ),
        (
            element(3, 1, 5, &[1, 2, 5, 4, 10, 11, 14, 13]),
            "cube.msh: $Elements: element type 5 (8-node hexahedron) is not supported",
        ),
        (
            // a second-order triangle on a physical surface
            element(2, 5, 9, &[1, 2, 5, 10, 11, 12]),
            "cube.msh: $Elements: element type 9 (6-node second-order triangle) is not supported",
        ),
        (
            element(2, 5, 3, &[1, 2, 5, 4]),
            "cube.msh: $Elements: element type 3 (4-node quadrangle) is not supported",
        ),
    ];
    for (block, message) in cases {
        let code = block.etype;
        let is = |e: &GmshError| matches!(e, GmshError::UnsupportedElement { code: c, .. } if *c == code);
        refused(&with_block(&base, block), is, message);
    }
    // lines are ignored in 3D, whatever their type; so are triangles of a surface in no
    // physical group
    let mut model = with_block(&base, element(1, 1, 8, &[1, 3, 2]));
    model.entities.push(msh_writer::Entity {
        dim: 1,
        tag: 1,
        physical: vec![],
        bounding: vec![],
    });
    model.entities.push(msh_writer::Entity {
        dim: 2,
        tag: 9,
        physical: vec![],
        bounding: vec![],
    });
    let mut quads = element(2, 9, 3, &[1, 2, 5, 4]);
    quads.tags = vec![98];
    let model = with_block(&model, quads);
    assert_eq!(read(&model.ascii()), read(&base.ascii()));
    // a 2D read of the cube refuses its tetrahedra; a 3D read of a square has no tetrahedra
    let e = from_bytes("cube.msh", &base.ascii()).unwrap_err();
    assert!(
        matches!(e, GmshError::UnsupportedElement { code: 4, .. }),
        "{e}"
    );
    let square = msh_writer::grid(2, 2, 1.0, 1.0, false);
    let e = refuse(&square.ascii());
    assert_eq!(
        e.to_string(),
        "cube.msh: $Elements: the mesh has no tetrahedra (element type 4)"
    );
}

#[test]
fn refuses_an_unnamed_physical_group() {
    for (dim, tag, name) in [(2, 6, "top"), (3, CUBE_FLUID, "fluid")] {
        let mut model = cube(2);
        model.physical_names.retain(|(_, _, n)| n != name);
        let is = |e: &GmshError| {
            matches!(e, GmshError::UnnamedPhysicalGroup { dim: d, tag: t, .. }
                if *d == dim && *t == tag)
        };
        let message = format!(
            "cube.msh: $PhysicalNames: physical group {tag} of dimension {dim} has no name"
        );
        refused(&model, is, &message);
    }
}

#[test]
fn refuses_degenerate_tetrahedra() {
    // the four corners of the bottom face: a flat tetrahedron
    let model = with_block(&cube(2), element(3, 1, 4, &[1, 3, 7, 9]));
    let is = |e: &GmshError| matches!(e, GmshError::DegenerateElement { element: 97, dim: 3, area, .. } if *area == 0.0);
    let message = "cube.msh: $Elements: tetrahedron 97 is degenerate (signed volume 0e0)";
    refused(&model, is, message);
    // nearly flat: |6 volume| = 1e-13 (longest edge)³
    let model = with_nodes(&cube(2), &[[0.5, 0.5, 1e-13]]);
    let model = with_block(&model, element(3, 1, 4, &[1, 3, 7, 1000]));
    let is = |e: &GmshError| matches!(e, GmshError::DegenerateElement { element: 97, .. });
    refused(
        &model,
        is,
        "cube.msh: $Elements: tetrahedron 97 is degenerate",
    );
}

#[test]
fn refuses_overlapping_tetrahedra_and_faces_of_three() {
    // tetrahedron 49 is (1, 2, 5, 14), its face (1, 2, 5) on the bottom; a new node inside it
    // makes a second tetrahedron on the same side of that face: an inverted (folded) cell
    let inside = with_nodes(&cube(2), &[[0.375, 0.25, 0.125]]);
    let model = with_block(&inside, element(3, 1, 4, &[1, 2, 5, 1000]));
    let message = "cube.msh: $Elements: tetrahedra 49 and 97 overlap: both lie on the same side \
                   of their face with nodes 1, 2 and 5";
    refused(
        &model,
        |e| matches!(e, GmshError::Malformed { .. }),
        message,
    );
    // one tetrahedron below the bottom face is fine (the face becomes interior) …
    let below = with_nodes(&cube(2), &[[0.375, 0.25, -0.1], [0.3, 0.2, -0.2]]);
    let one = with_block(&below, element(3, 1, 4, &[1, 2, 5, 1000]));
    let m = read(&one.ascii()).to_mesh().unwrap();
    assert!((m.measure() - 1.0 - 0.125 * 0.1 / 3.0).abs() < 1e-15);
    // … a second one makes three cells on it
    let mut second = element(3, 1, 4, &[1, 2, 5, 1001]);
    second.tags = vec![98];
    let is = |e: &GmshError| {
        matches!(
            e,
            GmshError::SharedFace {
                nodes: [1, 2, 5],
                count: 3,
                ..
            }
        )
    };
    let message = "cube.msh: $Elements: face with nodes 1, 2 and 5 is shared by 3 tetrahedra; a \
                   face may belong to at most two cells";
    refused(&with_block(&one, second), is, message);
}

#[test]
fn refuses_undefined_nodes_and_stray_triangles() {
    let model = with_block(&cube(2), element(3, 1, 4, &[1, 2, 5, 999]));
    let is = |e: &GmshError| matches!(e, GmshError::UndefinedNode { node: 999, .. });
    let message = "cube.msh: $Elements: element 97 uses node 999, which $Nodes does not define";
    refused(&model, is, message);
    let malformed = |e: &GmshError| matches!(e, GmshError::Malformed { .. });
    // a triangle of the bottom surface that is no face of the tetrahedra
    let model = with_block(&cube(2), element(2, 5, 2, &[1, 3, 9]));
    let message =
        "cube.msh: $Elements: triangle 97 (nodes 1, 3, 9) is not a face of any tetrahedron";
    refused(&model, malformed, message);
    // a face tagged twice
    let model = with_block(&cube(2), element(2, 5, 2, &[5, 2, 1]));
    let message =
        "cube.msh: $Elements: triangle 97 (nodes 5, 2, 1) repeats a face that is already tagged";
    refused(&model, malformed, message);
}

#[test]
fn refuses_other_versions() {
    for version in ["2.2", "4.0", "4.11"] {
        let mut model = cube(1);
        model.version = version.to_string();
        let message = format!("cube.msh: $MeshFormat: MSH version {version} is not supported");
        refused(&model, |e| matches!(e, GmshError::Version { .. }), &message);
    }
}
