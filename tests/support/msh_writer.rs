//! A small writer of Gmsh MSH 4.1 files (ASCII, and binary in either byte order) for the
//! reader's tests (`tests/gmsh.rs`) and bench (`benches/gmsh_read.rs`). It writes what it is
//! given, valid or not, so that tests can build broken files too.
#![allow(dead_code)]

use std::fmt::Write as _;

/// A geometric entity of `$Entities`.
#[derive(Clone, Debug)]
pub struct Entity {
    pub dim: i32,
    pub tag: i32,
    pub physical: Vec<i32>,
    /// Bounding entities (curves, surfaces, volumes only).
    pub bounding: Vec<i32>,
}

/// A `$Nodes` block.
#[derive(Clone, Debug)]
pub struct NodeBlock {
    pub dim: i32,
    pub tag: i32,
    pub tags: Vec<u64>,
    pub coords: Vec<[f64; 3]>,
}

/// An `$Elements` block; `nodes` holds `tags.len()` rows of the type's node count.
#[derive(Clone, Debug)]
pub struct ElementBlock {
    pub dim: i32,
    pub tag: i32,
    pub etype: i32,
    pub tags: Vec<u64>,
    pub nodes: Vec<u64>,
}

/// A `$Periodic` link.
#[derive(Clone, Debug)]
pub struct Link {
    pub dim: i32,
    pub slave: i32,
    pub master: i32,
    pub affine: Vec<f64>,
    pub pairs: Vec<[u64; 2]>,
}

/// Everything a file holds.
#[derive(Clone, Debug, Default)]
pub struct Model {
    pub version: String,
    pub physical_names: Vec<(i32, i32, String)>,
    pub entities: Vec<Entity>,
    pub node_blocks: Vec<NodeBlock>,
    pub element_blocks: Vec<ElementBlock>,
    pub periodic: Vec<Link>,
}

/// Byte order of a binary file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    Little,
    Big,
}

struct Bin {
    out: Vec<u8>,
    order: Order,
}

impl Bin {
    fn size(&mut self, v: u64) {
        let b = match self.order {
            Order::Little => v.to_le_bytes(),
            Order::Big => v.to_be_bytes(),
        };
        self.out.extend_from_slice(&b);
    }
    fn int(&mut self, v: i32) {
        let b = match self.order {
            Order::Little => v.to_le_bytes(),
            Order::Big => v.to_be_bytes(),
        };
        self.out.extend_from_slice(&b);
    }
    fn double(&mut self, v: f64) {
        let b = match self.order {
            Order::Little => v.to_le_bytes(),
            Order::Big => v.to_be_bytes(),
        };
        self.out.extend_from_slice(&b);
    }
    fn text(&mut self, s: &str) {
        self.out.extend_from_slice(s.as_bytes());
    }
}

fn tag_range(tags: impl Iterator<Item = u64>) -> (u64, u64, u64) {
    let (mut n, mut lo, mut hi) = (0, u64::MAX, 0);
    for t in tags {
        n += 1;
        lo = lo.min(t);
        hi = hi.max(t);
    }
    if n == 0 {
        lo = 0;
    }
    (n, lo, hi)
}

impl Model {
    fn version(&self) -> &str {
        if self.version.is_empty() {
            "4.1"
        } else {
            &self.version
        }
    }

    fn names(&self) -> String {
        let mut s = String::new();
        if !self.physical_names.is_empty() {
            writeln!(s, "$PhysicalNames\n{}", self.physical_names.len()).unwrap();
            for (d, t, n) in &self.physical_names {
                writeln!(s, "{d} {t} \"{n}\"").unwrap();
            }
            s.push_str("$EndPhysicalNames\n");
        }
        s
    }

    fn count_dim(&self, d: i32) -> usize {
        self.entities.iter().filter(|e| e.dim == d).count()
    }

