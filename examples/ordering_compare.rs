//! Fill-reducing orderings compared on the condensed systems of a mesh (benches/README.md,
//! docs/design.md#fill-reducing-ordering): for every ordering, the factor entries `nnz(L)`
//! (two halves and the dense separator when the matrix is split, as `pmflow bench` reports
//! them), the top-level split, the analysis time (ordering + symbolic factorisation, once per
//! run) and the median numeric factorisation time.
//!
//! ```text
//! cargo run --release --example ordering_compare -- [--reps N] [--orderings LIST] MESH...
//! ```
//!
//! `--systems projection,stokes` (the default) chooses the systems.
//!
//! `MESH` is `rt:NX` (the Rayleigh–Taylor mesh: NX × 4NX crossed rectangles on [0, 1] × [0, 4],
//! periodic in x, no-slip top and bottom) or a Gmsh MSH 4.1 file of triangles (not periodic,
//! no-slip all round). `LIST` is a comma-separated list of `nested-dissection`, `metis`, `amd`
//! (default: all three). Each system is factored `N` times per ordering (default 7), the
//! orderings interleaved (A, B, C, A, B, C, …) so that a slow phase of the machine hits all of
//! them alike.
//!
//! Systems (k = 1, as in cases/rayleigh_taylor.toml):
//! * `projection`: the condensed facet system of the density and momentum projections (DGT P₁,
//!   Cholesky; both projections have this pattern). Its values here are a random SPD sum of
//!   cell blocks: the numeric Cholesky does the same work for any values of the pattern.
//! * `stokes`: the condensed HDG Stokes system (CG P₁ facet velocity, DGT P₁ facet pressure,
//!   `LDLᵀ` with prescribed signs), assembled by `StokesSolver` for a heavy-over-light density
//!   (ρ = 3 above, 1 below mid-height, μ = ρ/256, Δt = 10⁻³); each factorisation is followed by
//!   the solve, whose relative residual is checked.

use pmflow::fem::{DgField, LagrangeTriangle, TraceSpace};
use pmflow::linalg::{
    dissect, exact_factor_nnz, metis_dissect, Factorization, Ordering, ScatterPlan, SymmetricSolver,
};
use pmflow::mesh::{rectangle, Diagonal, Mesh, Side};
use pmflow::stokes::{
    BackwardEuler, BoundaryConditions, StokesInputs, StokesParameters, StokesSolver, WallCondition,
};
use std::time::Instant;

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn name(o: Ordering) -> &'static str {
    match o {
        Ordering::NestedDissection => "nested-dissection",
        Ordering::Metis => "metis",
        Ordering::Amd => "amd",
    }
}

/// The mesh and whether it is the periodic Rayleigh–Taylor mesh.
fn load_mesh(spec: &str) -> (Mesh, bool) {
    if let Some(nx) = spec.strip_prefix("rt:") {
        let nx: usize = nx.parse().expect("rt:NX");
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 4.0]],
            [nx, 4 * nx],
            Diagonal::Crossed,
            [true, false],
        )
        .expect("mesh");
        (mesh, true)
    } else {
        let g = pmflow::mesh::gmsh::read_msh(std::path::Path::new(spec)).expect("MSH file");
        let points = g.points.iter().map(|p| [p[0], p[1]]).collect();
        (
            Mesh::from_cells(points, g.cells, [false, false]).expect("mesh"),
            false,
        )
    }
}

/// One line of the table.
fn report(mesh: &str, system: &str, o: Ordering, row: &Row) {
    let split = match row.split {
        Some([a, b, s]) => format!("{a}+{b}+{s}"),
        None => "whole".into(),
    };
    let lo = row.factor.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = row.factor.iter().copied().fold(0.0, f64::max);
    println!(
        "{mesh:>14} {system:>10} {:>18} {:>8} {:>11} {:>11} {:>20} {:>9.3} {:>9.4} {:>9.4} {:>9.4}",
        name(o),
        row.unknowns,
        row.exact,
        row.nnz,
        split,
        row.analysis,
        median(&row.factor),
        lo,
        hi
    );
}

