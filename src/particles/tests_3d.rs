//! The particle layer on tetrahedral meshes: location, seeding, tracking with periodic, closed
//! and open boundaries, Runge–Kutta advection and population control are the generic code
//! the triangle meshes use, here instantiated for `D = 3`.

use super::locate::TrackResult;
use super::*;
use crate::mesh::{cuboid, Mesh, ReferenceCell, Tetrahedron};

type TetMesh = Mesh<3, Tetrahedron>;

fn boxed(cells: [usize; 3], periodic: [bool; 3]) -> TetMesh {
    cuboid([[0.0, 0.0, 0.0], [1.0, 2.0, 1.0]], cells, periodic).unwrap()
}

/// Smallest barycentric coordinate of `x` in cell `c`.
fn inside(mesh: &TetMesh, c: usize, x: [f64; 3]) -> f64 {
    let l = Tetrahedron::barycentric(mesh.cell_geometry(c).to_reference(x));
    l.iter().copied().fold(f64::INFINITY, f64::min)
}

#[test]
fn locator_finds_every_centroid_of_a_tetrahedral_box() {
    let mesh = boxed([3, 4, 2], [false; 3]);
    let loc = CellLocator::new(&mesh);
    for (c, x) in mesh.cell_centroids().into_iter().enumerate() {
        assert_eq!(loc.find(&mesh, x), Some(c));
    }
    assert_eq!(loc.find(&mesh, [0.5, 2.5, 0.5]), None);
    assert_eq!(loc.find(&mesh, [0.5, 1.0, -0.1]), None);
}

#[test]
fn random_points_are_uniform_in_their_tetrahedra() {
    let mesh = boxed([2, 2, 2], [false; 3]);
    let per_cell = 2000;
    let p = seed::random_per_cell(&mesh, per_cell, 11);
    assert_eq!(p.len(), per_cell * mesh.num_cells());
    let mut mean = [0.0; 3];
    let mut near_vertex_0 = 0usize;
    for i in 0..p.len() {
        let c = p.cell[i] as usize;
        assert!(inside(&mesh, c, p.x[i]) >= -1e-12);
        let xi = mesh.cell_geometry(c).to_reference(p.x[i]);
        (0..3).for_each(|a| mean[a] += xi[a]);
        // the corner simplex {Σ ξ ≤ ½} holds 1/8 of the volume
        if xi.iter().sum::<f64>() <= 0.5 {
            near_vertex_0 += 1;
        }
    }
    let n = p.len() as f64;
    for m in mean {
        // the centroid of the reference tetrahedron is ξ = ¼; the sample mean's standard
        // deviation is about 0.19 / √n = 0.0015
        assert!((m / n - 0.25).abs() < 0.01, "mean {}", m / n);
    }
    let frac = near_vertex_0 as f64 / n;
    assert!((frac - 0.125).abs() < 0.01, "corner fraction {frac}");
}

#[test]
fn lattice_in_a_box_puts_every_point_in_its_cell() {
    let mesh = boxed([3, 3, 3], [false; 3]);
    let loc = CellLocator::new(&mesh);
    let p = seed::regular_lattice(&mesh, &loc, [4, 5, 6]);
    assert_eq!(p.len(), 4 * 5 * 6);
    for i in 0..p.len() {
        assert!(inside(&mesh, p.cell[i] as usize, p.x[i]) >= -1e-12);
    }
    assert!(p.is_sorted());
}

#[test]
fn closed_walls_reflect_across_the_facet_plane_in_3d() {
    let mesh = boxed([4, 8, 4], [false; 3]);
    let tr = Tracker::new(&mesh, &[ParticleBoundary::Closed; 6]);
    // straight up into the top wall, obliquely into the top, and into a corner
    for (x0, d, end) in [
        ([0.5, 0.5, 0.975], [0.0, 0.0, 0.05], [0.5, 0.5, 0.975]),
        ([0.3, 0.7, 0.98], [0.02, 0.03, 0.05], [0.32, 0.73, 0.97]),
        ([0.99, 1.99, 0.99], [0.03, 0.02, 0.05], [0.98, 1.99, 0.96]),
    ] {
        let c0 = tr.locator.find(&mesh, x0).unwrap();
        match tr.track(&mesh, c0, x0, d) {
            TrackResult::Inside { cell, x } => {
                for a in 0..3 {
                    assert!((x[a] - end[a]).abs() < 1e-14, "{x:?} vs {end:?}");
                }
                assert!(inside(&mesh, cell, x) > -1e-12);
            }
            r => panic!("unexpected {r:?}"),
        }
    }
}