    /// The file in ASCII.
    pub fn ascii(&self) -> Vec<u8> {
        let mut s = format!("$MeshFormat\n{} 0 8\n$EndMeshFormat\n", self.version());
        s.push_str(&self.names());
        if !self.entities.is_empty() {
            s.push_str("$Entities\n");
            writeln!(
                s,
                "{} {} {} {}",
                self.count_dim(0),
                self.count_dim(1),
                self.count_dim(2),
                self.count_dim(3)
            )
            .unwrap();
            for d in 0..4 {
                for e in self.entities.iter().filter(|e| e.dim == d) {
                    write!(s, "{} 0 0 0 ", e.tag).unwrap();
                    if d > 0 {
                        s.push_str("1 1 0 ");
                    }
                    write!(s, "{}", e.physical.len()).unwrap();
                    for p in &e.physical {
                        write!(s, " {p}").unwrap();
                    }
                    if d > 0 {
                        write!(s, " {}", e.bounding.len()).unwrap();
                        for b in &e.bounding {
                            write!(s, " {b}").unwrap();
                        }
                    }
                    s.push('\n');
                }
            }
            s.push_str("$EndEntities\n");
        }
        let (n, lo, hi) = tag_range(self.node_blocks.iter().flat_map(|b| b.tags.iter().copied()));
        writeln!(s, "$Nodes\n{} {n} {lo} {hi}", self.node_blocks.len()).unwrap();
        for b in &self.node_blocks {
            writeln!(s, "{} {} 0 {}", b.dim, b.tag, b.tags.len()).unwrap();
            for t in &b.tags {
                writeln!(s, "{t}").unwrap();
            }
            for c in &b.coords {
                writeln!(s, "{:?} {:?} {:?}", c[0], c[1], c[2]).unwrap();
            }
        }
        s.push_str("$EndNodes\n");
        let (n, lo, hi) = tag_range(
            self.element_blocks
                .iter()
                .flat_map(|b| b.tags.iter().copied()),
        );
        writeln!(s, "$Elements\n{} {n} {lo} {hi}", self.element_blocks.len()).unwrap();
        for b in &self.element_blocks {
            writeln!(s, "{} {} {} {}", b.dim, b.tag, b.etype, b.tags.len()).unwrap();
            let k = b.nodes.len() / b.tags.len().max(1);
            for (i, t) in b.tags.iter().enumerate() {
                write!(s, "{t}").unwrap();
                for v in &b.nodes[i * k..(i + 1) * k] {
                    write!(s, " {v}").unwrap();
                }
                s.push('\n');
            }
        }
        s.push_str("$EndElements\n");
        if !self.periodic.is_empty() {
            writeln!(s, "$Periodic\n{}", self.periodic.len()).unwrap();
            for l in &self.periodic {
                writeln!(s, "{} {} {}", l.dim, l.slave, l.master).unwrap();
                write!(s, "{}", l.affine.len()).unwrap();
                for a in &l.affine {
                    write!(s, " {a:?}").unwrap();
                }
                writeln!(s, "\n{}", l.pairs.len()).unwrap();
                for [a, b] in &l.pairs {
                    writeln!(s, "{a} {b}").unwrap();
                }
            }
            s.push_str("$EndPeriodic\n");
        }
        s.into_bytes()
    }

