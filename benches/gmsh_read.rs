//! Speed of the Gmsh reader (`src/mesh/gmsh.rs`): writes a binary MSH 4.1 file of a
//! 1000 × 500 grid split into 1 000 000 triangles (four physical boundary curves, a physical
//! surface, a periodic curve pair) into `target/`, then times `read_msh` (best and all of a
//! few reads), `edge_connectivity` on the cells read, and `GmshMesh::to_mesh` (the whole pmflow
//! mesh with tags and periodic pairs). Targets: read ≤ 1 s, edges and mesh ≤ 2 s each.
//!
//! `cargo bench --bench gmsh_read` (optionally `-- <repeats>`, default 3; `-- ascii` also
//! times the same mesh written in ASCII, for information).

#[path = "../tests/support/msh_writer.rs"]
mod msh_writer;

use pmflow::mesh::gmsh::{edge_connectivity, read_msh};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let repeats: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(3);
    let ascii = args.iter().any(|a| a == "ascii");
    let (nx, ny) = (1000, 500);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target");
    std::fs::create_dir_all(&dir).expect("target/");
    let t = Instant::now();
    let model = msh_writer::grid(nx, ny, 2.0, 1.0, true);
    let path = dir.join("gmsh_bench_1M.msh");
    let bytes = model.binary(msh_writer::Order::Little);
    std::fs::write(&path, &bytes).expect("write bench file");
    println!(
        "wrote {} ({:.1} MB, {} triangles) in {:.2} s",
        path.display(),
        bytes.len() as f64 / 1e6,
        2 * nx * ny,
        t.elapsed().as_secs_f64()
    );
    drop(bytes);

    let mut times = Vec::new();
    let mut mesh = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let m = read_msh(&path).expect("read");
        times.push(t.elapsed().as_secs_f64());
        mesh = Some(m);
    }
    let mesh = mesh.expect("at least one read");
    assert_eq!(mesh.cells.len(), 2 * nx * ny);
    assert_eq!(mesh.facets.len(), 2 * (nx + ny));
    assert_eq!(mesh.periodic.len(), 3);
    let best = times.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "read_msh (binary, with tags and checks): best {best:.3} s of {times:.3?} (target 1 s: {})",
        if best <= 1.0 { "met" } else { "MISSED" }
    );

    // For the record: the part of read_msh spent in the mshio parser and in reading the file.
    let t = Instant::now();
    let bytes = std::fs::read(&path).expect("read bench file");
    let read_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let msh = mshio::parse_msh_bytes(&bytes).expect("mshio");
    let mshio_s = t.elapsed().as_secs_f64();
    drop(msh);
    println!("  of which: file read {read_s:.3} s, mshio::parse_msh_bytes {mshio_s:.3} s");

    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let edges = edge_connectivity(&mesh.cells).expect("edges");
        times.push(t.elapsed().as_secs_f64());
        assert_eq!(edges.len(), mesh.points.len() + mesh.cells.len() - 1);
    }
    let best = times.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "edge_connectivity: best {best:.3} s of {times:.3?} (target 2 s: {})",
        if best <= 2.0 { "met" } else { "MISSED" }
    );

    // the pmflow mesh: connectivity, facet tags, regions, periodic identification, geometry
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let m = mesh.to_mesh().expect("to_mesh");
        times.push(t.elapsed().as_secs_f64());
        assert_eq!(m.num_cells(), mesh.cells.len());
        assert!(!m.periodic_translations.is_empty());
    }
    let best = times.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "GmshMesh::to_mesh (connectivity, tags, periodic pairs, geometry): best {best:.3} s of {times:.3?} (target 2 s: {})",
        if best <= 2.0 { "met" } else { "MISSED" }
    );

    if ascii {
        let path = dir.join("gmsh_bench_1M_ascii.msh");
        std::fs::write(&path, model.ascii()).expect("write ascii");
        let t = Instant::now();
        let m = read_msh(&path).expect("read ascii");
        println!(
            "read_msh (ASCII, for information): {:.3} s",
            t.elapsed().as_secs_f64()
        );
        assert_eq!(m, mesh);
    }
}
