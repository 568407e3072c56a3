//! Scalar transport cases: set-up from a case file, the `run` loop with its outputs, and the
//! translating-pulse refinement study of the seed's Table 1 (docs/validation.md#translating-pulse-table-1).

use super::checkpoint::Checkpoint;
use super::config::Case3d;
use super::config::{CaseConfig, GlobalSystem, InitialScalar, Layout, TransportConfig};
use super::output::{f, i, Snapshots};
use super::run::{RunOutcome, RunTotals, Simulation, StepRecord};
use super::{AppError, RunOptions};
use crate::fem::{CellTables, DgField, LagrangeCell, LagrangeTriangle};
use crate::flow::scalar::{ScalarStepReport, ScalarTransport};
use crate::io::{self, CsvLog, CsvValue};
use crate::mesh::{Mesh, Tetrahedron};
use crate::particles::{seed, Particles, PropertyId, Tracker};
use crate::projection::{PdeProjection, PdeProjectionParams};
use serde_json::{Map, Value};
use std::path::Path;
use std::time::Instant;

/// Diagnostics columns of a scalar run (docs/design.md#output-folder, scalar variant).
pub const SCALAR_COLUMNS: [&str; 10] = [
    "step",
    "time",
    "dt",
    "mass",
    "mass_rel_change",
    "local_mass_residual",
    "psi_min",
    "psi_max",
    "particles",
    "wall_s",
];

/// Columns of `convergence.csv` (docs/design.md#convergence-output).
pub const CONVERGENCE_COLUMNS: [&str; 9] = [
    "k",
    "cells",
    "dt",
    "particles",
    "l2_error",
    "rate",
    "local_mass_residual",
    "global_mass_error",
    "wall_s",
];

/// The initial / exact scalar field at time `t` for a constant velocity `a` (periodic) on the
/// box `domain` of any dimension.
fn exact_scalar<const D: usize>(
    initial: InitialScalar,
    a: [f64; D],
    domain: [[f64; D]; 2],
) -> impl Fn([f64; D], f64) -> f64 + Sync {
    let [lo, hi] = domain;
    move |x, time| match initial {
        InitialScalar::SinePulse => {
            let two_pi = 2.0 * std::f64::consts::PI;
            (0..D)
                .map(|i| (two_pi * (x[i] - a[i] * time - lo[i]) / (hi[i] - lo[i])).sin())
                .product()
        }
    }
}

/// Gives every particle the value of `ψ_h^0` in its host cell, as a new property.
fn carry_initial_values<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    basis: &C::Basis,
    psi: &DgField,
    particles: &mut Particles<D>,
) -> PropertyId {
    let value = particles.add_property(1);
    let (x, cells, v) = particles.split_property_mut(value);
    for p in 0..x.len() {
        let mut o = [0.0];
        psi.eval(mesh, basis, cells[p] as usize, x[p], &mut o);
        v[p] = o[0];
    }
    value
}

/// Builds the scalar transport state of a case: mesh, `ψ_h^0` (nodal interpolant), particles
/// carrying `ψ_h^0` evaluated in their host cell (validation.md#translating-pulse-table-1), tracker and projection.
pub fn build_scalar(config: &CaseConfig) -> Result<ScalarTransport, AppError> {
    let mesh = config.mesh.build().map_err(AppError::Setup)?;
    let t = config
        .transport_table()
        .map_err(|e| AppError::Setup(e.to_string()))?;
    let k = config.discretisation.k;
    let basis = LagrangeTriangle::new(k);
    let exact = exact_scalar(t.initial, t.velocity, mesh.domain);
    let psi = DgField::interpolate(&mesh, &basis, 1, |x, o| o[0] = exact(x, 0.0));
    let tracker = Tracker::new(&mesh, &[]);
    let mut particles = match config.particles.layout {
        Layout::Lattice => seed::regular_lattice(&mesh, &tracker.locator, config.particles.lattice),
        Layout::Random => {
            seed::random_per_cell(&mesh, config.particles.per_cell, config.particles.seed)
        }
    };
    check_unisolvent_counts(&particles, k)?;
    let value = carry_initial_values(&mesh, &basis, &psi, &mut particles);
    let params = PdeProjectionParams {
        beta: config.projection.beta,
        zeta: config.projection.zeta,
        ordering: config.solver.ordering_for(&config.mesh),
        backend: config.solver.backend_for(GlobalSystem::Density, 2),
    };
    Ok(ScalarTransport::new(
        mesh,
        tracker,
        particles,
        value,
        psi,
        params,
        t.velocity,
        config.particles.advection.tableau(),
    )?)
}