    /// The file in binary with the given byte order.
    pub fn binary(&self, order: Order) -> Vec<u8> {
        let mut w = Bin {
            out: Vec::new(),
            order,
        };
        w.text(&format!("$MeshFormat\n{} 1 8\n", self.version()));
        w.int(1);
        w.text("\n$EndMeshFormat\n");
        w.text(&self.names());
        if !self.entities.is_empty() {
            w.text("$Entities\n");
            for d in 0..4 {
                w.size(self.count_dim(d) as u64);
            }
            for d in 0..4 {
                for e in self.entities.iter().filter(|e| e.dim == d) {
                    w.int(e.tag);
                    let nbox = if d == 0 { 3 } else { 6 };
                    for _ in 0..nbox {
                        w.double(0.0);
                    }
                    w.size(e.physical.len() as u64);
                    for &p in &e.physical {
                        w.int(p);
                    }
                    if d > 0 {
                        w.size(e.bounding.len() as u64);
                        for &b in &e.bounding {
                            w.int(b);
                        }
                    }
                }
            }
            w.text("\n$EndEntities\n");
        }
        let (n, lo, hi) = tag_range(self.node_blocks.iter().flat_map(|b| b.tags.iter().copied()));
        w.text("$Nodes\n");
        for v in [self.node_blocks.len() as u64, n, lo, hi] {
            w.size(v);
        }
        for b in &self.node_blocks {
            w.int(b.dim);
            w.int(b.tag);
            w.int(0);
            w.size(b.tags.len() as u64);
            for &t in &b.tags {
                w.size(t);
            }
            for c in &b.coords {
                for &x in c {
                    w.double(x);
                }
            }
        }
        w.text("\n$EndNodes\n");
        let (n, lo, hi) = tag_range(
            self.element_blocks
                .iter()
                .flat_map(|b| b.tags.iter().copied()),
        );
        w.text("$Elements\n");
        for v in [self.element_blocks.len() as u64, n, lo, hi] {
            w.size(v);
        }
        for b in &self.element_blocks {
            w.int(b.dim);
            w.int(b.tag);
            w.int(b.etype);
            w.size(b.tags.len() as u64);
            let k = b.nodes.len() / b.tags.len().max(1);
            for (i, &t) in b.tags.iter().enumerate() {
                w.size(t);
                for &v in &b.nodes[i * k..(i + 1) * k] {
                    w.size(v);
                }
            }
        }
        w.text("\n$EndElements\n");
        if !self.periodic.is_empty() {
            w.text("$Periodic\n");
            w.size(self.periodic.len() as u64);
            for l in &self.periodic {
                w.int(l.dim);
                w.int(l.slave);
                w.int(l.master);
                w.size(l.affine.len() as u64);
                for &a in &l.affine {
                    w.double(a);
                }
                w.size(l.pairs.len() as u64);
                for &[a, b] in &l.pairs {
                    w.size(a);
                    w.size(b);
                }
            }
            w.text("\n$EndPeriodic\n");
        }
        w.out
    }
}

/// Physical tags of [`grid`]: curves bottom 1, right 2, top 3, left 4; surface "fluid" 5.
pub const FLUID: i32 = 5;

/// An `nx × ny` grid of `[0, w] × [0, h]` split into `2 nx ny` triangles by the lower-left to
/// upper-right diagonals, like Gmsh writes a rectangle: entities points 1–4 (corners), curves
/// 1 bottom, 2 right, 3 top, 4 left, surface 1, one physical group per curve and "fluid" for
/// the surface; with `periodic`, curve 2 (and its end points) is the periodic copy of curve 4.
/// All nodes are in one block of the surface (node tag `j (nx+1) + i + 1`).
pub fn grid(nx: usize, ny: usize, w: f64, h: f64, periodic: bool) -> Model {
    let id = |i: usize, j: usize| (j * (nx + 1) + i + 1) as u64;
    let mut tags = Vec::with_capacity((nx + 1) * (ny + 1));
    let mut coords = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            tags.push(id(i, j));
            coords.push([w * i as f64 / nx as f64, h * j as f64 / ny as f64, 0.0]);
        }
    }
    let mut tri = Vec::with_capacity(6 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            tri.extend_from_slice(&[a, b, c, a, c, d]);
        }
    }
    let mut next = 1u64;
    let mut take = |n: usize| {
        let t: Vec<u64> = (next..next + n as u64).collect();
        next += n as u64;
        t
    };
    let line = |pts: Vec<u64>| -> Vec<u64> { pts.windows(2).flat_map(|p| [p[0], p[1]]).collect() };
    let bottom = line((0..=nx).map(|i| id(i, 0)).collect());
    let right = line((0..=ny).map(|j| id(nx, j)).collect());
    let top = line((0..=nx).rev().map(|i| id(i, ny)).collect());
    let left = line((0..=ny).rev().map(|j| id(0, j)).collect());
    let mut element_blocks = Vec::new();
    for (c, nodes) in [(1, bottom), (2, right), (3, top), (4, left)] {
        element_blocks.push(ElementBlock {
            dim: 1,
            tag: c,
            etype: 1,
            tags: take(nodes.len() / 2),
            nodes,
        });
    }
    element_blocks.push(ElementBlock {
        dim: 2,
        tag: 1,
        etype: 2,
        tags: take(tri.len() / 3),
        nodes: tri,
    });
    let ent = |dim, tag, physical: Vec<i32>, bounding: Vec<i32>| Entity {
        dim,
        tag,
        physical,
        bounding,
    };
    let entities = vec![
        ent(0, 1, vec![], vec![]),
        ent(0, 2, vec![], vec![]),
        ent(0, 3, vec![], vec![]),
        ent(0, 4, vec![], vec![]),
        ent(1, 1, vec![1], vec![1, -2]),
        ent(1, 2, vec![2], vec![2, -3]),
        ent(1, 3, vec![3], vec![3, -4]),
        ent(1, 4, vec![4], vec![4, -1]),
        ent(2, 1, vec![FLUID], vec![1, 2, 3, 4]),
    ];
    let mut model = Model {
        version: String::new(),
        physical_names: vec![
            (1, 1, "bottom".into()),
            (1, 2, "right".into()),
            (1, 3, "top".into()),
            (1, 4, "left".into()),
            (2, FLUID, "fluid".into()),
        ],
        entities,
        node_blocks: vec![NodeBlock {
            dim: 2,
            tag: 1,
            tags,
            coords,
        }],
        element_blocks,
        periodic: Vec::new(),
    };
    if periodic {
        let shift = vec![
            1.0, 0.0, 0.0, w, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        model.periodic = vec![
            Link {
                dim: 0,
                slave: 2,
                master: 1,
                affine: shift.clone(),
                pairs: vec![[id(nx, 0), id(0, 0)]],
            },
            Link {
                dim: 0,
                slave: 3,
                master: 4,
                affine: shift.clone(),
                pairs: vec![[id(nx, ny), id(0, ny)]],
            },
            Link {
                dim: 1,
                slave: 2,
                master: 4,
                affine: shift,
                pairs: (0..=ny).map(|j| [id(nx, j), id(0, j)]).collect(),
            },
        ];
    }
    model
}

