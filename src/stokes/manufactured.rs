//! Manufactured solutions for the Stokes tests and the convergence study (docs/validation.md#hdg-stokes-manufactured-solutions),
//! and [`solve_manufactured`], which solves one of them and measures the errors.
//!
//! With `a(s) = s²(1−s)²`, the velocity of the reference unit tests is
//! `U = (a(x) a'(y), −a(y) a'(x))` (`a'(s) = 2s − 6s² + 4s³`), divergence-free and zero on the
//! boundary of the unit square, with pressure `P = x(1 − x)`.
//!
//! * steady: `ν = 1`, `f = ∇P − ∇·(2ν ε(U)) = ∇P − ν ΔU`;
//! * unsteady (validation.md#hdg-stokes-manufactured-solutions): `u = sin t U`, `p = sin t P`, `f = cos t U + sin t (∇P − ΔU)`;
//! * variable coefficients (ours): `ρ = 2 + cos πx cos πy`, `μ = 2 + cos πx sin πy` (both
//!   ranging over `[1, 3]`), one Backward-Euler step from `u* = U/2` with gravity `g`:
//!   `f = ρ (U − U/2)/Δt − 2 ε(U) ∇μ − μ ΔU + ∇P − ρ g`, so that `(U, P)` solves method.md#hdg-stokes-step exactly.

use super::diagnostics::{
    boundary_normal_leak, divergence_l2, normal_jump_max, pressure_l2_error, velocity_l2_error,
};
use super::element::StokesCell;
use super::{
    constant_field_on, BackwardEuler, BoundaryConditions, StokesError, StokesInputs,
    StokesParameters, StokesSolution, StokesSolver, StokesStatistics,
};
use crate::fem::{DgField, LagrangeCell, LagrangeTriangle};
use crate::mesh::Mesh;
use std::f64::consts::PI;
use std::time::Instant;

fn a(s: f64) -> f64 {
    s * s * (1.0 - s) * (1.0 - s)
}
fn da(s: f64) -> f64 {
    2.0 * s - 6.0 * s * s + 4.0 * s * s * s
}
fn d2a(s: f64) -> f64 {
    2.0 - 12.0 * s + 12.0 * s * s
}
fn d3a(s: f64) -> f64 {
    -12.0 + 24.0 * s
}

/// The velocity `U(x)` of validation.md#hdg-stokes-manufactured-solutions.
pub fn velocity(x: [f64; 2]) -> [f64; 2] {
    [a(x[0]) * da(x[1]), -a(x[1]) * da(x[0])]
}

/// `∇U`, `grad[r][c] = ∂_c U_r`.
pub fn velocity_gradient(x: [f64; 2]) -> [[f64; 2]; 2] {
    let (s, t) = (x[0], x[1]);
    [
        [da(s) * da(t), a(s) * d2a(t)],
        [-a(t) * d2a(s), -da(t) * da(s)],
    ]
}

/// `ΔU`.
pub fn velocity_laplacian(x: [f64; 2]) -> [f64; 2] {
    let (s, t) = (x[0], x[1]);
    [
        d2a(s) * da(t) + a(s) * d3a(t),
        -a(t) * d3a(s) - d2a(t) * da(s),
    ]
}

/// The pressure `P(x) = x(1 − x)` of validation.md#hdg-stokes-manufactured-solutions.
pub fn pressure(x: [f64; 2]) -> f64 {
    x[0] * (1.0 - x[0])
}

/// `∇P`.
pub fn pressure_gradient(x: [f64; 2]) -> [f64; 2] {
    [1.0 - 2.0 * x[0], 0.0]
}

/// Steady force `f = ∇P − ν ΔU` for constant viscosity `ν` (validation.md#hdg-stokes-manufactured-solutions).
pub fn steady_force(nu: f64, x: [f64; 2]) -> [f64; 2] {
    let l = velocity_laplacian(x);
    let g = pressure_gradient(x);
    [g[0] - nu * l[0], g[1] - nu * l[1]]
}

/// Unsteady force of validation.md#hdg-stokes-manufactured-solutions at time `t` (`ν = 1`): `cos t U + sin t (∇P − ΔU)`.
pub fn unsteady_force(t: f64, x: [f64; 2]) -> [f64; 2] {
    let u = velocity(x);
    let s = steady_force(1.0, x);
    [
        t.cos() * u[0] + t.sin() * s[0],
        t.cos() * u[1] + t.sin() * s[1],
    ]
}

