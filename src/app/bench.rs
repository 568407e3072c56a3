//! `pmflow bench`: N timed steps after one warm-up step; median seconds per step of every phase
//! (docs/design.md#bench-output), written to `DIR/bench.json` and printed as a table.

use super::config::{Case3d, CaseConfig, Model};
use super::diagnostics::RunDiagnostics;
use super::two_phase::{build_two_phase, build_two_phase_3d};
use super::AppError;
use crate::flow::two_phase::{FlowCell, TwoPhase};
use crate::flow::PhaseTimes;
use crate::io;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite timings"));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Refuses a bench that is not of a two-phase case or has no step.
fn check_bench(model: Model, steps: usize) -> Result<(), AppError> {
    if model != Model::TwoPhase {
        return Err(AppError::Input(
            "pmflow bench needs a two-phase case (model = \"two_phase\")".into(),
        ));
    }
    if steps == 0 {
        return Err(AppError::Input("--steps must be ≥ 1".into()));
    }
    Ok(())
}

/// Runs the benchmark of a two-phase case and writes `dir/bench.json`.
pub fn bench(config: &CaseConfig, steps: usize, dir: &Path) -> Result<serde_json::Value, AppError> {
    check_bench(config.model, steps)?;
    let estimated_peak_bytes = super::memory::ensure_fits(config, false)?;
    io::create_dir_all(dir)?;
    let t_setup = Instant::now();
    let sim = build_two_phase(config)?;
    let diagnostics = RunDiagnostics::new(
        config
            .two_phase_tables()
            .map_err(|e| AppError::Input(e.to_string()))?,
        &sim,
    );
    let setup_s = t_setup.elapsed().as_secs_f64();
    let case = BenchCase {
        name: &config.name,
        dt: config.time.dt,
        steps,
        estimated_peak_bytes,
        setup_s,
    };
    bench_sim(&case, sim, &diagnostics, dir)
}

/// Runs the benchmark of a 3D two-phase case and writes `dir/bench.json`.
pub fn bench_3d(case: &Case3d, steps: usize, dir: &Path) -> Result<serde_json::Value, AppError> {
    check_bench(case.model, steps)?;
    let estimated_peak_bytes = super::memory::ensure_fits_3d(case)?;
    io::create_dir_all(dir)?;
    let t_setup = Instant::now();
    let sim = build_two_phase_3d(case)?;
    let diagnostics = RunDiagnostics::new_3d(
        case.two_phase_tables()
            .map_err(|e| AppError::Input(e.to_string()))?,
        &sim,
    );
    let setup_s = t_setup.elapsed().as_secs_f64();
    let bc = BenchCase {
        name: &case.name,
        dt: case.time.dt,
        steps,
        estimated_peak_bytes,
        setup_s,
    };
    bench_sim(&bc, sim, &diagnostics, dir)
}

/// What the bench loop needs of the case besides the simulation.
struct BenchCase<'a> {
    name: &'a str,
    dt: f64,
    steps: usize,
    estimated_peak_bytes: u64,
    setup_s: f64,
}

