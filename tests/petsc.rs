//! The PETSc back-end (cargo feature `petsc`, docs/design.md#linear-solver-back-ends) against
//! faer: Table 1 and the Stokes manufactured solutions reproduce faer's errors to 1e-10 (of the
//! solution's unit scale) with MUMPS and keep their rates with the iterative option sets; the coarse Rayleigh–Taylor case
//! with iterative solves conserves mass and stays divergence-free and gives faer's
//! bubble/spike digits; bad options strings exit 2 naming the key.
#![cfg(feature = "petsc")]

mod common;

use common::{column, pmflow, temp_dir};
use pmflow::app::config::BackendName;
use pmflow::app::{load_case, scalar};
use pmflow::linalg::{Backend, PETSC_AMG_OPTIONS, PETSC_DIRECT_OPTIONS, PETSC_FIELDSPLIT_OPTIONS};
use pmflow::mesh::{rectangle, Diagonal};
use pmflow::stokes::manufactured::{solve_manufactured, ManufacturedProblem, ManufacturedResult};
use pmflow::stokes::StokesParameters;
use std::path::Path;

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

/// Table 1 (three levels, k = 1…3) with faer, PETSc MUMPS and PETSc CG + BoomerAMG.
#[test]
fn table_1_reproduces_faer_with_mumps_and_its_rates_with_amg() {
    let case = |options: Option<&str>| {
        let mut case = load_case(Path::new("cases/pulse.toml"), &[])
            .unwrap()
            .config;
        case.convergence.as_mut().unwrap().levels = 3;
        if let Some(o) = options {
            case.solver.backend = BackendName::Petsc;
            case.solver.petsc_options.density = Some(o.to_string());
        }
        scalar::convergence_scalar(&case, |_| Ok(())).unwrap()
    };
    let faer = case(None);
    let mumps = case(Some(PETSC_DIRECT_OPTIONS));
    let amg = case(Some(PETSC_AMG_OPTIONS));
    assert_eq!(faer.len(), 9);
    for ((f, m), a) in faer.iter().zip(&mumps).zip(&amg) {
        println!(
            "k={} cells {}: faer {:.12e} mumps {:.12e} amg {:.12e}",
            f.k, f.cells, f.l2_error, m.l2_error, a.l2_error
        );
        // errors against the pulse's unit amplitude (relative to the field, not the error)
        assert!(
            (m.l2_error - f.l2_error).abs() <= 1e-10,
            "k={} cells {}: MUMPS {:e} vs faer {:e}",
            f.k,
            f.cells,
            m.l2_error,
            f.l2_error
        );
        assert!(
            relative(a.l2_error, f.l2_error) <= 1e-6 && (a.l2_error - f.l2_error).abs() <= 1e-10,
            "k={} cells {}: AMG {:e} vs faer {:e}",
            f.k,
            f.cells,
            a.l2_error,
            f.l2_error
        );
        if f.rate.is_finite() {
            assert!(
                (a.rate - f.rate).abs() <= 1e-3,
                "rate {} vs {}",
                a.rate,
                f.rate
            );
            assert!(
                (m.rate - f.rate).abs() <= 1e-8,
                "rate {} vs {}",
                m.rate,
                f.rate
            );
        }
        for r in [m, a] {
            assert!(
                r.local_mass_residual <= 1e-13,
                "eq.(14) {:e}",
                r.local_mass_residual
            );
            assert!(
                r.global_mass_error <= 1e-13,
                "mass {:e}",
                r.global_mass_error
            );
        }
    }
}

fn manufactured(
    k: usize,
    n: usize,
    backend: &Backend,
    problem: ManufacturedProblem,
) -> ManufacturedResult {
    let mesh = rectangle(
        [[0.0, 0.0], [1.0, 1.0]],
        [n, n],
        Diagonal::Right,
        [false; 2],
    )
    .unwrap();
    let mut params = StokesParameters::new(k);
    params.backend = backend.clone();
    solve_manufactured(&mesh, params, problem).unwrap()
}