/// The variable-density, variable-viscosity Backward-Euler problem (module docs).
#[derive(Clone, Copy, Debug)]
pub struct VariableCoefficients {
    /// Time step `Δt`.
    pub dt: f64,
    /// Gravity `g`.
    pub gravity: [f64; 2],
}

impl VariableCoefficients {
    /// Density `ρ = 2 + cos πx cos πy ∈ [1, 3]`.
    pub fn density(x: [f64; 2]) -> f64 {
        2.0 + (PI * x[0]).cos() * (PI * x[1]).cos()
    }
    /// Viscosity `μ = 2 + cos πx sin πy ∈ [1, 3]`.
    pub fn viscosity(x: [f64; 2]) -> f64 {
        2.0 + (PI * x[0]).cos() * (PI * x[1]).sin()
    }
    /// `∇μ`.
    pub fn viscosity_gradient(x: [f64; 2]) -> [f64; 2] {
        [
            -PI * (PI * x[0]).sin() * (PI * x[1]).sin(),
            PI * (PI * x[0]).cos() * (PI * x[1]).cos(),
        ]
    }
    /// `u* = U/2`.
    pub fn previous_velocity(x: [f64; 2]) -> [f64; 2] {
        let u = velocity(x);
        [0.5 * u[0], 0.5 * u[1]]
    }
    /// `f = ρ (U − u*)/Δt − 2 ε(U)∇μ − μ ΔU + ∇P − ρ g`.
    pub fn force(&self, x: [f64; 2]) -> [f64; 2] {
        let rho = Self::density(x);
        let mu = Self::viscosity(x);
        let dmu = Self::viscosity_gradient(x);
        let u = velocity(x);
        let us = Self::previous_velocity(x);
        let g = velocity_gradient(x);
        let l = velocity_laplacian(x);
        let dp = pressure_gradient(x);
        let mut f = [0.0; 2];
        for r in 0..2 {
            let strain_dmu: f64 = (0..2).map(|c| (g[r][c] + g[c][r]) * dmu[c]).sum();
            f[r] = rho * (u[r] - us[r]) / self.dt - strain_dmu - mu * l[r] + dp[r]
                - rho * self.gravity[r];
        }
        f
    }
}

/// Which manufactured problem [`solve_manufactured`] solves.
#[derive(Clone, Copy, Debug)]
pub enum ManufacturedProblem {
    /// Steady Stokes of validation.md#hdg-stokes-manufactured-solutions (`ν = 1`,
    /// [`steady_force`]).
    Steady,
    /// One Backward-Euler step with the smooth, non-constant `ρ, μ ∈ [1, 3]` of
    /// [`VariableCoefficients`], given as DG `P_k` interpolants.
    Variable(VariableCoefficients),
}

/// Errors and diagnostics of one manufactured-solution solve.
#[derive(Clone, Debug)]
pub struct ManufacturedResult {
    /// `‖u − u_h‖_{L²}`.
    pub u_l2_error: f64,
    /// `‖p − p_h‖_{L²}` (means subtracted).
    pub p_l2_error: f64,
    /// `‖∇·u_h‖_{L²}`.
    pub div_u_l2: f64,
    /// Largest interior normal jump (Gauss and end points).
    pub normal_jump_max: f64,
    /// Largest boundary normal leak `|u_h·n − ū_h·n|`.
    pub boundary_leak_max: f64,
    /// Wall time of set-up and solve (s).
    pub wall_s: f64,
    /// Solver statistics.
    pub statistics: StokesStatistics,
}