/// Rejects initial particle sets with a cell holding fewer than `dim P_k` particles (the
/// projections would not be unisolvent there), naming the first such cell.
pub fn check_unisolvent_counts(
    particles: &crate::particles::Particles,
    k: usize,
) -> Result<(), AppError> {
    check_counts(particles, k, crate::fem::dim_pk(k))
}

/// [`check_unisolvent_counts`] in any dimension, `needed` being `dim P_k` on the cells.
pub fn check_counts<const D: usize>(
    particles: &Particles<D>,
    k: usize,
    needed: usize,
) -> Result<(), AppError> {
    let o = particles.offsets();
    if let Some(c) = (0..particles.num_cells()).find(|&c| ((o[c + 1] - o[c]) as usize) < needed) {
        return Err(AppError::Input(format!(
            "initial particles: cell {c} holds {} particle(s) but a unisolvent P{k} fit needs at least {needed}; \
             increase [particles] lattice or per_cell",
            o[c + 1] - o[c]
        )));
    }
    Ok(())
}

/// Result of a complete scalar run.
#[derive(Clone, Copy, Debug)]
pub struct ScalarRunResult {
    /// `‖ψ − ψ_h‖_{L²}` at the final time against the exact translated field.
    pub l2_error: f64,
    /// Largest eq. (14) residual over all steps.
    pub max_local_residual: f64,
    /// `|∫ψ_h^N − ∫ψ_h^0|`.
    pub global_mass_error: f64,
    /// Cells.
    pub cells: usize,
    /// Particles.
    pub particles: usize,
    /// Wall-clock seconds of the time loop.
    pub wall_s: f64,
    /// Steps taken.
    pub steps: usize,
}

/// Runs a scalar case to `t_end`; calls `on_step` after every step (for logging/progress).
pub fn run_scalar_steps(
    config: &CaseConfig,
    on_step: impl FnMut(&ScalarTransport, &ScalarStepReport, f64) -> Result<(), AppError>,
) -> Result<(ScalarTransport, ScalarRunResult), AppError> {
    let state = build_scalar(config)?;
    let transport = config
        .transport_table()
        .map_err(|e| AppError::Setup(e.to_string()))?;
    let exact = exact_scalar(transport.initial, transport.velocity, state.mesh.domain);
    run_state(state, &config.time, exact, on_step)
}

/// The time loop of a scalar run in any dimension: `round(t_end / dt)` steps, then the `L²`
/// error against `exact` at the final time and the conservation measures.
fn run_state<const D: usize, C: LagrangeCell<D>>(
    mut state: ScalarTransport<D, C>,
    time: &super::config::TimeConfig,
    exact: impl Fn([f64; D], f64) -> f64 + Sync,
    mut on_step: impl FnMut(&ScalarTransport<D, C>, &ScalarStepReport, f64) -> Result<(), AppError>,
) -> Result<(ScalarTransport<D, C>, ScalarRunResult), AppError> {
    let m0 = state.mass();
    let steps = time.steps();
    let dt = time.dt;
    let start = Instant::now();
    let mut max_res: f64 = 0.0;
    for _ in 0..steps {
        let report = state.step(dt)?;
        max_res = max_res.max(report.local_residual);
        on_step(&state, &report, m0)?;
    }
    let wall_s = start.elapsed().as_secs_f64();
    let k = state.psi.degree;
    let tables = CellTables::new(&state.projection.basis, 2 * k + 6);
    let t_final = state.time;
    let l2_error = state
        .psi
        .l2_error(&state.mesh, &tables, |x, o| o[0] = exact(x, t_final));
    let result = ScalarRunResult {
        l2_error,
        max_local_residual: max_res,
        global_mass_error: (state.mass() - m0).abs(),
        cells: state.mesh.num_cells(),
        particles: state.particles.len(),
        wall_s,
        steps,
    };
    Ok((state, result))
}

/// A scalar run driven by the shared run loop.
pub struct ScalarRun {
    /// The transport state.
    pub state: ScalarTransport,
    config: CaseConfig,
    /// The case's `[transport]` table.
    transport: TransportConfig,
    /// `max |ψ_h^0| · |Ω|`: the scale below which the initial mass counts as zero.
    mass_scale: f64,
    last: Option<crate::flow::scalar::ScalarStepReport>,
}

