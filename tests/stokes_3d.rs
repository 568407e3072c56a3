//! HDG Stokes on tetrahedra: the manufactured solution on the unit cube
//! (`stokes::manufactured::cube`), no slip on every face, k = 1, 2 on three refinements of the
//! structured box (6 tetrahedra per cube): velocity and pressure rates, pointwise divergence
//! and normal jumps. k = 1 runs on 4³, 8³, 16³ cubes (its rate is still rising at 8³: 1.43
//! from 4³ to 8³, 1.86 from 8³ to 16³), k = 2 on 2³, 4³, 8³.

use pmflow::fem::{DgField, LagrangeTetrahedron};
use pmflow::mesh::cuboid;
use pmflow::stokes::diagnostics::{
    divergence_max, normal_jump_max, pressure_l2_error, velocity_l2_error,
};
use pmflow::stokes::manufactured::cube;
use pmflow::stokes::StokesInputs;
use pmflow::stokes::{BoundaryConditions, StokesParameters, StokesSolver};

/// `(h, ‖u − u_h‖, ‖p − p_h‖, max ∇·u_h, max normal jump)` on `n³` cubes.
fn solve(k: usize, n: usize) -> (f64, f64, f64, f64, f64) {
    let mesh = cuboid([[0.0; 3], [1.0; 3]], [n; 3], [false; 3]).unwrap();
    let mut solver = StokesSolver::new(
        &mesh,
        StokesParameters::new(k),
        &BoundaryConditions::no_slip(),
    )
    .unwrap();
    let one = DgField::interpolate(&mesh, &LagrangeTetrahedron::new(0), 1, |_, o| o[0] = 1.0);
    let force = |x: [f64; 3]| cube::steady_force(1.0, x);
    let sol = solver
        .solve(
            &mesh,
            &StokesInputs {
                density: &one,
                viscosity: &one,
                time_step: None,
                gravity: [0.0; 3],
                force: Some(&force),
            },
        )
        .unwrap();
    let eu = velocity_l2_error(&mesh, &sol.velocity, cube::velocity);
    let ep = pressure_l2_error(&mesh, &sol.pressure, cube::pressure);
    let div = divergence_max(&mesh, &sol.velocity);
    let jump = normal_jump_max(&mesh, &sol.velocity).max();
    println!(
        "k {k} n {n}: unknowns {} |u-u_h| {eu:.4e} |p-p_h| {ep:.4e} div {div:.2e} jump {jump:.2e} residual {:.1e}",
        sol.statistics.unknowns, sol.statistics.relative_residual
    );
    (1.0 / n as f64, eu, ep, div, jump)
}

#[test]
fn manufactured_solution_on_tetrahedra_converges_and_stays_divergence_free() {
    for (k, ns) in [(2, [2, 4, 8]), (1, [4, 8, 16])] {
        let runs: Vec<_> = ns.iter().map(|&n| solve(k, n)).collect();
        for r in &runs {
            assert!(r.3 <= 1e-12, "k {k}: max div {:e}", r.3);
            assert!(r.4 <= 1e-12, "k {k}: max normal jump {:e}", r.4);
        }
        // rates between the two finest meshes
        let (a, b) = (&runs[1], &runs[2]);
        let rate = |ea: f64, eb: f64| (ea / eb).ln() / (a.0 / b.0).ln();
        let (ru, rp) = (rate(a.1, b.1), rate(a.2, b.2));
        println!("k {k}: velocity rate {ru:.3}, pressure rate {rp:.3}");
        assert!(ru >= k as f64 + 0.85, "k {k}: velocity rate {ru}");
        assert!(rp >= k as f64 - 0.15, "k {k}: pressure rate {rp}");
    }
}