/// Solves the manufactured `problem` on `mesh` (the unit square, no-slip) and measures it.
///
/// # Errors
/// Any [`StokesError`] of the solver.
pub fn solve_manufactured(
    mesh: &Mesh,
    params: StokesParameters,
    problem: ManufacturedProblem,
) -> Result<ManufacturedResult, StokesError> {
    let k = params.degree;
    let start = Instant::now();
    let mut solver = StokesSolver::new(mesh, params, &BoundaryConditions::no_slip())?;
    let solution = match problem {
        ManufacturedProblem::Steady => {
            solve_steady_with(&mut solver, mesh, &|x: [f64; 2]| steady_force(1.0, x))?
        }
        ManufacturedProblem::Variable(v) => {
            let basis = LagrangeTriangle::new(k);
            let rho = DgField::interpolate(mesh, &basis, 1, |x, o| {
                o[0] = VariableCoefficients::density(x)
            });
            let mu = DgField::interpolate(mesh, &basis, 1, |x, o| {
                o[0] = VariableCoefficients::viscosity(x)
            });
            let us = DgField::interpolate(mesh, &basis, 2, |x, o| {
                o.copy_from_slice(&VariableCoefficients::previous_velocity(x))
            });
            let force = |x: [f64; 2]| v.force(x);
            solver.solve(
                mesh,
                &StokesInputs {
                    density: &rho,
                    viscosity: &mu,
                    time_step: Some(BackwardEuler {
                        dt: v.dt,
                        previous_velocity: &us,
                    }),
                    gravity: v.gravity,
                    force: Some(&force),
                },
            )?
        }
    };
    Ok(measure(mesh, solution, start, velocity, pressure))
}

/// One steady solve with `ρ = μ = 1`, no gravity and the body force `force`, in any dimension.
fn solve_steady_with<const D: usize, C: StokesCell<D>>(
    solver: &mut StokesSolver<D, C>,
    mesh: &Mesh<D, C>,
    force: super::BodyForce<'_, D>,
) -> Result<StokesSolution, StokesError> {
    let one = constant_field_on(mesh, 1.0);
    solver.solve(
        mesh,
        &StokesInputs {
            density: &one,
            viscosity: &one,
            time_step: None,
            gravity: [0.0; D],
            force: Some(force),
        },
    )
}

/// The errors against the exact `(u, p)` and the divergence diagnostics of a solve set up at
/// `start`, in any dimension.
fn measure<const D: usize, C: LagrangeCell<D>>(
    mesh: &Mesh<D, C>,
    solution: StokesSolution,
    start: Instant,
    u: impl Fn([f64; D]) -> [f64; D] + Sync,
    p: impl Fn([f64; D]) -> f64 + Sync,
) -> ManufacturedResult {
    let wall_s = start.elapsed().as_secs_f64();
    let leak = boundary_normal_leak(
        mesh,
        &solution.velocity,
        &solution.facet_velocity,
        &solution.facet_velocity_space,
    );
    ManufacturedResult {
        u_l2_error: velocity_l2_error(mesh, &solution.velocity, u),
        p_l2_error: pressure_l2_error(mesh, &solution.pressure, p),
        div_u_l2: divergence_l2(mesh, &solution.velocity),
        normal_jump_max: normal_jump_max(mesh, &solution.velocity).max(),
        boundary_leak_max: leak.max(),
        wall_s,
        statistics: solution.statistics,
    }
}

/// The manufactured solution on the unit cube (3D): the velocity `U = ∇ × (ψ, ψ, ψ)` with
/// `ψ = a(x) a(y) a(z)`, divergence-free and zero on the boundary of the cube (`a` and `a'`
/// vanish at 0 and 1), and the pressure `P = cos πx cos πy cos πz` (zero mean); steady, `μ = 1`:
/// `f = ∇P − ΔU` (validation.md#hdg-stokes-manufactured-solutions).
pub mod cube {
    use super::{a, d2a, d3a, da, measure, solve_steady_with, ManufacturedResult, PI};
    use crate::mesh::{Mesh, Tetrahedron};
    use crate::stokes::{BoundaryConditions, StokesError, StokesParameters, StokesSolver};

    /// Solves the steady problem (`μ = ρ = 1`, no slip on every face) on `mesh` (the unit
    /// cube) and measures it, as [`super::solve_manufactured`] in 2D.
    ///
    /// # Errors
    /// Any [`StokesError`] of the solver.
    pub fn solve_steady(
        mesh: &Mesh<3, Tetrahedron>,
        params: StokesParameters,
    ) -> Result<ManufacturedResult, StokesError> {
        let start = std::time::Instant::now();
        let mut solver = StokesSolver::new(mesh, params, &BoundaryConditions::no_slip())?;
        let solution = solve_steady_with(&mut solver, mesh, &|x: [f64; 3]| steady_force(1.0, x))?;
        Ok(measure(mesh, solution, start, velocity, pressure))
    }

