//! Linear growth rate of a Rayleigh–Taylor case (docs/validation.md#linear-growth-rate): run a case, record the
//! amplitude η(t) of the cos(2πx/λ) interface mode (in 3D also of the cos(2πy/λ) mode), fit
//! d ln η / dt over a window.

use super::config::{BoxLayout, Case3d, CaseConfig};
use super::diagnostics::{densities, interface_mode, InterfaceMode};
use super::two_phase::{build_two_phase, build_two_phase_3d};
use super::AppError;
use crate::flow::two_phase::TwoPhase;
use crate::flow::PhaseTimes;
use crate::mesh::Tetrahedron;

/// Linear-theory growth rate `n √(W/g)` of the seed's case (A = 0.5, Re = 256, equal ν).
pub const LINEAR_THEORY_RATE: f64 = 1.4928;

/// A sampled mode history and its fitted growth rate.
#[derive(Clone, Debug)]
pub struct GrowthFit {
    /// Sample times.
    pub time: Vec<f64>,
    /// Mode amplitudes η at those times.
    pub amplitude: Vec<f64>,
    /// Least-squares slope of ln η over the window.
    pub rate: f64,
    /// The fit window.
    pub window: [f64; 2],
}

/// Least-squares slope of `ln η` against `t` on `[t0, t1]` (samples with η > 0).
pub fn fit_rate(time: &[f64], amplitude: &[f64], t0: f64, t1: f64) -> f64 {
    let pts: Vec<(f64, f64)> = time
        .iter()
        .zip(amplitude)
        .filter(|(t, e)| **t >= t0 && **t <= t1 && **e > 0.0)
        .map(|(t, e)| (*t, e.ln()))
        .collect();
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    sxy / sxx
}

/// Runs `config` to `t1` (plus a little), sampling η every `every` steps, and fits the rate on
/// `[t0, t1]`.
pub fn growth_rate(
    config: &CaseConfig,
    every: usize,
    t0: f64,
    t1: f64,
) -> Result<GrowthFit, AppError> {
    growth_rate_with_progress(config, every, t0, t1, |_, _| {})
}

/// [`growth_rate`], calling `on_step(step, steps)` after every step.
pub fn growth_rate_with_progress(
    config: &CaseConfig,
    every: usize,
    t0: f64,
    t1: f64,
    mut on_step: impl FnMut(usize, usize),
) -> Result<GrowthFit, AppError> {
    let lambda = config
        .interface
        .as_ref()
        .ok_or_else(|| AppError::Input("growth rate needs an [interface] table".into()))?
        .wavelength;
    let mut sim = build_two_phase(config)?;
    let densities = densities(
        config
            .two_phase_tables()
            .map_err(|e| AppError::Input(e.to_string()))?
            .fluid,
    );
    let mode =
        |sim: &TwoPhase| interface_mode(&sim.mesh, &sim.basis, &sim.state.rho, densities, lambda);
    let mut time = vec![0.0];
    let mut amplitude = vec![mode(&sim)];
    let mut times = PhaseTimes::default();
    let dt = config.time.dt;
    let steps = ((t1 / dt).ceil() as usize).max(1);
    for s in 1..=steps {
        sim.step(dt, &mut times)?;
        on_step(s, steps);
        if s % every.max(1) == 0 || s == steps {
            time.push(sim.time);
            amplitude.push(mode(&sim));
        }
    }
    let rate = fit_rate(&time, &amplitude, t0, t1);
    Ok(GrowthFit {
        time,
        amplitude,
        rate,
        window: [t0, t1],
    })
}

/// [`growth_rate`] of a 3D case: the modes `cos(2πx/λ_x)` and `cos(2πy/λ_y)` of its
/// `[interface]`, each fitted on `[t0, t1]`; `on_step(step, steps)` after every step.
pub fn growth_rate_3d(
    case: &Case3d,
    every: usize,
    t0: f64,
    t1: f64,
    mut on_step: impl FnMut(usize, usize),
) -> Result<[GrowthFit; 2], AppError> {
    let tables = case
        .two_phase_tables()
        .map_err(|e| AppError::Input(e.to_string()))?;
    let BoxLayout::Interface(interface) = tables.layout else {
        return Err(AppError::Input(
            "growth rate needs an [interface] table".into(),
        ));
    };
    let mut sim = build_two_phase_3d(case)?;
    let densities = densities(tables.fluid);
    let modes = [0, 1].map(|axis| {
        InterfaceMode::new(
            &sim.mesh,
            &sim.basis,
            densities,
            interface.wavelength[axis],
            axis,
            interface.heavy,
        )
    });
    let sample = |sim: &TwoPhase<3, Tetrahedron>| {
        modes
            .each_ref()
            .map(|m| m.amplitude(&sim.mesh, &sim.state.rho))
    };
    let mut time = vec![0.0];
    let mut amplitude = vec![sample(&sim)];
    let mut times = PhaseTimes::default();
    let dt = case.time.dt;
    let steps = ((t1 / dt).ceil() as usize).max(1);
    for s in 1..=steps {
        sim.step(dt, &mut times)?;
        on_step(s, steps);
        if s % every.max(1) == 0 || s == steps {
            time.push(sim.time);
            amplitude.push(sample(&sim));
        }
    }
    Ok([0, 1].map(|axis| {
        let eta: Vec<f64> = amplitude.iter().map(|a| a[axis]).collect();
        GrowthFit {
            rate: fit_rate(&time, &eta, t0, t1),
            time: time.clone(),
            amplitude: eta,
            window: [t0, t1],
        }
    }))
}