impl ScalarRun {
    /// Sets the case up.
    pub fn new(config: &CaseConfig) -> Result<Self, AppError> {
        let state = build_scalar(config)?;
        let transport = config
            .transport_table()
            .map_err(|e| AppError::Setup(e.to_string()))?
            .clone();
        let (lo, hi) = state.psi.min_max();
        let [[x0, y0], [x1, y1]] = state.mesh.domain;
        Ok(ScalarRun {
            state,
            config: config.clone(),
            transport,
            mass_scale: lo.abs().max(hi.abs()) * (x1 - x0) * (y1 - y0),
            last: None,
        })
    }

    /// `mass_rel_change`: `(M − M0)/|M0|`, or the absolute change `M − M0` when the initial
    /// field has zero mean (`|M0| ≤ 1e-12 max|ψ_h^0| |Ω|`, e.g. the sine pulse), where a
    /// relative change means nothing.
    pub fn mass_change(&self, mass: f64, m0: f64) -> f64 {
        if m0.abs() <= 1e-12 * self.mass_scale {
            mass - m0
        } else {
            (mass - m0) / m0.abs()
        }
    }

    /// `‖ψ − ψ_h‖_{L²}` against the exact translated field at the current time.
    pub fn l2_error(&self) -> f64 {
        let k = self.config.discretisation.k;
        let t = &self.transport;
        let exact = exact_scalar(t.initial, t.velocity, self.state.mesh.domain);
        let tables = CellTables::new(&self.state.projection.basis, 2 * k + 6);
        let t = self.state.time;
        self.state
            .psi
            .l2_error(&self.state.mesh, &tables, |x, o| o[0] = exact(x, t))
    }
}

impl Simulation for ScalarRun {
    fn steps_done(&self) -> usize {
        self.state.step
    }

    fn time(&self) -> f64 {
        self.state.time
    }

    fn mass(&self) -> f64 {
        self.state.mass()
    }

    fn advance(&mut self, dt: f64, m0: f64) -> Result<StepRecord, AppError> {
        let r = self.state.step(dt)?;
        let change = self.mass_change(r.mass, m0);
        self.last = Some(r);
        Ok(StepRecord {
            row: vec![
                i(r.step),
                f(r.time),
                f(dt),
                f(r.mass),
                f(change),
                f(r.local_residual),
                f(r.psi_min),
                f(r.psi_max),
                i(r.particles),
            ],
            tail: Vec::new(),
            mass: r.mass,
            mass_rel_change: change,
            local_mass_residual: r.local_residual,
            div_u_max: 0.0,
            sparse_cells: (0, None),
            times: r.times,
            progress: format!("t = {:.4}  mass drift {:+.2e}", r.time, r.mass - m0),
            warnings: Vec::new(),
        })
    }

    fn write_snapshot(&self, snaps: &mut Snapshots) -> Result<(), AppError> {
        let s = &self.state;
        snaps.write(
            s.step,
            s.time,
            &s.mesh,
            &[("psi", &s.psi)],
            &[],
            &s.particles,
            &[("psi", s.value)],
        )
    }

    fn state_blocks(&self) -> Vec<(String, Vec<f64>)> {
        let s = &self.state;
        let mut blocks = super::checkpoint::particle_blocks(&s.particles);
        blocks.push((
            "particles.psi".into(),
            s.particles.property(s.value).to_vec(),
        ));
        blocks.push(("psi".into(), s.psi.values.clone()));
        blocks.push(("psi_bar".into(), s.psi_bar.clone()));
        blocks
    }

    fn restore(&mut self, ck: &Checkpoint, step: usize, time: f64) -> Result<(), AppError> {
        let s = &mut self.state;
        let (p, ids) =
            super::checkpoint::restore_particles(ck, s.mesh.num_cells(), &[("particles.psi", 1)])?;
        s.particles = p;
        s.value = ids[0];
        super::checkpoint::restore_block(ck, "psi", &mut s.psi.values)?;
        s.psi_bar = ck.block("psi_bar")?.to_vec();
        s.step = step;
        s.time = time;
        Ok(())
    }