    /// `a` and its first three derivatives at `s`.
    fn derivatives(s: f64) -> [f64; 4] {
        [a(s), da(s), d2a(s), d3a(s)]
    }

    /// `∂^orders ψ` for `ψ = a(x) a(y) a(z)` (derivative order per direction).
    fn term(x: [f64; 3], orders: [usize; 3]) -> f64 {
        (0..3).map(|d| derivatives(x[d])[orders[d]]).product()
    }

    /// `∇ × (φ, φ, φ) = (∂_y φ − ∂_z φ, ∂_z φ − ∂_x φ, ∂_x φ − ∂_y φ)` for `φ = ∂^base ψ`.
    fn curl_of(x: [f64; 3], base: [usize; 3]) -> [f64; 3] {
        let d = |i: usize| {
            let mut o = base;
            o[i] += 1;
            term(x, o)
        };
        [d(1) - d(2), d(2) - d(0), d(0) - d(1)]
    }

    /// The velocity `U(x)`.
    pub fn velocity(x: [f64; 3]) -> [f64; 3] {
        curl_of(x, [0, 0, 0])
    }

    /// `ΔU = ∇ × (Δψ, Δψ, Δψ)`.
    pub fn velocity_laplacian(x: [f64; 3]) -> [f64; 3] {
        let mut l = [0.0; 3];
        for d in 0..3 {
            let mut o = [0; 3];
            o[d] = 2;
            let c = curl_of(x, o);
            (0..3).for_each(|i| l[i] += c[i]);
        }
        l
    }

    /// The pressure `P(x)`.
    pub fn pressure(x: [f64; 3]) -> f64 {
        (PI * x[0]).cos() * (PI * x[1]).cos() * (PI * x[2]).cos()
    }

    /// `∇P`.
    pub fn pressure_gradient(x: [f64; 3]) -> [f64; 3] {
        let (c, s) = (x.map(|v| (PI * v).cos()), x.map(|v| (PI * v).sin()));
        [
            -PI * s[0] * c[1] * c[2],
            -PI * c[0] * s[1] * c[2],
            -PI * c[0] * c[1] * s[2],
        ]
    }

    /// The steady force `f = ∇P − μ ΔU`.
    pub fn steady_force(mu: f64, x: [f64; 3]) -> [f64; 3] {
        let (g, l) = (pressure_gradient(x), velocity_laplacian(x));
        std::array::from_fn(|i| g[i] - mu * l[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Derivatives against central differences; divergence-free; zero on the boundary.
    #[test]
    fn derivatives_are_consistent() {
        let h = 1e-5;
        for x in [[0.3, 0.7], [0.11, 0.52], [0.9, 0.2]] {
            let g = velocity_gradient(x);
            for c in 0..2 {
                let mut xp = x;
                let mut xm = x;
                xp[c] += h;
                xm[c] -= h;
                for r in 0..2 {
                    let fd = (velocity(xp)[r] - velocity(xm)[r]) / (2.0 * h);
                    assert!((fd - g[r][c]).abs() < 1e-8);
                }
                let fd = (VariableCoefficients::viscosity(xp)
                    - VariableCoefficients::viscosity(xm))
                    / (2.0 * h);
                assert!((fd - VariableCoefficients::viscosity_gradient(x)[c]).abs() < 1e-8);
            }
            assert!((g[0][0] + g[1][1]).abs() < 1e-15);
            let l = velocity_laplacian(x);
            for r in 0..2 {
                let mut lap = 0.0;
                for c in 0..2 {
                    let mut xp = x;
                    let mut xm = x;
                    xp[c] += 1e-4;
                    xm[c] -= 1e-4;
                    lap += (velocity(xp)[r] - 2.0 * velocity(x)[r] + velocity(xm)[r]) / 1e-8;
                }
                assert!((lap - l[r]).abs() < 1e-6, "{lap} {}", l[r]);
            }
        }
        for t in [0.0, 0.4, 1.0] {
            for x in [[t, 0.0], [t, 1.0], [0.0, t], [1.0, t]] {
                let u = velocity(x);
                assert!(u[0].abs() < 1e-15 && u[1].abs() < 1e-15);
            }
        }
    }
}
