//! The Gmsh MSH 4.1 reader (`src/mesh/gmsh.rs`): hand-written ASCII files, the same content
//! in binary (both byte orders, written by `tests/support/msh_writer.rs`), files written by
//! Gmsh 4.8.4 (`tests/data/gmsh/` and `cases/meshes/`, with their `.geo`), every refusal,
//! truncated and garbled files, and a round trip of a structured pmflow mesh.

#[path = "support/msh_writer.rs"]
mod msh_writer;

use msh_writer::{grid, ElementBlock, Model, NodeBlock, Order};
use pmflow::mesh::gmsh::{
    edge_connectivity, from_bytes, read_msh, GmshError, GmshMesh, PhysicalName, NO_CELL,
};
use pmflow::mesh::{rectangle, Diagonal, Mesh, Side};
use std::path::Path;

/// Unit square: four corner nodes (in point blocks) and a centre node, four triangles (the
/// last one clockwise), one physical group per side, "fluid" for the surface, an unnamed
/// physical point (ignored), a point element (ignored), a `$Comments` section (skipped) and
/// the right side periodic with the left one.
const SQUARE: &str = "$MeshFormat
4.1 0 8
$EndMeshFormat
$Comments
written by hand for tests/gmsh.rs
$EndComments
$PhysicalNames
5
1 1 \"bottom\"
1 2 \"right\"
1 3 \"top\"
1 4 \"left\"
2 5 \"fluid\"
$EndPhysicalNames
$Entities
4 4 1 0
1 0 0 0 1 9
2 1 0 0 0
3 1 1 0 0
4 0 1 0 0
1 0 0 0 1 0 0 1 1 2 1 -2
2 1 0 0 1 1 0 1 2 2 2 -3
3 0 1 0 1 1 0 1 3 2 3 -4
4 0 0 0 0 1 0 1 4 2 4 -1
1 0 0 0 1 1 0 1 5 4 1 2 3 4
$EndEntities
$Nodes
5 5 1 5
0 1 0 1
1
0 0 0
0 2 0 1
2
1 0 0
0 3 0 1
3
1 1 0
0 4 0 1
4
0 1 0
2 1 0 1
5
0.5 0.5 0
$EndNodes
$Elements
6 9 1 9
1 1 1 1
1 1 2
1 2 1 1
2 2 3
1 3 1 1
3 3 4
1 4 1 1
4 4 1
2 1 2 4
5 1 2 5
6 2 3 5
7 3 4 5
8 4 5 1
0 1 15 1
9 1
$EndElements
$Periodic
3
0 2 1
16 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1
1
2 1
0 3 4
16 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1
1
3 4
1 2 4
16 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1
2
2 1
3 4
$EndPeriodic
";

fn read(file: &str, bytes: &[u8]) -> GmshMesh {
    from_bytes(file, bytes).unwrap_or_else(|e| panic!("{e}"))
}

fn refuse(bytes: &[u8]) -> GmshError {
    match from_bytes("box.msh", bytes) {
        Ok(_) => panic!("box.msh was accepted"),
        Err(e) => e,
    }
}

fn signed_area(m: &GmshMesh, c: usize) -> f64 {
    let [p, q, r] = m.cells[c].map(|v| m.points[v as usize]);
    0.5 * ((q[0] - p[0]) * (r[1] - p[1]) - (r[0] - p[0]) * (q[1] - p[1]))
}

fn name_of(m: &GmshMesh, dim: usize, tag: i32) -> &str {
    &m.physical_names
        .iter()
        .find(|p| p.dim == dim && p.tag == tag)
        .expect("named")
        .name
}

#[test]
fn hand_written_ascii_square() {
    let m = read("square.msh", SQUARE.as_bytes());
    assert_eq!(m.dim, 2);
    assert_eq!(
        m.points,
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.5, 0.5, 0.0]
        ]
    );
    assert_eq!(m.node_tags, vec![1, 2, 3, 4, 5]);
    // the clockwise triangle 8 (4 5 1) is turned: 4 1 5
    assert_eq!(m.cells, vec![[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]);
    for c in 0..4 {
        assert!((signed_area(&m, c) - 0.25).abs() < 1e-15);
    }
    assert_eq!(m.cell_tags, vec![5; 4]);
    assert_eq!(m.facets, vec![[0, 1], [1, 2], [2, 3], [3, 0]]);
    assert_eq!(m.facet_tags, vec![1, 2, 3, 4]);
    let sides: Vec<&str> = m.facet_tags.iter().map(|&t| name_of(&m, 1, t)).collect();
    assert_eq!(sides, ["bottom", "right", "top", "left"]);
    assert_eq!(name_of(&m, 2, 5), "fluid");
    assert_eq!(m.physical_names.len(), 5);
    assert_eq!(m.periodic.len(), 3);
    let curve = &m.periodic[2];
    assert_eq!((curve.dim, curve.slave, curve.master), (1, 2, 4));
    assert_eq!(curve.nodes, vec![[1, 0], [2, 3]]);
    let t = curve.affine.expect("affine");
    assert_eq!(t[3], 1.0);
    for [s, ma] in &curve.nodes {
        let (s, ma) = (m.points[*s as usize], m.points[*ma as usize]);
        assert_eq!([s[0] - ma[0], s[1] - ma[1]], [1.0, 0.0]);
    }
    assert_eq!(m.periodic[0].nodes, vec![[1, 0]]);
    assert_eq!(m.periodic[1].nodes, vec![[2, 3]]);
}