/// Physical tag of [`cube`]'s volume "fluid" (its faces are 1–6, named as `mesh::BOX_SIDES`).
pub const CUBE_FLUID: i32 = 7;

/// The file of `mesh::cuboid`'s `n × n × n` unit cube (six tetrahedra per small cube):
/// entities surfaces 1–6 (the sides in the order of `mesh::BOX_SIDES`, x = 0, x = 1, y = 0,
/// y = 1, z = 0, z = 1, each its own physical group, named after the side) and volume 1
/// (physical group [`CUBE_FLUID`], "fluid"). All nodes are in one block of the volume, in the
/// mesh's vertex order (node tag = vertex index + 1); the boundary triangles come first, in
/// one block per side, then the tetrahedra in one block, element tags counting from 1.
pub fn cube(n: usize) -> Model {
    use pmflow::mesh::{cuboid, BOX_SIDES};
    let mesh = cuboid([[0.0; 3], [1.0; 3]], [n; 3], [false; 3]).expect("a unit cube");
    let mut model = Model {
        node_blocks: vec![NodeBlock {
            dim: 3,
            tag: 1,
            tags: (1..=mesh.vertices.len() as u64).collect(),
            coords: mesh.vertices.clone(),
        }],
        ..Model::default()
    };
    let mut next = 1u64;
    let mut take = |count: usize| {
        let t: Vec<u64> = (next..next + count as u64).collect();
        next += count as u64;
        t
    };
    for (side, name) in BOX_SIDES.iter().enumerate() {
        let tag = side as i32 + 1;
        let nodes: Vec<u64> = mesh
            .facets
            .iter()
            .filter(|f| {
                f.tag
                    .is_some_and(|t| mesh.facet_tags[t as usize].name == *name)
            })
            .flat_map(|f| f.vertices.map(|v| v as u64 + 1))
            .collect();
        model.element_blocks.push(ElementBlock {
            dim: 2,
            tag,
            etype: 2,
            tags: take(nodes.len() / 3),
            nodes,
        });
        model.entities.push(Entity {
            dim: 2,
            tag,
            physical: vec![tag],
            bounding: vec![],
        });
        model.physical_names.push((2, tag, name.to_string()));
    }
    model.element_blocks.push(ElementBlock {
        dim: 3,
        tag: 1,
        etype: 4,
        tags: take(mesh.num_cells()),
        nodes: mesh
            .cells
            .iter()
            .flat_map(|c| c.map(|v| v as u64 + 1))
            .collect(),
    });
    model.entities.push(Entity {
        dim: 3,
        tag: 1,
        physical: vec![CUBE_FLUID],
        bounding: (1..=6).collect(),
    });
    model
        .physical_names
        .push((3, CUBE_FLUID, "fluid".to_string()));
    model
}
