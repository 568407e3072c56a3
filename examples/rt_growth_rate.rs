//! Linear growth rate of the Rayleigh–Taylor case (algorithm.md §13.3): runs
//! `cases/rayleigh_taylor.toml` with a small interface amplitude on a given mesh, records the
//! amplitude η(t) of the cos(2πx/W) interface mode, and fits d ln η / dt over a window.
//!
//! `cargo run --release --example rt_growth_rate -- NX NY [AMPLITUDE] [T0 T1] [--set KEY=VALUE]...`
//! prints `t eta` every 50 steps, local slopes, and the least-squares rate against the
//! linear-theory value n √(W/g) = 1.4928.

use pmflow::app::{load_case, two_phase};
use pmflow::flow::PhaseTimes;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut sets = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--set" {
            sets.push(it.next().expect("--set KEY=VALUE").clone());
        } else {
            pos.push(a.clone());
        }
    }
    let nx: usize = pos.first().map(|s| s.parse().unwrap()).unwrap_or(30);
    let ny: usize = pos.get(1).map(|s| s.parse().unwrap()).unwrap_or(4 * nx);
    let amp: f64 = pos.get(2).map(|s| s.parse().unwrap()).unwrap_or(1e-3);
    let t0: f64 = pos.get(3).map(|s| s.parse().unwrap()).unwrap_or(0.7);
    let t1: f64 = pos.get(4).map(|s| s.parse().unwrap()).unwrap_or(1.7);
    let mut set = vec![
        format!("mesh.cells=[{nx},{ny}]"),
        format!("interface.amplitude={amp}"),
        format!("time.t_end={}", t1 + 0.05),
    ];
    set.extend(sets);
    let case = load_case(Path::new("cases/rayleigh_taylor.toml"), &set)
        .unwrap()
        .config;
    let (t, eta) = growth_history(&case, 10);
    let rate = pmflow_fit(&t, &eta, t0, t1);
    for (ti, ei) in t.iter().zip(&eta).step_by(5) {
        println!("{ti:.3} {ei:.6e}");
    }
    println!(
        "mesh {nx}x{ny} crossed, amplitude {amp}: fitted growth rate over [{t0}, {t1}] = {rate:.4} (linear theory 1.4928, ratio {:.4})",
        rate / 1.4928
    );
}

/// (times, η) sampled every `every` steps.
fn growth_history(case: &pmflow::app::CaseConfig, every: usize) -> (Vec<f64>, Vec<f64>) {
    let mut sim = two_phase::build_two_phase(case).unwrap();
    let lambda = case.interface.as_ref().unwrap().wavelength;
    let mut t = vec![0.0];
    let mut eta = vec![sim.interface_mode(lambda)];
    let mut times = PhaseTimes::default();
    for s in 1..=case.time.steps() {
        sim.step(case.time.dt, &mut times).unwrap();
        if s % every == 0 {
            t.push(sim.time);
            eta.push(sim.interface_mode(lambda));
        }
    }
    (t, eta)
}

/// Least-squares slope of ln η on `[t0, t1]`.
fn pmflow_fit(t: &[f64], eta: &[f64], t0: f64, t1: f64) -> f64 {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(eta)
        .filter(|(ti, e)| **ti >= t0 && **ti <= t1 && **e > 0.0)
        .map(|(ti, e)| (*ti, e.ln()))
        .collect();
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    sxy / sxx
}