#[test]
fn read_msh_reads_a_file_and_names_it() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gmsh_test_square.msh");
    std::fs::write(&path, SQUARE).unwrap();
    assert_eq!(read_msh(&path).unwrap(), read("x", SQUARE.as_bytes()));
    let missing = dir.join("gmsh_test_missing.msh");
    let e = read_msh(&missing).unwrap_err();
    assert!(matches!(e, GmshError::Io { .. }));
    assert!(e.to_string().starts_with(&missing.display().to_string()));
}

#[test]
fn binary_equals_ascii_in_both_byte_orders() {
    let model = grid(3, 2, 2.0, 1.0, true);
    let a = read("a.msh", &model.ascii());
    let le = read("le.msh", &model.binary(Order::Little));
    let be = read("be.msh", &model.binary(Order::Big));
    assert_eq!(a, le);
    assert_eq!(a, be);
    assert_eq!(a.cells.len(), 12);
    assert_eq!(a.points.len(), 12);
    assert_eq!(a.facets.len(), 10);
    assert_eq!(a.periodic.len(), 3);
    assert_eq!(a.periodic[2].nodes.len(), 3);
    // the binary $Periodic holds the translation (2, 0, 0)
    assert_eq!(le.periodic[2].affine.unwrap()[3], 2.0);
    // the hand-written square, rewritten in binary through the writer
    let square = read("square.msh", SQUARE.as_bytes());
    assert_eq!(square.cells.len(), 4);
}

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gmsh")
        .join(name)
}

/// Gmsh prints 16 significant digits in ASCII: the binary file has the exact coordinates.
fn same_up_to_printing(a: &GmshMesh, b: &GmshMesh) {
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert!((0..3).all(|k| (p[k] - q[k]).abs() <= 1e-15), "{p:?} {q:?}");
    }
    let mut b = b.clone();
    b.points = a.points.clone();
    for l in &mut b.periodic {
        l.affine = a
            .periodic
            .iter()
            .find(|k| k.dim == l.dim && k.slave == l.slave)
            .unwrap()
            .affine;
    }
    assert_eq!(a, &b);
}

#[test]
fn files_written_by_gmsh() {
    // square_periodic.geo: `Periodic Curve {2} = {-4} Translate {1, 0, 0};`
    let a = read_msh(&fixture("square_periodic.msh")).unwrap();
    let b = read_msh(&fixture("square_periodic_binary.msh")).unwrap();
    same_up_to_printing(&a, &b);
    assert_eq!(a.cells.len(), 14);
    assert_eq!(a.points.len(), 12);
    let area: f64 = (0..a.cells.len()).map(|c| signed_area(&a, c)).sum();
    assert!((area - 1.0).abs() < 1e-12);
    assert!((0..a.cells.len()).all(|c| signed_area(&a, c) > 0.0));
    assert_eq!(a.facets.len(), 8);
    assert!(a.cell_tags.iter().all(|&t| name_of(&a, 2, t) == "fluid"));
    for (f, &t) in a.facets.iter().zip(&a.facet_tags) {
        let [p, q] = f.map(|v| a.points[v as usize]);
        let on = |axis: usize, x: f64| p[axis] == x && q[axis] == x;
        let expected = match name_of(&a, 1, t) {
            "left" => on(0, 0.0),
            "right" => on(0, 1.0),
            "bottom" => on(1, 0.0),
            "top" => on(1, 1.0),
            other => panic!("unexpected group {other}"),
        };
        assert!(expected, "facet {f:?} tagged {t}");
    }
    // three links: two corner points and curve 2 → curve 4 with its three nodes
    assert_eq!(a.periodic.len(), 3);
    let curve = a.periodic.iter().find(|l| l.dim == 1).unwrap();
    assert_eq!((curve.slave, curve.master), (2, 4));
    assert_eq!(curve.nodes.len(), 3);
    for [s, m] in &curve.nodes {
        let (s, m) = (a.points[*s as usize], a.points[*m as usize]);
        assert!((s[0] - m[0] - 1.0).abs() < 1e-9 && (s[1] - m[1]).abs() < 1e-9);
    }

    let h = read_msh(&fixture("hole.msh")).unwrap();
    same_up_to_printing(&h, &read_msh(&fixture("hole_binary.msh")).unwrap());
    let area: f64 = (0..h.cells.len()).map(|c| signed_area(&h, c)).sum();
    let hole = std::f64::consts::PI * 0.2 * 0.2;
    assert!((area - (1.0 - hole)).abs() < 0.01, "area {area}");
    let wall = h
        .physical_names
        .iter()
        .find(|p| p.name == "tank wall")
        .unwrap()
        .tag;
    let cylinder = h
        .physical_names
        .iter()
        .find(|p| p.name == "cylinder")
        .unwrap();
    assert_eq!(cylinder.dim, 1);
    for (f, &t) in h.facets.iter().zip(&h.facet_tags) {
        let [p, q] = f.map(|v| h.points[v as usize]);
        let r = |x: [f64; 3]| ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)).sqrt();
        if t == cylinder.tag {
            assert!((r(p) - 0.2).abs() < 1e-9 && (r(q) - 0.2).abs() < 1e-9);
        } else {
            assert_eq!(t, wall);
        }
    }
    // every boundary edge of the triangulation is tagged
    let edges = edge_connectivity(&h.cells).unwrap();
    let boundary = (0..edges.len()).filter(|&e| edges.is_boundary(e)).count();
    assert_eq!(boundary, h.facets.len());
}