    fn summary(&self, totals: &RunTotals, summary: &mut Map<String, Value>) {
        let s = &self.state;
        summary.insert("cells".into(), s.mesh.num_cells().into());
        summary.insert("particles".into(), s.particles.len().into());
        summary.insert("l2_error".into(), self.l2_error().into());
        summary.insert(
            "global_mass_error".into(),
            (s.mass() - totals.initial_mass).abs().into(),
        );
        summary.insert("wall_s".into(), totals.wall_s.into());
    }

    fn final_line(&self, o: &RunOutcome) -> String {
        let s = &self.state;
        format!(
            "{} steps, {} cells, {} particles: L2 error {:.3e}, max eq.(14) residual {:.1e}, global mass error {:.1e}, {:.2} s",
            o.steps,
            s.mesh.num_cells(),
            s.particles.len(),
            self.l2_error(),
            o.totals.max_local_mass_residual,
            (s.mass() - o.totals.initial_mass).abs(),
            o.wall_s_this_invocation
        )
    }
}

/// `pmflow run` for a scalar case (optionally resuming the run in `resume`).
pub fn run_scalar(
    case_path: &Path,
    config: &CaseConfig,
    opts: &RunOptions,
    resume: Option<&Path>,
) -> Result<RunOutcome, AppError> {
    super::run::run(case_path, config, opts, resume, ScalarRun::new)
}

/// One row of the refinement table.
#[derive(Clone, Debug)]
pub struct ConvergenceRow {
    /// Polynomial order.
    pub k: usize,
    /// Number of triangles.
    pub cells: usize,
    /// Time step.
    pub dt: f64,
    /// Particles.
    pub particles: usize,
    /// `L²` error at the final time.
    pub l2_error: f64,
    /// Observed rate against the previous level (`NaN` on the first level).
    pub rate: f64,
    /// Largest eq. (14) residual over all steps.
    pub local_mass_residual: f64,
    /// `|∫ψ_h^N − ∫ψ_h^0|`.
    pub global_mass_error: f64,
    /// Wall-clock seconds.
    pub wall_s: f64,
}

/// The refined configuration of level `level` (cells and lattice × 2^level, dt / 2^level).
pub fn refined(config: &CaseConfig, k: usize, level: usize) -> CaseConfig {
    let mut c = config.clone();
    let s = 1usize << level;
    c.discretisation.k = k;
    c.mesh.cells = config.mesh.cells.map(|[nx, ny]| [nx * s, ny * s]);
    c.particles.lattice = [
        config.particles.lattice[0] * s,
        config.particles.lattice[1] * s,
    ];
    c.time.dt = config.time.dt / s as f64;
    c
}

/// The finished rows of a study in table order, with the rate against the previous level of
/// the same `k` where that level has finished too.
fn finished_rows(
    jobs: &[(usize, usize)],
    results: &[Option<(f64, ScalarRunResult)>],
) -> Vec<ConvergenceRow> {
    let mut rows = Vec::new();
    for (j, res) in results.iter().enumerate() {
        let Some((dt, r)) = res else { continue };
        let (k, level) = jobs[j];
        let prev = (level > 0 && j > 0 && jobs[j - 1] == (k, level - 1))
            .then(|| results[j - 1].as_ref().map(|(_, p)| p.l2_error))
            .flatten();
        rows.push(ConvergenceRow {
            k,
            cells: r.cells,
            dt: *dt,
            particles: r.particles,
            l2_error: r.l2_error,
            rate: prev.map_or(f64::NAN, |e| (e / r.l2_error).log2()),
            local_mass_residual: r.max_local_residual,
            global_mass_error: r.global_mass_error,
            wall_s: r.wall_s,
        });
    }
    rows
}