/// The bench loop of a built simulation, in any dimension.
fn bench_sim<const D: usize, C: FlowCell<D>>(
    case: &BenchCase<'_>,
    mut sim: TwoPhase<D, C>,
    diagnostics: &RunDiagnostics<D>,
    dir: &Path,
) -> Result<serde_json::Value, AppError> {
    let (dt, steps, setup_s) = (case.dt, case.steps, case.setup_s);
    let estimated_peak_bytes = case.estimated_peak_bytes;
    if std::env::var("PMFLOW_BENCH_VERBOSE").is_ok() {
        super::console::warn(&format!(
            "unknowns {:?} factor nonzeros {:?}",
            sim.unknowns(),
            sim.factor_nonzeros()
        ));
    }
    let mut warm = PhaseTimes::default();
    let r = sim.step(dt, &mut warm)?;
    // steps whose momentum projection failed and fell back to the plain l2 fit: their
    // timings are not those of the configured method, so the bench says so
    let mut fallbacks = usize::from(r.momentum_fallback);
    let mut first_fallback = r.momentum_fallback_error.map(|e| (r.step, e));
    let mut phases: Vec<PhaseTimes> = Vec::with_capacity(steps);
    let mut totals = Vec::with_capacity(steps);
    let mut last = None;
    for _ in 0..steps {
        let mut t = PhaseTimes::default();
        let start = Instant::now();
        let r = sim.step(dt, &mut t)?;
        fallbacks += usize::from(r.momentum_fallback);
        if first_fallback.is_none() {
            first_fallback = r.momentum_fallback_error.clone().map(|e| (r.step, e));
        }
        // the interface diagnostics and the per-step CSV row a run would write
        let t_diag = Instant::now();
        std::hint::black_box(diagnostics.evaluate(&sim));
        t.add(
            crate::flow::Phase::Diagnostics,
            t_diag.elapsed().as_secs_f64(),
        );
        let t_out = Instant::now();
        let row = format!(
            "{},{:?},{:?},{:?}\n",
            r.step, r.time, r.mass, r.local_mass_residual
        );
        std::hint::black_box(row);
        t.add(crate::flow::Phase::Output, t_out.elapsed().as_secs_f64());
        totals.push(start.elapsed().as_secs_f64());
        if std::env::var("PMFLOW_BENCH_VERBOSE").is_ok() {
            eprintln!(
                "step {}: solves {:?} stokes residual {:e}",
                r.step,
                sim.last_solves(),
                r.stokes_residual
            );
            eprintln!(
                "step {}: projections {:?}",
                r.step,
                sim.last_projection_timings()
            );
        }
        phases.push(t);
        last = Some(r);
    }
    if let Some((step, e)) = &first_fallback {
        super::console::warn(&format!(
            "warning: the momentum projection failed in {fallbacks} of {} steps and fell back \
             to the plain l2 fit (first at step {step}: {e}); its timings are not those of \
             the configured solver",
            steps + 1
        ));
    }
    let med = |f: fn(&PhaseTimes) -> f64| {
        let mut v: Vec<f64> = phases.iter().map(f).collect();
        median(&mut v)
    };
    let [d, m, s] = sim.unknowns();
    let [fd, fm, fs] = sim.factor_nonzeros();
    let [sd, sm, ss] = sim.solver_summaries();
    let solver = |(method, its): &(String, Option<usize>)| serde_json::json!({"method": method, "krylov_iterations": its});
    let json = serde_json::json!({
        "case": case.name,
        "steps": steps,
        "cells": sim.mesh.num_cells(),
        "particles": sim.particles.len(),
        "unknowns": {"density": d, "momentum": m, "stokes": s},
        "phases": {
            "advect": med(|p| p.advect),
            "project_density": med(|p| p.project_density),
            "project_momentum": med(|p| p.project_momentum),
            "stokes_assemble": med(|p| p.stokes_assemble),
            "stokes_solve": med(|p| p.stokes_solve),
            "particle_update": med(|p| p.particle_update),
            "output": med(|p| p.output),
        },
        "step_total": median(&mut totals),
        "peak_rss_bytes": super::progress::peak_rss_bytes(),
        "estimated_peak_bytes": estimated_peak_bytes,
        "dimension": D,
        "factor_nonzeros": {"density": fd, "momentum": fm, "stokes": fs},
        "setup_s": setup_s,
        "warm_up_step_s": warm.total(),
        "solvers": {"density": solver(&sd), "momentum": solver(&sm), "stokes": solver(&ss)},
        "momentum_fallbacks": fallbacks,
    });
    io::json::write_json_atomic(&dir.join("bench.json"), &json)?;
    // the table is a view of bench.json: a closed or full stdout does not fail the bench
    let mut out = String::new();
    let _ = writeln!(
        out,
        "bench {}: {} cells, {} particles, unknowns density {d} momentum {m} stokes {s}",
        case.name,
        sim.mesh.num_cells(),
        sim.particles.len()
    );
    let _ = writeln!(
        out,
        "  factor nonzeros density {fd} momentum {fm} stokes {fs}"
    );
    let _ = writeln!(
        out,
        "  set-up {setup_s:.3} s, warm-up step {:.3} s",
        warm.total()
    );
    if sd.0 != "faer" || sm.0 != "faer" || ss.0 != "faer" {
        let show = |(method, its): &(String, Option<usize>)| match its {
            Some(n) => format!("{method} ({n} iterations)"),
            None => method.clone(),
        };
        let _ = writeln!(
            out,
            "  solvers (last step) density {}, momentum {}, stokes {}",
            show(&sd),
            show(&sm),
            show(&ss)
        );
    }
    for key in [
        "advect",
        "project_density",
        "project_momentum",
        "stokes_assemble",
        "stokes_solve",
        "particle_update",
        "output",
    ] {
        let _ = writeln!(
            out,
            "  {key:<18} {:>9.4} s/step",
            json["phases"][key].as_f64().unwrap_or(0.0)
        );
    }
    // sub-phases printed only (bench.json keeps the keys of docs/design.md#bench-output)
    let _ = writeln!(
        out,
        "  (of stokes_solve: factorisation {:.4} s/step; diagnostics {:.4} s/step; the momentum\n   projection runs concurrently with the Stokes factorisation)",
        med(|p| p.stokes_factorisation),
        med(|p| p.diagnostics)
    );
    let _ = writeln!(
        out,
        "  {:<18} {:>9.4} s/step (median of {steps})",
        "step_total",
        json["step_total"].as_f64().unwrap_or(0.0)
    );
    let _ = writeln!(
        out,
        "  peak RSS {:.0} MiB (estimated peak of a run {:.0} MiB)",
        super::progress::peak_rss_bytes() as f64 / 1048576.0,
        estimated_peak_bytes as f64 / 1048576.0
    );
    if let Some(r) = last {
        let _ = writeln!(
            out,
            "  last step: mass {:.15e}, eq.(14) {:.1e}, div u {:.1e}, stokes residual {:.1e}",
            r.mass, r.local_mass_residual, r.div_u_max, r.stokes_residual
        );
    }
    let _ = writeln!(out, "wrote {}", dir.join("bench.json").display());
    super::console::line(out.trim_end());
    Ok(json)
}