struct Row {
    unknowns: usize,
    nnz: usize,
    exact: usize,
    split: Option<[usize; 3]>,
    analysis: f64,
    factor: Vec<f64>,
}

/// Exact `nnz(L)` (no supernode padding) of the plan in the order of `o`.
fn exact(plan: &ScatterPlan, o: Ordering, centroids: &[[f64; 2]]) -> usize {
    let order = match o {
        Ordering::NestedDissection => Some(dissect(plan, centroids).order),
        Ordering::Metis => Some(metis_dissect(plan).expect("METIS").order),
        Ordering::Amd => None,
    };
    exact_factor_nnz(plan, order.as_deref()).expect("symbolic factorisation")
}

/// The projection system with random SPD cell blocks, factored and solved per ordering.
fn projection(mesh: &Mesh, orderings: &[Ordering], reps: usize) -> Vec<Row> {
    let trace = TraceSpace::discontinuous(mesh, 1);
    let d = trace.dofs_per_cell;
    let plan = ScatterPlan::build(trace.num_dofs, d, trace.all_cell_dofs());
    let mut values = plan.zero_values();
    let mut rhs = vec![0.0; plan.num_dofs()];
    let mut seed = 12345u64;
    let mut rand = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    // diagonally dominant symmetric cell blocks: SPD, and so is their sum
    let mut a = vec![0.0; d * d];
    for c in 0..mesh.num_cells() {
        for i in 0..d {
            for j in 0..i {
                let e = 0.3 * rand();
                a[i * d + j] = e;
                a[j * d + i] = e;
            }
            a[i * d + i] = 1.0 + rand().abs();
        }
        plan.add_cell(c, &a, &vec![0.0; d], None, &mut values, &mut rhs);
    }
    let centroids = mesh.cell_centroids();
    let mut solvers: Vec<(SymmetricSolver, f64)> = orderings
        .iter()
        .map(|&o| {
            let t = Instant::now();
            let s = SymmetricSolver::analyse_with(&plan, Factorization::Cholesky, o, &centroids)
                .expect("analysis");
            (s, t.elapsed().as_secs_f64())
        })
        .collect();
    let n = plan.num_dofs();
    let x0: Vec<f64> = (0..n).map(|i| ((i * 7) as f64).sin()).collect();
    let mut b = vec![0.0; n];
    plan.matvec(&values, &x0, &mut b);
    let mut times = vec![Vec::new(); orderings.len()];
    for _ in 0..reps {
        for (k, (s, _)) in solvers.iter_mut().enumerate() {
            let t = Instant::now();
            s.factor(&values).expect("Cholesky");
            times[k].push(t.elapsed().as_secs_f64());
            let mut x = b.clone();
            s.solve_in_place(&mut x, 1);
            let err = x
                .iter()
                .zip(&x0)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-8, "{}: error {err:e}", name(orderings[k]));
        }
    }
    solvers
        .iter()
        .zip(times)
        .zip(orderings)
        .map(|(((s, analysis), factor), &o)| Row {
            unknowns: n,
            nnz: s.factor_nnz(),
            exact: exact(&plan, o, &centroids),
            split: s.split_sizes(),
            analysis: *analysis,
            factor,
        })
        .collect()
}