#[test]
fn open_walls_remove_and_periodic_sides_wrap_in_3d() {
    let mesh = boxed([4, 8, 4], [true, true, false]);
    let mut b = [ParticleBoundary::Closed; 6];
    b[5] = ParticleBoundary::Open; // top
    let tr = Tracker::new(&mesh, &b);
    let x0 = [0.9, 1.9, 0.97];
    let c0 = tr.locator.find(&mesh, x0).unwrap();
    assert_eq!(
        tr.track(&mesh, c0, x0, [0.2, 0.3, 0.05]),
        TrackResult::Escaped
    );
    // through the periodic x and y sides, staying below the top
    match tr.track(&mesh, c0, x0, [0.2, 0.3, 0.01]) {
        TrackResult::Inside { cell, x } => {
            let end = [0.1, 0.2, 0.98];
            for a in 0..3 {
                assert!((x[a] - end[a]).abs() < 1e-13, "{x:?}");
            }
            assert!(inside(&mesh, cell, x) > -1e-12);
        }
        r => panic!("unexpected {r:?}"),
    }
}

#[test]
fn translation_through_a_triply_periodic_box_returns_every_particle() {
    let mesh = boxed([3, 5, 4], [true; 3]);
    let tracker = Tracker::new(&mesh, &[ParticleBoundary::Closed; 6]);
    let p = seed::random_per_cell(&mesh, 4, 5);
    let start = p.x.clone();
    for tab in [ButcherTableau::EULER, ButcherTableau::RK3] {
        let mut q = p.clone();
        // velocity (1, 2, 1) for t = 1 on the 1 × 2 × 1 box: one period in each direction
        for _ in 0..20 {
            advect(
                &mesh,
                &tracker,
                &mut q,
                &ConstantVelocity([1.0, 2.0, 1.0]),
                0.05,
                &tab,
            )
            .unwrap();
        }
        assert_eq!(q.len(), start.len());
        // positions are tracked in place (no reordering), so particle i started at start[i]
        for (i, x) in q.x.iter().enumerate() {
            for a in 0..3 {
                let len = mesh.domain[1][a] - mesh.domain[0][a];
                let d = (x[a] - start[i][a]).abs();
                assert!(
                    d.min(len - d) < 1e-10,
                    "particle {i}: {x:?} vs {:?}",
                    start[i]
                );
            }
            assert!(inside(&mesh, q.cell[i] as usize, *x) > -1e-10);
        }
    }
}

/// Solid-body rotation about the axis x = y = ½ (parallel to z) with a vertical drift.
struct Helix;

impl VelocityField<3> for Helix {
    fn velocity(&self, _cell: usize, x: [f64; 3]) -> [f64; 3] {
        let pi = std::f64::consts::PI;
        [-pi * (x[1] - 0.5), pi * (x[0] - 0.5), 0.0]
    }
}

#[test]
fn runge_kutta_orders_in_3d() {
    let mesh = cuboid([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], [5, 5, 5], [false; 3]).unwrap();
    let tracker = Tracker::new(&mesh, &[ParticleBoundary::Closed; 6]);
    let error = |tab: &ButcherTableau, dt: f64| {
        let mut p = Particles::new(mesh.num_cells());
        let x0 = [0.25, 0.25, 0.4];
        p.push(x0, tracker.locator.find(&mesh, x0).unwrap());
        for _ in 0..(2.0 / dt).round() as usize {
            advect(&mesh, &tracker, &mut p, &Helix, dt, tab).unwrap();
        }
        // one full turn in t = 2
        (0..3)
            .map(|a| (p.x[0][a] - x0[a]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for (tab, min_rate) in [
        (ButcherTableau::EULER, 0.9),
        (ButcherTableau::RK2, 1.95),
        (ButcherTableau::RK3, 2.9),
    ] {
        let errs: Vec<f64> = [0.08, 0.04, 0.02, 0.01]
            .iter()
            .map(|dt| error(&tab, *dt))
            .collect();
        let best = errs
            .windows(2)
            .map(|w| (w[0] / w[1]).log2())
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(best > min_rate, "errors {errs:?} best rate {best}");
    }
}

#[test]
fn population_control_fills_and_thins_tetrahedra() {
    let mesh = boxed([2, 2, 2], [false; 3]);
    let mut p = seed::random_per_cell(&mesh, 6, 3);
    let remove: Vec<bool> = p.cell.iter().map(|&c| c == 0).collect();
    p.remove(&remove);
    p.sort_by_cell();
    // crowd cell 1 with 14 more
    let g = *mesh.cell_geometry(1);
    for i in 0..14 {
        let t = (i as f64 + 0.5) / 60.0;
        p.push(g.to_physical([t, t, t]), 1);
    }
    p.sort_by_cell();
    let bounds = PopulationBounds {
        min_per_cell: 8,
        max_per_cell: 10,
    };
    let r = control_population(&mesh, &mut p, bounds, 1, |_, _, _, _| {});
    // cell 0 gets 8 new particles, cell 1 loses 10, every other cell gets 2
    assert_eq!(r.added, 8 + 2 * (mesh.num_cells() - 2));
    assert_eq!(r.removed, 6 + 14 - 10);
    let (lo, hi) = p.per_cell_range();
    assert!(lo >= 8 && hi <= 10, "{lo} {hi}");
    for c in 0..mesh.num_cells() {
        for i in p.in_cell(c) {
            assert!(inside(&mesh, c, p.x[i]) >= -1e-12);
        }
    }
}
