//! `[solver] projection_solver = "cg"` (pmflow's CG with the cell-wise low-rank
//! preconditioner, docs/design.md#linear-solver-back-ends) against faer's direct solves:
//! Table 1's errors and rates, and the coarse Rayleigh–Taylor case's conservation,
//! divergence and bubble/spike positions.

mod common;

use common::{column, pmflow, temp_dir};
use pmflow::app::config::ProjectionSolver;
use pmflow::app::{load_case, scalar};
use std::path::Path;

/// Table 1 (three levels, k = 1…3): the CG projection gives faer's errors to 1e-10 of the
/// pulse's unit amplitude, the same rates, and conserves mass cell by cell.
#[test]
fn table_1_with_the_projection_cg_reproduces_faer() {
    let case = |cg: bool| {
        let mut case = load_case(Path::new("cases/pulse.toml"), &[])
            .unwrap()
            .config;
        case.convergence.as_mut().unwrap().levels = 3;
        if cg {
            case.solver.projection_solver = ProjectionSolver::Cg;
        }
        scalar::convergence_scalar(&case, |_| Ok(())).unwrap()
    };
    let (faer, cg) = (case(false), case(true));
    assert_eq!(faer.len(), 9);
    for (f, c) in faer.iter().zip(&cg) {
        println!(
            "k={} cells {}: faer {:.12e} cg {:.12e} (rates {:.6} / {:.6})",
            f.k, f.cells, f.l2_error, c.l2_error, f.rate, c.rate
        );
        assert!(
            (c.l2_error - f.l2_error).abs() <= 1e-10,
            "k={} cells {}: cg {:e} vs faer {:e}",
            f.k,
            f.cells,
            c.l2_error,
            f.l2_error
        );
        if f.rate.is_finite() {
            assert!(
                (c.rate - f.rate).abs() <= 1e-6,
                "rate {} vs {}",
                c.rate,
                f.rate
            );
        }
        assert!(
            c.local_mass_residual <= 1e-13,
            "eq.(14) {:e}",
            c.local_mass_residual
        );
        assert!(
            c.global_mass_error <= 1e-13,
            "mass {:e}",
            c.global_mass_error
        );
    }
}

/// The coarse Rayleigh–Taylor case on 16 × 64 cells for 150 steps with both projections
/// solved by CG: mass drift at round-off, eq. (14) and `∇·u` as with faer, and bubble and
/// spike equal to faer's to 1e-10 at every step (the CG stops at a relative residual of 1e-12).
#[test]
fn coarse_rayleigh_taylor_with_the_projection_cg_matches_faer() {
    let dir = temp_dir("projection_cg_rt");
    let run = |out: &str, extra: &[&str]| {
        let status = pmflow()
            .args([
                "run",
                "cases/rayleigh_taylor_coarse.toml",
                "--quiet",
                "--out",
            ])
            .arg(dir.join(out))
            .args(["--set", "mesh.cells=[16,64]", "--set", "time.t_end=0.15"])
            .args(["--set", "output.every=0"])
            .args(extra.iter().flat_map(|s| ["--set", *s]))
            .status()
            .unwrap();
        assert!(status.success(), "{out}");
        std::fs::read_to_string(dir.join(out).join("diagnostics.csv")).unwrap()
    };
    let faer = run("faer", &[]);
    let cg = run(
        "cg",
        &[
            "solver.projection_solver=\"cg\"",
            // a failing momentum solve must stop the run, not fall back to the l2 fit
            "two_phase.momentum_fallback_l2=false",
        ],
    );
    let drift = column(&cg, "mass_rel_change");
    assert_eq!(drift.len(), 150);
    let worst = drift.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let max = |csv: &str, name: &str| column(csv, name).iter().fold(0.0f64, |m, v| m.max(*v));
    println!(
        "cg: max |ΔM/M| {worst:e}, eq.(14) {:e}, div {:e} (faer {:e})",
        max(&cg, "local_mass_residual"),
        max(&cg, "div_u_max"),
        max(&faer, "div_u_max")
    );
    assert!(worst <= 1e-14, "mass drift {worst:e}");
    assert!(max(&cg, "local_mass_residual") <= 1e-13);
    assert!(max(&cg, "div_u_max") <= 1e-10);
    for name in ["bubble_y", "spike_y", "kinetic_energy"] {
        let (a, b) = (column(&faer, name), column(&cg, name));
        let gap = a
            .iter()
            .zip(&b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        println!("{name}: max |faer − cg| {gap:e}");
        assert!(gap <= 1e-10, "{name}: faer and cg differ by {gap:e}");
    }
}
