//! Per-phase timing of one translating-pulse level (development aid):
//! `cargo run --release --example profile_pulse -- K LEVEL`.
use pmflow::app::{load_case, scalar};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let k: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(1);
    let level: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(3);
    let case = load_case(std::path::Path::new("cases/pulse.toml"), &[]).unwrap();
    let c = scalar::refined(&case.config, k, level);
    let t0 = std::time::Instant::now();
    let mut s = scalar::build_scalar(&c).unwrap();
    println!("setup {:.3}s", t0.elapsed().as_secs_f64());
    let (mut adv, mut proj) = (0.0, 0.0);
    let mut tim = pmflow::projection::ProjectionTimings::default();
    let steps = c.time.steps();
    for _ in 0..steps {
        let r = s.step(c.time.dt).unwrap();
        adv += r.times.advect;
        proj += r.times.project_density;
        let t = s.projection.last_timings();
        tim.assemble += t.assemble;
        tim.factor += t.factor;
        tim.solve += t.solve;
        tim.back_substitute += t.back_substitute;
    }
    let n = steps as f64;
    println!("per step: advect {:.4} project {:.4} (assemble {:.4} factor {:.4} solve {:.4} back {:.4}) unknowns {} nnzL {}",
        adv / n, proj / n, tim.assemble / n, tim.factor / n, tim.solve / n, tim.back_substitute / n, s.projection.num_unknowns(), s.projection.factor_nnz());
}