/// The Stokes system, assembled, factored and solved per ordering.
fn stokes(mesh: &Mesh, periodic: bool, orderings: &[Ordering], reps: usize) -> Vec<Row> {
    let mut bcs = BoundaryConditions::no_slip();
    if periodic {
        bcs = bcs
            .with_side(Side::Left, WallCondition::Periodic)
            .with_side(Side::Right, WallCondition::Periodic);
    }
    let centroids = mesh.cell_centroids();
    let (lo, hi) = centroids
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[1]), hi.max(p[1]))
        });
    let mid = 0.5 * (lo + hi);
    let basis = LagrangeTriangle::new(1);
    let rho = DgField::interpolate(mesh, &basis, 1, |x, o| {
        o[0] = if x[1] > mid { 3.0 } else { 1.0 };
    });
    let mut mu = rho.clone();
    mu.values.iter_mut().for_each(|v| *v /= 256.0);
    let us = DgField::zeros(mesh.num_cells(), 1, 2);
    let inputs = StokesInputs {
        density: &rho,
        viscosity: &mu,
        time_step: Some(BackwardEuler {
            dt: 1e-3,
            previous_velocity: &us,
        }),
        gravity: [0.0, -1.0],
        force: None,
    };
    let mut solvers: Vec<StokesSolver> = orderings
        .iter()
        .map(|&o| {
            let mut params = StokesParameters::new(1);
            params.ordering = o;
            StokesSolver::new(mesh, params, &bcs).expect("Stokes solver")
        })
        .collect();
    let spaces = solvers[0].spaces();
    let plan = ScatterPlan::build(
        spaces.num_condensed_dofs(),
        spaces.condensed_local_dim(),
        &spaces.condensed_cell_dofs(mesh),
    );
    let mut rows: Vec<Row> = solvers
        .iter()
        .zip(orderings)
        .map(|(s, &o)| Row {
            unknowns: s.num_unknowns(),
            nnz: s.nonzeros()[1],
            exact: exact(&plan, o, &centroids),
            split: s.split_sizes(),
            analysis: 0.0,
            factor: Vec::new(),
        })
        .collect();
    for _ in 0..reps {
        for (k, s) in solvers.iter_mut().enumerate() {
            let sol = s.solve(mesh, &inputs).expect("Stokes solve");
            let st = &sol.statistics;
            assert!(
                st.relative_residual < 1e-10,
                "residual {:e}",
                st.relative_residual
            );
            rows[k].factor.push(st.factorisation_seconds);
            rows[k].analysis = st.symbolic_seconds;
        }
    }
    rows
}

fn main() {
    let mut reps = 7;
    let mut orderings = vec![Ordering::NestedDissection, Ordering::Metis, Ordering::Amd];
    let mut systems = vec!["projection".to_string(), "stokes".to_string()];
    let mut meshes = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--reps" => reps = args.next().and_then(|v| v.parse().ok()).expect("--reps N"),
            "--orderings" => {
                orderings = args
                    .next()
                    .expect("--orderings LIST")
                    .split(',')
                    .map(|o| match o {
                        "nested-dissection" | "nd" => Ordering::NestedDissection,
                        "metis" => Ordering::Metis,
                        "amd" => Ordering::Amd,
                        other => panic!("unknown ordering {other}"),
                    })
                    .collect()
            }
            "--systems" => {
                systems = args
                    .next()
                    .expect("--systems LIST")
                    .split(',')
                    .map(String::from)
                    .collect()
            }
            _ => meshes.push(a),
        }
    }
    if meshes.is_empty() {
        meshes.push("rt:30".into());
    }
    println!(
        "{:>14} {:>10} {:>18} {:>8} {:>11} {:>11} {:>20} {:>9} {:>9} {:>9} {:>9}",
        "mesh",
        "system",
        "ordering",
        "unknowns",
        "exact L",
        "nnz(L)",
        "split n1+n2+nS",
        "analysis",
        "factor",
        "min",
        "max"
    );
    for spec in &meshes {
        let (mesh, periodic) = load_mesh(spec);
        let label = std::path::Path::new(spec)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| spec.clone());
        eprintln!("{spec}: {} cells", mesh.num_cells());
        for system in &systems {
            let rows = match system.as_str() {
                "projection" => projection(&mesh, &orderings, reps),
                "stokes" => stokes(&mesh, periodic, &orderings, reps),
                other => panic!("unknown system {other}"),
            };
            for (o, row) in orderings.iter().zip(rows) {
                report(&label, system, *o, &row);
            }
        }
    }
}