/// The translating-pulse study (Table 1): every `k` of `[convergence]` on every level.
///
/// The runs are independent, so they are spread over the rayon threads: greedy longest-first
/// bins by an estimated cost (steps × facet unknowns^1.5), one bin per thread, each run inside
/// still using the cell-parallel loops. The sparse factorisation of a run is sequential, so
/// this keeps both cores busy. Whenever a run finishes, `on_update` gets every finished row in
/// table order (so a caller can keep `convergence.csv` current); `wall_s` is each run's own
/// time, measured while the others run too. Returns the whole table.
pub fn convergence_scalar(
    config: &CaseConfig,
    on_update: impl FnMut(&[ConvergenceRow]) -> Result<(), AppError> + Send,
) -> Result<Vec<ConvergenceRow>, AppError> {
    let conv = convergence_table(&config.convergence)?;
    if config.model != super::Model::ScalarTransport || config.transport.is_none() {
        return Err(AppError::Input(
            "a refinement study needs a scalar_transport case with [transport] (two-phase cases: use pmflow run)".into(),
        ));
    }
    let cost = |k: usize, level: usize| {
        let c = refined(config, k, level);
        let facets = 1.5 * c.mesh.num_triangles().unwrap_or(0) as f64;
        c.time.steps() as f64 * (facets * (k + 1) as f64).powf(1.5)
    };
    study_table(
        conv,
        cost,
        |k, level| {
            let c = refined(config, k, level);
            run_scalar_steps(&c, |_, _, _| Ok(())).map(|(_, r)| (c.time.dt, r))
        },
        on_update,
    )
}

/// The translating-pulse study on a 3D box (`cases/pulse_3d.toml`): as
/// [`convergence_scalar`], on the tetrahedra of `mesh::cuboid`; level `i` multiplies
/// `mesh.cells` and `particles.lattice` by `2^i` and divides `time.dt` by `2^i`.
pub fn convergence_scalar_3d(
    config: &Case3d,
    on_update: impl FnMut(&[ConvergenceRow]) -> Result<(), AppError> + Send,
) -> Result<Vec<ConvergenceRow>, AppError> {
    let conv = convergence_table(&config.convergence)?;
    let level = |k: usize, level: usize| {
        config.refined(k, level).ok_or_else(|| {
            AppError::Input(format!(
                "convergence.levels: level {level} overflows the sizes"
            ))
        })
    };
    let cost = |k: usize, l: usize| {
        let Ok(c) = level(k, l) else { return 0.0 };
        let facets = 2.0 * c.mesh.num_tetrahedra().unwrap_or(0) as f64;
        let m = ((k + 1) * (k + 2) / 2) as f64;
        c.time.steps() as f64 * (facets * m).powf(1.5)
    };
    study_table(
        conv,
        cost,
        |k, l| {
            let c = level(k, l)?;
            let state = build_scalar_3d(&c)?;
            let t = c
                .transport_table()
                .map_err(|e| AppError::Input(e.to_string()))?;
            let exact = exact_scalar(t.initial, t.velocity, state.mesh.domain);
            run_state(state, &c.time, exact, |_, _, _| Ok(())).map(|(_, r)| (c.time.dt, r))
        },
        on_update,
    )
}

/// The `[convergence]` table of a case, or the error that it has none.
fn convergence_table(
    conv: &Option<super::config::ConvergenceConfig>,
) -> Result<&super::config::ConvergenceConfig, AppError> {
    conv.as_ref()
        .ok_or_else(|| AppError::Input("the case has no [convergence] table (levels, k)".into()))
}

/// Builds the scalar transport state of a 3D case, as [`build_scalar`] on tetrahedra; the
/// projection reuses its factorisation when `solver.reuse_projection_factorisation` is set.
pub fn build_scalar_3d(config: &Case3d) -> Result<ScalarTransport<3, Tetrahedron>, AppError> {
    let mesh = std::sync::Arc::new(
        config
            .mesh
            .build()
            .map_err(|e| AppError::Setup(format!("mesh: {e}")))?,
    );
    let k = config.discretisation.k;
    let basis = Tetrahedron::lagrange(k);
    let t = config
        .transport_table()
        .map_err(|e| AppError::Input(e.to_string()))?;
    let exact = exact_scalar(t.initial, t.velocity, mesh.domain);
    let psi = DgField::interpolate(&*mesh, &basis, 1, |x, o| o[0] = exact(x, 0.0));
    let tracker = Tracker::new(&*mesh, &[]);
    let p = &config.particles;
    let mut particles = match p.layout {
        Layout::Lattice => seed::regular_lattice(&*mesh, &tracker.locator, p.lattice),
        Layout::Random => seed::random_per_cell(&*mesh, p.per_cell, p.seed),
    };
    check_counts(&particles, k, basis.dim())?;
    let value = carry_initial_values(&mesh, &basis, &psi, &mut particles);
    let params = PdeProjectionParams {
        beta: config.projection.beta,
        zeta: config.projection.zeta,
        ordering: config
            .solver
            .ordering
            .unwrap_or(crate::linalg::Ordering::NestedDissection),
        backend: config.solver.backend_for(GlobalSystem::Density, 3),
    };
    let mut projection = PdeProjection::new_tetrahedron(&mesh, k, params)
        .map_err(|source| AppError::from(crate::flow::FlowError::Projection { step: 0, source }))?;
    projection.set_reuse(config.solver.projection_reuse_policy());
    Ok(ScalarTransport::with_projection(
        mesh,
        tracker,
        particles,
        value,
        psi,
        projection,
        t.velocity,
        p.advection.tableau(),
    ))
}

