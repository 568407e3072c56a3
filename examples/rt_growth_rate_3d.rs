//! Linear growth rate of the 3D Rayleigh–Taylor case (docs/validation.md#3d-rayleigh-taylor):
//! runs `cases/rayleigh_taylor_3d.toml` with a small amplitude of both interface modes on a
//! box of `N × N × (H N)` cubes of height `H W` (interface at mid-height) and fits
//! d ln η / dt of the cos(2πx/W) and cos(2πy/W) modes over a window.
//!
//! `cargo run --release --example rt_growth_rate_3d -- N [H] [AMPLITUDE] [T0 T1] [--set KEY=VALUE]...`
//!
//! Defaults: N = 8, H = 2 (the walls W away from the interface change the linear rate by
//! less than 1e-5: the finite-depth factor is tanh(2π)), amplitude 1e-3 W, window
//! t ∈ [1.3, 2.3], `zeta_density` = 50 N (docs/method.md#the-regularisation-zeta).

use pmflow::app::config::load_case_3d;
use pmflow::app::growth::{growth_rate_3d, LINEAR_THEORY_RATE};
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut pos, mut set) = (Vec::new(), Vec::new());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--set" {
            match it.next() {
                Some(v) => set.push(v.clone()),
                None => fail("--set needs KEY=VALUE"),
            }
        } else {
            pos.push(a.clone());
        }
    }
    let num = |i: usize, d: f64| {
        pos.get(i).map_or(d, |s| {
            s.parse()
                .unwrap_or_else(|_| fail(&format!("argument {} `{s}` is not a number", i + 1)))
        })
    };
    let n = num(0, 8.0) as usize;
    let h = num(1, 2.0);
    let (amp, t0, t1) = (num(2, 1e-3), num(3, 1.3), num(4, 2.3));
    let nz = (h * n as f64).round() as usize;
    let mut all = vec![
        format!("mesh.cells=[{n},{n},{nz}]"),
        format!("mesh.domain=[[0.0,0.0,0.0],[1.0,1.0,{h:?}]]"),
        format!("interface.z0={:?}", 0.5 * h),
        format!("interface.amplitude=[{amp:?},{amp:?}]"),
        format!("two_phase.zeta_density={:?}", 50.0 * n as f64),
        "output.every=0".into(),
    ];
    all.extend(set);
    let path = Path::new("cases/rayleigh_taylor_3d.toml");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| fail(&e.to_string()));
    let case = match load_case_3d(path, &text, &all) {
        Ok(Some(c)) => c,
        Ok(None) => fail("cases/rayleigh_taylor_3d.toml is not a 3D case"),
        Err(e) => fail(&e.to_string()),
    };
    let bar = pmflow::app::progress::bar(0);
    let start = std::time::Instant::now();
    let fits = growth_rate_3d(&case, 1, t0, t1, |s, steps| {
        bar.set_length(steps as u64);
        bar.set_position(s as u64);
    })
    .unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(1)
    });
    bar.finish_and_clear();
    for (i, t) in fits[0].time.iter().enumerate() {
        println!(
            "{t:.3} {:.6e} {:.6e}",
            fits[0].amplitude[i], fits[1].amplitude[i]
        );
    }
    for (fit, axis) in fits.iter().zip(["x", "y"]) {
        println!(
            "box {n}x{n}x{nz} cubes (height {h} W), dt {}, amplitude {amp}: mode {axis}: fitted growth rate over [{t0}, {t1}] = {:.4} (linear theory {LINEAR_THEORY_RATE}, ratio {:.4})",
            case.time.dt,
            fit.rate,
            fit.rate / LINEAR_THEORY_RATE
        );
    }
    println!("{:.0} s", start.elapsed().as_secs_f64());
}

fn fail(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2)
}
