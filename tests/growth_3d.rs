//! Linear growth rate of the 3D Rayleigh–Taylor case (docs/validation.md#3d-rayleigh-taylor):
//! both interface modes, cos(2πx/W) and cos(2πy/W), of amplitude 1e-3 W grow at the rate of
//! linear theory, 1.4928 √(g/W) (the 2D value: each mode has wavenumber 2π/W).
//!
//! Measured with `examples/rt_growth_rate_3d` (window t ∈ [1.3, 2.3], Δt = 0.02, 20 random
//! particles per tetrahedron, ζ = 50/h, a W × W × 2W box with the interface at mid-height):
//! k = 2 on 6 × 6 × 12 cubes gives 0.961 and 0.955 of linear theory for the x and y modes
//! with η sampled every 10 steps, 0.934 and 0.969 sampled every step (this test); k = 1 is
//! noisier and under-resolved at the meshes a test can afford (0.91 / 0.81 on 6 × 6 × 12,
//! 0.85 / 0.87 on 8 × 8 × 16). The test runs the k = 2 mesh and asserts 10 %.

use pmflow::app::config::load_case_3d;
use pmflow::app::growth::{growth_rate_3d, LINEAR_THEORY_RATE};
use std::path::Path;

#[test]
fn both_modes_grow_within_10_percent_of_linear_theory_at_k2() {
    let path = Path::new("cases/rayleigh_taylor_3d.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let sets: Vec<String> = [
        "mesh.cells=[6,6,12]",
        "mesh.domain=[[0.0,0.0,0.0],[1.0,1.0,2.0]]",
        "interface.z0=1.0",
        "interface.amplitude=[1e-3,1e-3]",
        "two_phase.zeta_density=300.0",
        "discretisation.k=2",
        "time.dt=0.02",
        "output.every=0",
    ]
    .map(String::from)
    .to_vec();
    let case = load_case_3d(path, &text, &sets).unwrap().unwrap();
    let fits = growth_rate_3d(&case, 1, 1.3, 2.3, |_, _| {}).unwrap();
    for (fit, axis) in fits.iter().zip(["x", "y"]) {
        let ratio = fit.rate / LINEAR_THEORY_RATE;
        println!("mode {axis}: rate {:.4}, ratio {ratio:.4}", fit.rate);
        assert!(
            (ratio - 1.0).abs() <= 0.1,
            "mode {axis}: rate {} (ratio {ratio})",
            fit.rate
        );
        // exponential growth: the mode is at least 4× larger at the end of the window
        let (first, last) = (fit.amplitude[0], *fit.amplitude.last().unwrap());
        assert!(
            first > 0.0 && last > 4.0 * first,
            "mode {axis}: η from {first:e} to {last:e}"
        );
    }
}