/// The refinement table of a scalar study: every `k` of `conv` on every level, each run
/// `run_job(k, level)` giving its time step and result (in any dimension).
///
/// The runs are independent, so they are spread over the rayon threads: greedy longest-first
/// bins by the estimated `cost(k, level)`, one bin per thread, each run inside still using the
/// cell-parallel loops. Whenever a run finishes, `on_update` gets every finished row in table
/// order.
fn study_table(
    conv: &super::config::ConvergenceConfig,
    cost: impl Fn(usize, usize) -> f64,
    run_job: impl Fn(usize, usize) -> Result<(f64, ScalarRunResult), AppError> + Sync,
    on_update: impl FnMut(&[ConvergenceRow]) -> Result<(), AppError> + Send,
) -> Result<Vec<ConvergenceRow>, AppError> {
    let jobs: Vec<(usize, usize)> = conv.runs();
    let cost = |&(k, level): &(usize, usize)| cost(k, level);
    let nbins = rayon::current_num_threads().clamp(1, jobs.len().max(1));
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by(|a, b| cost(&jobs[*b]).total_cmp(&cost(&jobs[*a])));
    let mut bins: Vec<(f64, Vec<usize>)> = vec![(0.0, Vec::new()); nbins];
    for j in order {
        let lightest = (0..nbins)
            .min_by(|a, b| bins[*a].0.total_cmp(&bins[*b].0))
            .expect("at least one bin");
        bins[lightest].0 += cost(&jobs[j]);
        bins[lightest].1.push(j);
    }
    struct Shared<F> {
        results: Vec<Option<(f64, ScalarRunResult)>>,
        error: Option<AppError>,
        on_update: F,
    }
    let shared = std::sync::Mutex::new(Shared {
        results: (0..jobs.len()).map(|_| None).collect(),
        error: None,
        on_update,
    });
    rayon::scope(|scope| {
        for (_, bin) in &bins {
            let (jobs, shared, run_job) = (&jobs, &shared, &run_job);
            scope.spawn(move |_| {
                for &j in bin {
                    if shared.lock().expect("no poisoned lock").error.is_some() {
                        return;
                    }
                    let (k, level) = jobs[j];
                    let outcome = run_job(k, level);
                    let mut guard = shared.lock().expect("no poisoned lock");
                    let sh = &mut *guard;
                    match outcome {
                        Ok(r) => {
                            sh.results[j] = Some(r);
                            let rows = finished_rows(jobs, &sh.results);
                            if let Err(e) = (sh.on_update)(&rows) {
                                sh.error.get_or_insert(e);
                            }
                        }
                        Err(e) => {
                            sh.error.get_or_insert(e);
                        }
                    }
                }
            });
        }
    });
    let shared = shared.into_inner().expect("no poisoned lock");
    if let Some(e) = shared.error {
        return Err(e);
    }
    Ok(finished_rows(&jobs, &shared.results))
}

/// Writes `convergence.csv` (docs/design.md#convergence-output).
pub fn write_convergence_csv(dir: &Path, rows: &[ConvergenceRow]) -> Result<(), AppError> {
    io::create_dir_all(dir)?;
    let path = dir.join("convergence.csv");
    let tmp = io::temp_path(&path);
    {
        let mut log = CsvLog::create(&tmp, &CONVERGENCE_COLUMNS)?;
        for r in rows {
            log.write_row(&[
                CsvValue::Int(r.k as i64),
                CsvValue::Int(r.cells as i64),
                f(r.dt),
                CsvValue::Int(r.particles as i64),
                f(r.l2_error),
                f(r.rate),
                f(r.local_mass_residual),
                f(r.global_mass_error),
                f(r.wall_s),
            ])?;
        }
    }
    std::fs::rename(&tmp, &path).map_err(|e| AppError::Io(io::IoError::write(&path, e)))?;
    Ok(())
}