/// The Stokes manufactured solutions (steady and variable ρ, μ), k = 1…3: MUMPS `LDLᵀ`
/// reproduces faer's errors to 1e-10; the field-split AMG solve gives faer's errors to 1e-8
/// and its rates to 1e-3, and a divergence-free, normal-continuous velocity.
#[test]
fn stokes_manufactured_solutions_reproduce_faer() {
    let faer = Backend::Faer;
    let mumps = Backend::Petsc {
        options: PETSC_DIRECT_OPTIONS.into(),
    };
    let split = Backend::Petsc {
        options: PETSC_FIELDSPLIT_OPTIONS.into(),
    };
    let variable =
        ManufacturedProblem::Variable(pmflow::stokes::manufactured::VariableCoefficients {
            dt: 0.05,
            gravity: [0.0, -1.0],
        });
    for problem in [ManufacturedProblem::Steady, variable] {
        for k in 1..=3 {
            let sizes = if k == 1 { [16, 32] } else { [8, 16] };
            let mut split_results = Vec::new();
            let mut faer_results = Vec::new();
            for &n in &sizes {
                let f = manufactured(k, n, &faer, problem);
                let m = manufactured(k, n, &mumps, problem);
                let s = manufactured(k, n, &split, problem);
                println!(
                    "{problem:?} k={k} n={n}: u faer {:.12e} mumps {:.12e} split {:.12e}; \
                     p faer {:.12e} mumps {:.12e} split {:.12e}; div split {:.1e} jump {:.1e}",
                    f.u_l2_error,
                    m.u_l2_error,
                    s.u_l2_error,
                    f.p_l2_error,
                    m.p_l2_error,
                    s.p_l2_error,
                    s.div_u_l2,
                    s.normal_jump_max
                );
                // the errors differ by at most the difference of the solutions, measured
                // against the solution's scale (|u|, |p| of order 1 here)
                let agree = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol;
                assert!(agree(m.u_l2_error, f.u_l2_error, 1e-10), "u: MUMPS vs faer");
                assert!(agree(m.p_l2_error, f.p_l2_error, 1e-10), "p: MUMPS vs faer");
                assert!(agree(s.u_l2_error, f.u_l2_error, 1e-8), "u: split vs faer");
                assert!(agree(s.p_l2_error, f.p_l2_error, 1e-8), "p: split vs faer");
                for r in [&m, &s] {
                    assert!(r.div_u_l2 <= 1e-10, "div {:e}", r.div_u_l2);
                    assert!(r.normal_jump_max <= 1e-10, "jump {:e}", r.normal_jump_max);
                }
                split_results.push(s);
                faer_results.push(f);
            }
            let h = (sizes[1] as f64 / sizes[0] as f64).ln();
            let rates = |r: &[ManufacturedResult]| {
                (
                    (r[0].u_l2_error / r[1].u_l2_error).ln() / h,
                    (r[0].p_l2_error / r[1].p_l2_error).ln() / h,
                )
            };
            let (ru, rp) = rates(&split_results);
            let (fu, fp) = rates(&faer_results);
            println!("{problem:?} k={k}: rates u {ru:.4} (faer {fu:.4}) p {rp:.4} (faer {fp:.4})");
            assert!(
                (ru - fu).abs() <= 1e-3 && (rp - fp).abs() <= 1e-3,
                "rates changed"
            );
            // (the rates themselves against k + 1 and k are asserted for faer by tests/stokes.rs
            // on finer meshes; here the field split must not change them)
            assert!(ru.is_finite() && rp.is_finite());
        }
    }
}

/// The iterative option sets of the coarse Rayleigh–Taylor check (docs/design.md).
const MOMENTUM_ITERATIVE: &str = "-ksp_type cg -ksp_rtol 1e-12 -pc_type gamg \
    -pc_gamg_agg_nsmooths 0 -mg_levels_ksp_type richardson -mg_levels_pc_type sor";

/// The coarse Rayleigh–Taylor case (on 8 × 32 cells, 100 steps) with every system iterative: the mass drift
/// stays at round-off, `∇·u` ≤ 1e-10, and bubble and spike agree with faer's to 1e-6.
#[test]
fn coarse_rayleigh_taylor_with_iterative_solvers() {
    let dir = temp_dir("petsc_rt");
    let run = |out: &str, extra: &[String]| {
        let status = pmflow()
            .args([
                "run",
                "cases/rayleigh_taylor_coarse.toml",
                "--quiet",
                "--out",
            ])
            .arg(dir.join(out))
            .args([
                "--set",
                "mesh.cells=[8,32]",
                "--set",
                "particles.per_cell=12",
            ])
            .args(["--set", "time.t_end=0.1", "--set", "output.every=0"])
            .args(extra.iter().flat_map(|s| ["--set", s.as_str()]))
            .status()
            .unwrap();
        assert!(status.success(), "{out}");
        std::fs::read_to_string(dir.join(out).join("diagnostics.csv")).unwrap()
    };
    let faer = run("faer", &[]);
    let petsc = run(
        "petsc",
        &[
            "solver.backend=\"petsc\"".into(),
            format!("solver.petsc_options.density=\"{PETSC_AMG_OPTIONS}\""),
            format!("solver.petsc_options.momentum=\"{MOMENTUM_ITERATIVE}\""),
            format!("solver.petsc_options.stokes=\"{PETSC_FIELDSPLIT_OPTIONS}\""),
            // a momentum solve that fails must stop the run, not fall back to the l2 fit
            "two_phase.momentum_fallback_l2=false".into(),
        ],
    );
    let drift = column(&petsc, "mass_rel_change");
    let div = column(&petsc, "div_u_max");
    assert!(drift.len() >= 50);
    let worst = drift.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!(
        "iterative: max |ΔM/M| {worst:e}, max div {:e}",
        div.iter().fold(0.0f64, |m, v| m.max(*v))
    );
    assert!(worst <= 1e-12, "mass drift {worst:e}");
    assert!(div.iter().all(|d| *d <= 1e-10), "div u above 1e-10");
    for name in ["bubble_y", "spike_y"] {
        let (a, b) = (column(&faer, name), column(&petsc, name));
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-6, "{name}: faer {x} petsc {y}");
        }
    }
}

/// A misspelt or inapplicable PETSc option, or an unknown preconditioner, exits 2 naming
/// the key before anything is written.
#[test]
fn bad_petsc_options_exit_2_naming_the_key() {
    let dir = temp_dir("petsc_bad");
    for (options, key, needle) in [
        ("-ksp_typo cg", "solver.petsc_options.density", "ksp_typo"),
        (
            "-pc_type nonsense",
            "solver.petsc_options.momentum",
            "nonsense",
        ),
        (
            "-ksp_type cg -pc_type jacobi -pc_fieldsplit_type schur",
            "solver.petsc_options.stokes",
            "pc_fieldsplit_type",
        ),
    ] {
        let out_dir = dir.join(key);
        let out = pmflow()
            .args([
                "run",
                "cases/rayleigh_taylor_coarse.toml",
                "--quiet",
                "--out",
            ])
            .arg(&out_dir)
            .args(["--set", "solver.backend=\"petsc\""])
            .args(["--set", &format!("{key}=\"{options}\"")])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{options}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(key) && stderr.contains(needle), "{stderr}");
        assert!(!out_dir.exists(), "{options}: output folder written");
    }
}