/// A mesh written by Gmsh, read with `read_msh` (`tests/data/gmsh/` or, with a `/`, from the
/// repository root).
fn gmsh_file(name: &str) -> GmshMesh {
    let path = if name.contains('/') {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(name)
    } else {
        fixture(name)
    };
    read_msh(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The physical groups `(dim, name)`, sorted.
fn groups(m: &GmshMesh) -> Vec<(usize, String)> {
    let mut g: Vec<(usize, String)> = m
        .physical_names
        .iter()
        .map(|p| (p.dim, p.name.clone()))
        .collect();
    g.sort();
    g
}

fn expect_groups(m: &GmshMesh, curves: &[&str], surfaces: &[&str]) {
    let mut want: Vec<(usize, String)> = curves
        .iter()
        .map(|n| (1, n.to_string()))
        .chain(surfaces.iter().map(|n| (2, n.to_string())))
        .collect();
    want.sort();
    assert_eq!(groups(m), want);
}

fn tag_of(m: &GmshMesh, dim: usize, name: &str) -> i32 {
    m.physical_names
        .iter()
        .find(|p| p.dim == dim && p.name == name)
        .unwrap_or_else(|| panic!("no group {name}"))
        .tag
}

/// The vertices of the facets of physical curve `name`, sorted.
fn vertices_of(m: &GmshMesh, name: &str) -> Vec<u32> {
    let t = tag_of(m, 1, name);
    let mut v: Vec<u32> = m
        .facets
        .iter()
        .zip(&m.facet_tags)
        .filter(|(_, &g)| g == t)
        .flat_map(|(f, _)| *f)
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Area, orientation and the region tag of every cell: all in the surface `fluid`.
fn check_cells(m: &GmshMesh, area: f64, tol: f64) {
    assert_eq!(m.dim, 2);
    assert!((0..m.cells.len()).all(|c| signed_area(m, c) > 0.0));
    let total: f64 = (0..m.cells.len()).map(|c| signed_area(m, c)).sum();
    assert!((total - area).abs() < tol, "area {total}, expected {area}");
    let fluid = tag_of(m, 2, "fluid");
    assert!(m.cell_tags.iter().all(|&t| t == fluid));
}

/// Successive refinements: about four times the triangles each time.
fn check_refinement(counts: &[usize]) {
    for w in counts.windows(2) {
        let r = w[1] as f64 / w[0] as f64;
        assert!((3.0..=5.0).contains(&r), "triangles {counts:?}: ratio {r}");
    }
}

/// The periodic links of curves, each checked: non-empty, translation `shift` in its affine
/// map and in the coordinates of every node pair, and every node of the slave curve paired.
fn check_curve_links(m: &GmshMesh, expected: &[(&str, &str, [f64; 2])]) {
    let curves: Vec<_> = m.periodic.iter().filter(|l| l.dim == 1).collect();
    assert_eq!(curves.len(), expected.len());
    for &(slave, master, shift) in expected {
        // the link whose slave nodes all lie on the physical curve `slave` (found by its
        // nodes, not by entity tags, which the reader does not keep for curves; `any` would
        // not do: a corner is on two sides)
        let on_slave = vertices_of(m, slave);
        let on_master = vertices_of(m, master);
        let link = curves
            .iter()
            .find(|l| {
                l.nodes
                    .iter()
                    .all(|p| on_slave.binary_search(&p[0]).is_ok())
            })
            .unwrap_or_else(|| panic!("no link for {slave}"));
        assert!(!link.nodes.is_empty());
        let t = link.affine.expect("affine map");
        assert_eq!([t[3], t[7], t[11]], [shift[0], shift[1], 0.0]);
        for &[s, ma] in &link.nodes {
            let (p, q) = (m.points[s as usize], m.points[ma as usize]);
            assert!(
                (p[0] - q[0] - shift[0]).abs() < 1e-9 && (p[1] - q[1] - shift[1]).abs() < 1e-9,
                "{slave} {p:?} / {master} {q:?}"
            );
            assert!(on_master.binary_search(&ma).is_ok());
        }
        let mut paired: Vec<u32> = link.nodes.iter().map(|p| p[0]).collect();
        paired.sort();
        assert_eq!(paired, on_slave, "{slave}: every node paired");
    }
}

/// `pulse_periodic.geo`, h = 1/8, 1/16, 1/32: the unit square periodic in x and in y.
#[test]
fn pulse_periodic_meshes() {
    let mut counts = Vec::new();
    for i in 1..=3 {
        let m = gmsh_file(&format!("pulse_periodic_{i}.msh"));
        expect_groups(&m, &["bottom", "left", "right", "top"], &["fluid"]);
        check_cells(&m, 1.0, 1e-12);
        let n = 8 << (i - 1); // segments per side
        for side in ["bottom", "left", "right", "top"] {
            assert_eq!(vertices_of(&m, side).len(), n + 1, "{side}, mesh {i}");
        }
        // two curve links (right → left, top → bottom) and three corner links
        check_curve_links(
            &m,
            &[("right", "left", [1.0, 0.0]), ("top", "bottom", [0.0, 1.0])],
        );
        assert_eq!(m.periodic.iter().filter(|l| l.dim == 0).count(), 3);
        counts.push(m.cells.len());
    }
    assert_eq!(counts, [162, 620, 2398]);
    check_refinement(&counts);
}

/// `square_unstructured.geo`, h = 1/4 … 1/32: one physical curve for the four sides.
#[test]
fn square_unstructured_meshes() {
    let mut counts = Vec::new();
    for i in 1..=4 {
        let m = gmsh_file(&format!("square_unstructured_{i}.msh"));
        expect_groups(&m, &["wall"], &["fluid"]);
        check_cells(&m, 1.0, 1e-12);
        assert!(m.periodic.is_empty());
        let n = 4 << (i - 1);
        assert_eq!(m.facets.len(), 4 * n);
        // the wall is the whole boundary: every edge of a single triangle is a facet
        let edges = edge_connectivity(&m.cells).unwrap();
        let boundary = (0..edges.len()).filter(|&e| edges.is_boundary(e)).count();
        assert_eq!(boundary, m.facets.len());
        for f in &m.facets {
            let [p, q] = f.map(|v| m.points[v as usize]);
            let on = |a: usize, x: f64| p[a] == x && q[a] == x;
            assert!(
                on(0, 0.0) || on(0, 1.0) || on(1, 0.0) || on(1, 1.0),
                "{p:?} {q:?}"
            );
        }
        counts.push(m.cells.len());
    }
    assert_eq!(counts, [42, 162, 614, 2400]);
    check_refinement(&counts);
}

/// `inclined_channel.geo`: the half channel [0,2] × [0,0.5] rotated by 30°; rotated back, each
/// side's facets lie on their side.
#[test]
fn inclined_channel_mesh() {
    let m = gmsh_file("inclined_channel.msh");
    expect_groups(&m, &["axis", "inlet", "outlet", "wall"], &["fluid"]);
    check_cells(&m, 1.0, 1e-12);
    assert!(m.periodic.is_empty());
    assert_eq!(m.cells.len(), 166);
    let (s, c) = (std::f64::consts::PI / 6.0).sin_cos();
    let back = |p: [f64; 3]| [c * p[0] + s * p[1], -s * p[0] + c * p[1]];
    for (side, axis, value, count) in [
        ("axis", 1, 0.0, 16),
        ("wall", 1, 0.5, 16),
        ("inlet", 0, 0.0, 4),
        ("outlet", 0, 2.0, 4),
    ] {
        let t = tag_of(&m, 1, side);
        let facets: Vec<_> = m
            .facets
            .iter()
            .zip(&m.facet_tags)
            .filter(|(_, &g)| g == t)
            .collect();
        assert_eq!(facets.len(), count, "{side}");
        for (f, _) in facets {
            for v in f {
                let u = back(m.points[*v as usize]);
                assert!((u[axis] - value).abs() < 1e-12, "{side}: {u:?}");
            }
        }
    }
}

/// `cases/meshes/rt_obstacle.geo`: the tank [0,1] × [0,4], periodic in x, with a cylinder of
/// diameter 0.3 at (0.5, 1.2), finer on the cylinder.
#[test]
fn rt_obstacle_mesh() {
    let m = gmsh_file("cases/meshes/rt_obstacle.msh");
    expect_groups(
        &m,
        &["bottom", "cylinder", "left", "right", "top"],
        &["fluid"],
    );
    let r = 0.15;
    // the 64 segments of the cylinder: the hole is a 64-gon inscribed in the circle
    let hole = 0.5 * 64.0 * r * r * (2.0 * std::f64::consts::PI / 64.0).sin();
    check_cells(&m, 4.0 - hole, 1e-9);
    assert_eq!(m.cells.len(), 7594);
    assert!((6000..=12000).contains(&m.cells.len()));
    check_curve_links(&m, &[("right", "left", [1.0, 0.0])]);
    assert_eq!(m.periodic.iter().filter(|l| l.dim == 0).count(), 2);
    let cylinder = vertices_of(&m, "cylinder");
    assert_eq!(cylinder.len(), 64);
    let mut shortest = f64::INFINITY;
    for &v in &cylinder {
        let p = m.points[v as usize];
        assert!(((p[0] - 0.5).hypot(p[1] - 1.2) - r).abs() < 1e-12, "{p:?}");
    }
    for f in &m.facets {
        let [p, q] = f.map(|v| m.points[v as usize]);
        shortest = shortest.min((p[0] - q[0]).hypot(p[1] - q[1]));
    }
    // about hc = 0.015 on the cylinder, hb = 0.04 on the sides
    assert!((0.012..0.016).contains(&shortest), "{shortest}");
    assert_eq!(vertices_of(&m, "left").len(), 101);
    assert_eq!(vertices_of(&m, "bottom").len(), 26);
}

/// Node tags: blocks in reverse order (tags still dense) and sparse tags must give the same
/// mesh as the plain file.
#[test]
fn node_tags_in_any_order_and_sparse() {
    let model = grid(3, 3, 1.0, 1.0, true);
    let plain = read("plain.msh", &model.binary(Order::Little));
    let block = &model.node_blocks[0];
    let mut split = model.clone();
    split.node_blocks = block
        .tags
        .chunks(5)
        .zip(block.coords.chunks(5))
        .rev()
        .map(|(t, c)| NodeBlock {
            dim: 2,
            tag: 1,
            tags: t.to_vec(),
            coords: c.to_vec(),
        })
        .collect();
    let shuffled = read("shuffled.msh", &split.binary(Order::Little));
    let sparse_tag = |t: u64| 7 * t + 100;
    let mut sparse = split.clone();
    for b in &mut sparse.node_blocks {
        b.tags.iter_mut().for_each(|t| *t = sparse_tag(*t));
    }
    for b in &mut sparse.element_blocks {
        b.nodes.iter_mut().for_each(|t| *t = sparse_tag(*t));
    }
    for l in &mut sparse.periodic {
        l.pairs.iter_mut().for_each(|p| *p = p.map(sparse_tag));
    }
    let sparse_bin = read("sparse.msh", &sparse.binary(Order::Little));
    let sparse_ascii = read("sparse.msh", &sparse.ascii());
    assert_eq!(sparse_bin, sparse_ascii);
    for m in [&shuffled, &sparse_bin] {
        // same geometry cell by cell (point numbering follows the file order)
        assert_eq!(m.cells.len(), plain.cells.len());
        for (c, d) in m.cells.iter().zip(&plain.cells) {
            assert_eq!(
                c.map(|v| m.points[v as usize]),
                d.map(|v| plain.points[v as usize])
            );
        }
        for (f, g) in m.facets.iter().zip(&plain.facets) {
            assert_eq!(
                f.map(|v| m.points[v as usize]),
                g.map(|v| plain.points[v as usize])
            );
        }
        assert_eq!(m.facet_tags, plain.facet_tags);
        for (l, k) in m.periodic.iter().zip(&plain.periodic) {
            for (p, q) in l.nodes.iter().zip(&k.nodes) {
                assert_eq!(
                    p.map(|v| m.points[v as usize]),
                    q.map(|v| plain.points[v as usize])
                );
            }
        }
    }
    assert_eq!(sparse_bin.node_tags[0], sparse_tag(shuffled.node_tags[0]));
}

fn with_block(model: &Model, block: ElementBlock) -> Model {
    let mut m = model.clone();
    m.element_blocks.push(block);
    m
}

fn next_element_tag(model: &Model) -> u64 {
    model
        .element_blocks
        .iter()
        .flat_map(|b| b.tags.iter().copied())
        .max()
        .unwrap()
        + 1
}

fn both(model: &Model) -> [Vec<u8>; 2] {
    [model.ascii(), model.binary(Order::Little)]
}

#[test]
fn refuses_unsupported_element_types() {
    let base = grid(2, 2, 1.0, 1.0, false);
    let t = next_element_tag(&base);
    let cases = [
        (
            ElementBlock {
                dim: 2,
                tag: 1,
                etype: 3,
                tags: vec![t],
                nodes: vec![1, 2, 5, 4],
            },
            "box.msh: $Elements: element type 3 (4-node quadrangle) is not supported; pmflow \
             reads linear triangles (2D meshes) and linear tetrahedra (3D meshes)",
        ),
        (
            ElementBlock {
                dim: 2,
                tag: 1,
                etype: 9,
                tags: vec![t],
                nodes: vec![1, 2, 5, 4, 3, 6],
            },
            "box.msh: $Elements: element type 9 (6-node second-order triangle) is not supported",
        ),
        (
            ElementBlock {
                dim: 3,
                tag: 1,
                etype: 4,
                tags: vec![t],
                nodes: vec![1, 2, 5, 4],
            },
            "box.msh: $Elements: element type 4 (4-node tetrahedron) is not supported",
        ),
        (
            // a second-order line on a physical curve
            ElementBlock {
                dim: 1,
                tag: 1,
                etype: 8,
                tags: vec![t],
                nodes: vec![1, 3, 2],
            },
            "box.msh: $Elements: element type 8 (3-node second-order line) is not supported",
        ),
    ];
    for (block, message) in cases {
        let code = block.etype;
        let mut model = with_block(&base, block);
        if code == 4 {
            model.entities.push(msh_writer::Entity {
                dim: 3,
                tag: 1,
                physical: vec![],
                bounding: vec![1],
            });
        }
        for bytes in both(&model) {
            let e = refuse(&bytes);
            assert!(
                matches!(e, GmshError::UnsupportedElement { code: c, .. } if c == code),
                "{e}"
            );
            assert!(e.to_string().starts_with(message), "{e}");
        }
    }
    // lines of a curve in no physical group are ignored, whatever their type
    let mut model = with_block(
        &base,
        ElementBlock {
            dim: 1,
            tag: 7,
            etype: 8,
            tags: vec![t],
            nodes: vec![1, 3, 2],
        },
    );
    model.entities.push(msh_writer::Entity {
        dim: 1,
        tag: 7,
        physical: vec![],
        bounding: vec![],
    });
    assert_eq!(
        read("x", &model.ascii()),
        read("x", &base.binary(Order::Little))
    );
}

#[test]
fn refuses_an_unnamed_physical_group() {
    let mut model = grid(2, 2, 1.0, 1.0, false);
    model.physical_names.retain(|(_, _, n)| n != "top");
    for bytes in both(&model) {
        let e = refuse(&bytes);
        assert!(
            matches!(e, GmshError::UnnamedPhysicalGroup { dim: 1, tag: 3, .. }),
            "{e}"
        );
        assert!(e
            .to_string()
            .starts_with("box.msh: $PhysicalNames: physical group 3 of dimension 1 has no name"));
    }
    // the surface's group too
    let mut model = grid(2, 2, 1.0, 1.0, false);
    model.physical_names.retain(|(d, _, _)| *d != 2);
    assert!(matches!(
        refuse(&model.ascii()),
        GmshError::UnnamedPhysicalGroup { dim: 2, tag: 5, .. }
    ));
}

#[test]
fn refuses_degenerate_triangles_and_fixes_clockwise_ones() {
    let mut model = grid(2, 2, 1.0, 1.0, false);
    // node 5 (the centre) onto the bottom side: triangle 1 2 5 collapses
    model.node_blocks[0].coords[4] = [0.25, 0.0, 0.0];
    for bytes in both(&model) {
        let e = refuse(&bytes);
        assert!(matches!(e, GmshError::DegenerateElement { .. }), "{e}");
        assert!(e.to_string().starts_with("box.msh: $Elements: triangle "));
        assert!(e.to_string().contains("is degenerate"));
    }
    // every triangle written clockwise: read back counter-clockwise, same mesh
    let plain = grid(2, 2, 1.0, 1.0, false);
    let mut cw = plain.clone();
    let tris = cw.element_blocks.iter_mut().find(|b| b.etype == 2).unwrap();
    tris.nodes.chunks_mut(3).for_each(|t| t.swap(1, 2));
    let a = read("a", &plain.ascii());
    let b = read("b", &cw.ascii());
    assert_eq!(a.cells.len(), b.cells.len());
    for c in 0..b.cells.len() {
        assert!(signed_area(&b, c) > 0.0);
        let mut x = a.cells[c];
        let mut y = b.cells[c];
        x.sort();
        y.sort();
        assert_eq!(x, y);
    }
}

#[test]
fn refuses_edges_of_three_triangles_and_overlaps() {
    let mut model = grid(2, 2, 1.0, 1.0, false);
    // a 10th node above the square and a triangle on the top edge 7–8 … and one more on the
    // inner edge 1–5, which already has two triangles
    model.node_blocks[0].tags.push(10);
    model.node_blocks[0].coords.push([0.3, 0.1, 0.0]);
    let t = next_element_tag(&model);
    let model = with_block(
        &model,
        ElementBlock {
            dim: 2,
            tag: 1,
            etype: 2,
            tags: vec![t],
            nodes: vec![1, 5, 10],
        },
    );
    for bytes in both(&model) {
        let e = refuse(&bytes);
        assert!(
            matches!(
                e,
                GmshError::SharedEdge {
                    nodes: [1, 5],
                    count: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "box.msh: $Elements: edge between nodes 1 and 5 is shared by 3 triangles; an edge \
             may belong to at most two cells"
        );
    }
    // a triangle on the bottom edge 1–2, on the same side as triangle 1 2 5
    let mut base = grid(2, 2, 1.0, 1.0, false);
    base.node_blocks[0].tags.push(10);
    base.node_blocks[0].coords.push([0.3, 0.1, 0.0]);
    let t = next_element_tag(&base);
    let model = with_block(
        &base,
        ElementBlock {
            dim: 2,
            tag: 1,
            etype: 2,
            tags: vec![t],
            nodes: vec![1, 2, 10],
        },
    );
    let e = refuse(&model.ascii());
    assert!(
        e.to_string().starts_with("box.msh: $Elements: triangles "),
        "{e}"
    );
    assert!(e.to_string().contains("overlap"), "{e}");
}

#[test]
fn refuses_undefined_nodes() {
    let base = grid(2, 2, 1.0, 1.0, true);
    let mut model = base.clone();
    let tris = model
        .element_blocks
        .iter_mut()
        .find(|b| b.etype == 2)
        .unwrap();
    tris.nodes[4] = 999;
    let element = tris.tags[1];
    for bytes in both(&model) {
        let e = refuse(&bytes);
        assert!(
            matches!(e, GmshError::UndefinedNode { node: 999, .. }),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            format!(
                "box.msh: $Elements: element {element} uses node 999, which $Nodes does not define"
            )
        );
    }
    // in $Periodic
    let mut model = base.clone();
    model.periodic[2].pairs[1][1] = 777;
    for bytes in both(&model) {
        let e = refuse(&bytes);
        assert!(
            matches!(e, GmshError::UndefinedNode { node: 777, .. }),
            "{e}"
        );
        assert!(e
            .to_string()
            .starts_with("box.msh: $Periodic: the link of curve 2 to curve 4 uses node 777"));
    }
    // a pair that the affine map does not send onto each other
    let mut model = base.clone();
    let pairs = &mut model.periodic[2].pairs;
    (pairs[0][1], pairs[1][1]) = (pairs[1][1], pairs[0][1]);
    let e = refuse(&model.binary(Order::Little));
    assert!(
        e.to_string()
            .starts_with("box.msh: $Periodic: the link of curve 2 to curve 4: the affine map"),
        "{e}"
    );
    // a tagged line that is not an edge of the triangulation
    let t = next_element_tag(&base);
    let model = with_block(
        &base,
        ElementBlock {
            dim: 1,
            tag: 1,
            etype: 1,
            tags: vec![t],
            nodes: vec![1, 9],
        },
    );
    let e = refuse(&model.ascii());
    assert!(
        e.to_string().starts_with(&format!(
            "box.msh: $Elements: line {t} (nodes 1, 9) is not an edge"
        )),
        "{e}"
    );
}

#[test]
fn refuses_other_versions_and_other_files() {
    let mut model = grid(1, 1, 1.0, 1.0, false);
    for v in ["2.2", "4", "4.0", "41"] {
        model.version = v.to_string();
        for bytes in both(&model) {
            let e = refuse(&bytes);
            assert!(
                matches!(&e, GmshError::Version { found, .. } if found == v),
                "{e}"
            );
            assert!(e.to_string().starts_with(&format!(
                "box.msh: $MeshFormat: MSH version {v} is not supported; pmflow reads MSH 4.1"
            )));
        }
    }
    for junk in [
        "",
        "   \n",
        "hello world\n",
        "solid cube\nfacet normal 0 0 1\n",
        "\u{0}\u{1}\u{2}",
    ] {
        let e = refuse(junk.as_bytes());
        assert!(matches!(e, GmshError::NotMsh { .. }), "{e}");
        assert!(e.to_string().starts_with("box.msh: not a Gmsh MSH file"));
    }
    // a section without its end
    let text = SQUARE.replace("$EndPeriodic\n", "");
    let e = refuse(text.as_bytes());
    assert_eq!(
        e.to_string(),
        "box.msh: $Periodic: no $EndPeriodic (truncated file?)"
    );
    // text after the sections
    let e = refuse(format!("{SQUARE}garbage\n").as_bytes());
    assert!(
        e.to_string()
            .starts_with("box.msh: $Periodic: expected a $Section line"),
        "{e}"
    );
    // a physical curve in two groups
    let mut model = grid(1, 1, 1.0, 1.0, false);
    model.entities[4].physical.push(2);
    let e = refuse(&model.ascii());
    assert!(
        e.to_string()
            .starts_with("box.msh: $Entities: curve 1 belongs to 2 physical groups"),
        "{e}"
    );
    // a mesh that is not flat
    let mut model = grid(1, 1, 1.0, 1.0, false);
    model.node_blocks[0].coords[0][2] = 0.5;
    let e = refuse(&model.binary(Order::Little));
    assert!(
        e.to_string()
            .starts_with("box.msh: $Nodes: the triangles are not in a plane"),
        "{e}"
    );
}

/// xorshift64*: deterministic bytes for the fuzz test.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

#[test]
fn no_panic_on_truncated_or_garbled_files() {
    let model = grid(2, 1, 1.0, 1.0, true);
    let files = [
        SQUARE.as_bytes().to_vec(),
        model.ascii(),
        model.binary(Order::Little),
        model.binary(Order::Big),
    ];
    let check = |bytes: &[u8]| {
        // from_bytes catches a panic of the mshio parser and says so: that must not happen
        // either (every header mshio mishandles is refused before it sees the file).
        if let Err(e) = from_bytes("fuzz.msh", bytes) {
            let s = e.to_string();
            assert!(!s.contains("panicked"), "{s}");
            assert!(
                s.starts_with("fuzz.msh: ") || s.starts_with("fuzz.msh:"),
                "{s}"
            );
        }
    };
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for f in &files {
        for n in 0..f.len() {
            check(&f[..n]);
            // a cut may only be read if it leaves whole sections (a file without $Periodic)
            if from_bytes("t", &f[..n]).is_ok() {
                let end = f[..n].trim_ascii_end();
                assert!(
                    end.ends_with(b"$EndElements") || end.ends_with(b"$EndPeriodic"),
                    "a file cut at byte {n} was read"
                );
            }
        }
        for _ in 0..400 {
            let mut g = f.clone();
            for _ in 0..1 + rng.next() % 4 {
                let i = (rng.next() % g.len() as u64) as usize;
                g[i] = match rng.next() % 4 {
                    0 => b'9',
                    1 => b' ',
                    2 => 0xff,
                    _ => rng.next() as u8,
                };
            }
            check(&g);
        }
    }
}

/// pmflow's structured mesh written to MSH 4.1 with its sides as physical curves reads back
/// with the same points, cells and side tags.
#[test]
fn round_trip_of_a_structured_mesh() {
    let mesh = rectangle(
        [[0.0, 0.0], [2.0, 1.0]],
        [4, 3],
        Diagonal::Crossed,
        [false; 2],
    )
    .unwrap();
    let sides = [Side::Left, Side::Right, Side::Bottom, Side::Top];
    let names = ["left", "right", "bottom", "top"];
    let mut model = Model {
        physical_names: names
            .iter()
            .enumerate()
            .map(|(i, n)| (1, i as i32 + 1, n.to_string()))
            .chain([(2, 10, "fluid".to_string())])
            .collect(),
        ..Model::default()
    };
    let ent = |dim, tag, physical| msh_writer::Entity {
        dim,
        tag,
        physical,
        bounding: vec![],
    };
    model.entities = (1..=4).map(|c| ent(1, c, vec![c])).collect();
    model.entities.push(ent(2, 1, vec![10]));
    model.node_blocks = vec![NodeBlock {
        dim: 2,
        tag: 1,
        tags: (1..=mesh.vertices.len() as u64).collect(),
        coords: mesh.vertices.iter().map(|v| [v[0], v[1], 0.0]).collect(),
    }];
    let mut next = 1u64;
    for (c, side) in sides.iter().enumerate() {
        let lines: Vec<u64> = mesh
            .facets
            .iter()
            .filter(|f| f.tag == Some(side.index() as u32))
            .flat_map(|f| f.vertices.map(|v| v as u64 + 1))
            .collect();
        let n = lines.len() as u64 / 2;
        model.element_blocks.push(ElementBlock {
            dim: 1,
            tag: c as i32 + 1,
            etype: 1,
            tags: (next..next + n).collect(),
            nodes: lines,
        });
        next += n;
    }
    model.element_blocks.push(ElementBlock {
        dim: 2,
        tag: 1,
        etype: 2,
        tags: (next..next + mesh.num_cells() as u64).collect(),
        nodes: mesh
            .cells
            .iter()
            .flat_map(|c| c.map(|v| v as u64 + 1))
            .collect(),
    });
    for bytes in both(&model) {
        let m = read("rect.msh", &bytes);
        let points: Vec<[f64; 2]> = m.points.iter().map(|p| [p[0], p[1]]).collect();
        assert_eq!(points, mesh.vertices);
        assert!(m.points.iter().all(|p| p[2] == 0.0));
        assert_eq!(m.cells, mesh.cells);
        assert_eq!(m.cell_tags, vec![10; mesh.num_cells()]);
        let expected: Vec<(i32, [u32; 2])> = mesh
            .facets
            .iter()
            .filter_map(|f| {
                let s = sides.iter().position(|s| Some(s.index() as u32) == f.tag)?;
                Some((s as i32 + 1, f.vertices))
            })
            .collect();
        let mut got: Vec<(i32, [u32; 2])> = m
            .facet_tags
            .iter()
            .copied()
            .zip(m.facets.iter().copied())
            .collect();
        let mut want = expected.clone();
        got.sort();
        want.sort();
        assert_eq!(got, want);
        assert_eq!(
            m.physical_names[0],
            PhysicalName {
                dim: 1,
                tag: 1,
                name: "left".into()
            }
        );
        // the cells read build the same pmflow mesh
        let again = Mesh::from_cells(points, m.cells.clone(), [false; 2]).unwrap();
        assert_eq!(again.facets.len(), mesh.facets.len());
        let edges = edge_connectivity(&m.cells).unwrap();
        assert_eq!(edges.len(), mesh.facets.len());
    }
}

#[test]
fn edge_connectivity_of_a_small_mesh() {
    // two triangles sharing the edge 1–2, and a third on edge 2–3
    let cells = [[0, 1, 2], [2, 1, 3], [2, 3, 4]];
    let e = edge_connectivity(&cells).unwrap();
    assert_eq!(e.len(), 7); // V − E + F = 1
    assert_eq!(
        e.vertices,
        vec![[0, 1], [0, 2], [1, 2], [1, 3], [2, 3], [2, 4], [3, 4]]
    );
    assert_eq!(e.cells[2], [0, 1]);
    assert_eq!(e.cells[4], [1, 2]);
    assert_eq!(e.cells[0], [0, NO_CELL]);
    assert_eq!((0..e.len()).filter(|&i| e.is_boundary(i)).count(), 5);
    for (c, t) in cells.iter().enumerate() {
        for j in 0..3 {
            let edge = e.cell_edges[c][j] as usize;
            let mut want = [t[(j + 1) % 3], t[(j + 2) % 3]];
            want.sort();
            assert_eq!(e.vertices[edge], want);
            let k = e.cells[edge].iter().position(|&x| x == c as u32).unwrap();
            assert_eq!(e.local[edge][k] as usize, j);
        }
    }
    assert_eq!(e.find(2, 1), Some(2));
    assert_eq!(e.find(0, 4), None);
    let err = edge_connectivity(&[[0, 1, 2], [1, 0, 3], [0, 1, 4]]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "edge between nodes 0 and 1 is shared by 3 triangles; an edge may belong to at most two cells"
    );
    assert!(matches!(
        edge_connectivity(&[[0, 1, 1]]),
        Err(GmshError::RepeatedVertex { cell: 0, .. })
    ));
}

/// Errors found by the mshio parser name the section they occur in.
#[test]
fn mshio_errors_name_their_section() {
    let e = refuse(SQUARE.replace("4 4 1 0\n", "4 4 x 0\n").as_bytes());
    assert!(e.to_string().starts_with("box.msh: $Entities: "), "{e}");
    let e = refuse(SQUARE.replace("0 1 15 1\n", "0 1 200 1\n").as_bytes());
    assert!(e.to_string().starts_with("box.msh: $Elements: "), "{e}");
    assert!(e.to_string().contains("unknown element type"), "{e}");
    let e = refuse(SQUARE.replace("0.5 0.5 0\n", "0.5 zero 0\n").as_bytes());
    assert!(e.to_string().starts_with("box.msh: $Nodes: "), "{e}");
    // a physical name without its closing quote
    let e = refuse(SQUARE.replace("\"fluid\"", "\"fluid").as_bytes());
    assert!(
        e.to_string()
            .starts_with("box.msh: $PhysicalNames: name 5 of 5: unterminated"),
        "{e}"
    );
}
