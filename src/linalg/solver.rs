//! [`LinearSolver`]: one global symmetric system of a fixed [`ScatterPlan`] pattern, solved by
//! the back-end a case chooses (docs/design.md#linear-solver-back-ends): faer's sparse
//! direct factorisations ([`SymmetricSolver`], the default, no system dependency) or PETSc's
//! Krylov solvers, algebraic multigrid and MUMPS (cargo feature `petsc`).

use super::SymmetricSolver;
use super::{Factorization, LinalgError, Ordering, ReusePolicy, ScatterPlan, SolveInfo};

/// Which library solves the global systems.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Backend {
    /// faer's supernodal `LLᵀ` / `LDLᵀ` with a reused symbolic analysis.
    #[default]
    Faer,
    /// PETSc (KSP + PC) configured by a run-time options string (cargo feature `petsc`).
    Petsc {
        /// PETSc options, e.g. `-ksp_type cg -pc_type hypre -ksp_rtol 1e-12`.
        options: String,
    },
    /// pmflow's conjugate gradients with the cell-wise low-rank (Sherman–Morrison–Woodbury)
    /// preconditioner, for the projections' facet systems only: the solver needs the cell
    /// matrices ([`LinearSolver::factor_cells`]).
    LowRankCg {
        /// Relative residual at which CG stops.
        rel_tol: f64,
        /// Iterations before the solve fails.
        max_iterations: usize,
    },
}

impl Backend {
    /// The faer back-end.
    pub fn is_faer(&self) -> bool {
        matches!(self, Backend::Faer)
    }

    /// Whether the solve stores a sparse factor of the whole system: always with faer; with
    /// PETSc when an option `…pc_type` is `cholesky` or `lu` (MUMPS, the default set). A
    /// Krylov set without one keeps the matrix and its preconditioner instead.
    pub fn factorises(&self) -> bool {
        match self {
            Backend::Faer => true,
            Backend::LowRankCg { .. } => false,
            Backend::Petsc { options } => {
                let tokens: Vec<&str> = options.split_whitespace().collect();
                tokens.windows(2).any(|w| {
                    w[0].starts_with('-')
                        && w[0].ends_with("pc_type")
                        && matches!(w[1], "cholesky" | "lu")
                })
            }
        }
    }
}

/// PETSc options: CG preconditioned by hypre BoomerAMG, relative tolerance 1e-12. Suits the
/// density projection, whose `ζ`-smoothing makes its facet system Laplacian-like (7–11
/// iterations on the 2D Rayleigh–Taylor cases, 235 on the 3D one;
/// docs/design.md#linear-solver-back-ends).
pub const PETSC_AMG_OPTIONS: &str = "-ksp_type cg -ksp_rtol 1e-12 -pc_type hypre";
/// PETSc options: MUMPS `LLᵀ` (SPD) or `LDLᵀ` (symmetric indefinite), one direct solve, in
/// MUMPS's own choice of ordering. The base of every system's default,
/// [`petsc_direct_options`] (measured fastest of the PETSc sets on pmflow's 2D and 3D cases;
/// on the momentum projection, `ζ = 0`, BoomerAMG needs ~700 CG iterations).
pub const PETSC_DIRECT_OPTIONS: &str =
    "-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type mumps";

/// The default PETSc options of every system of a `dimension`-D case: [`PETSC_DIRECT_OPTIONS`],
/// in 2D with MUMPS's approximate-minimum-fill ordering (`-mat_mumps_icntl_7 2`: the seed case
/// 1.24–1.37 s per step against 1.75–1.95 with MUMPS's choice), in 3D with MUMPS's choice
/// (which METIS, SCOTCH and PORD only match; AMF is 2.4× slower there).
pub fn petsc_direct_options(dimension: usize) -> String {
    if dimension == 2 {
        format!("{PETSC_DIRECT_OPTIONS} -mat_mumps_icntl_7 2")
    } else {
        PETSC_DIRECT_OPTIONS.to_string()
    }
}
/// PETSc options for the Stokes system without a factorisation: FGMRES preconditioned by an
/// upper-triangular Schur field split, GAMG on the facet-velocity block and on the
/// facet-pressure block `A_pp` itself as the Schur-complement approximation (`a11`; 27
/// iterations on the 2D coarse Rayleigh–Taylor case, 41 on the 3D one).
pub const PETSC_FIELDSPLIT_OPTIONS: &str = "-ksp_type fgmres -ksp_rtol 1e-12 -pc_type fieldsplit \
     -pc_fieldsplit_type schur -pc_fieldsplit_schur_fact_type upper \
     -pc_fieldsplit_schur_precondition a11 -fieldsplit_u_ksp_type preonly \
     -fieldsplit_u_pc_type gamg -fieldsplit_p_ksp_type preonly -fieldsplit_p_pc_type gamg";

/// Whether PETSc is compiled in (cargo feature `petsc`).
pub const PETSC_AVAILABLE: bool = cfg!(feature = "petsc");

/// The error of a build without the `petsc` feature asked for PETSc.
#[cfg(not(feature = "petsc"))]
fn petsc_missing() -> LinalgError {
    LinalgError::Petsc(
        "this pmflow was built without PETSc: install it (Debian: apt-get install petsc-dev \
         libopenblas0-serial pkg-config libclang-dev) and build with \
         `cargo build --release --features petsc`"
            .into(),
    )
}

/// A global symmetric system's solver, by back-end.
pub struct LinearSolver {
    engine: Engine,
}

enum Engine {
    Faer(SymmetricSolver),
    LowRank(Box<super::low_rank::LowRankCg>),
    #[cfg(feature = "petsc")]
    Petsc(Box<super::petsc::PetscSystem>),
}

impl LinearSolver {
    /// Prepares the solver of the plan's pattern: faer's symbolic analysis in `ordering`
    /// (`cell_points`: one point per cell, for geometric nested dissection), or a PETSc matrix
    /// and KSP from the options (an `Ldlt` system gets the fields `u` (signs +1) and `p`
    /// (signs −1) for `-pc_type fieldsplit`).
    ///
    /// # Errors
    /// A failed symbolic analysis, a PETSc error, or PETSc asked for in a build without it.
    pub fn new<const D: usize>(
        plan: &ScatterPlan,
        kind: Factorization,
        ordering: Ordering,
        cell_points: &[[f64; D]],
        backend: &Backend,
    ) -> Result<Self, LinalgError> {
        match backend {
            Backend::Faer => Ok(LinearSolver {
                engine: Engine::Faer(SymmetricSolver::analyse_with(
                    plan,
                    kind,
                    ordering,
                    cell_points,
                )?),
            }),
            #[cfg(feature = "petsc")]
            Backend::Petsc { options } => {
                use super::petsc::{PetscSystem, SystemKind};
                let system = match kind {
                    Factorization::Cholesky => SystemKind::Spd,
                    Factorization::Ldlt { signs } => SystemKind::SaddlePoint {
                        velocity: (0..signs.len()).filter(|&i| signs[i] > 0).collect(),
                        pressure: (0..signs.len()).filter(|&i| signs[i] < 0).collect(),
                    },
                };
                Ok(LinearSolver {
                    engine: Engine::Petsc(Box::new(PetscSystem::new(plan, system, options)?)),
                })
            }
            #[cfg(not(feature = "petsc"))]
            Backend::Petsc { .. } => Err(petsc_missing()),
            Backend::LowRankCg {
                rel_tol,
                max_iterations,
            } => Ok(LinearSolver {
                engine: Engine::LowRank(Box::new(super::low_rank::LowRankCg::new(
                    plan,
                    *rel_tol,
                    *max_iterations,
                )?)),
            }),
        }
    }

    /// `[n₁, n₂, n_S]` when faer factors the matrix as two halves and a separator.
    pub fn split_sizes(&self) -> Option<[usize; 3]> {
        match &self.engine {
            Engine::Faer(s) => s.split_sizes(),
            Engine::LowRank(_) => None,
            #[cfg(feature = "petsc")]
            Engine::Petsc(_) => None,
        }
    }

    /// Stored entries of faer's factor (0 with PETSc, whose preconditioner is opaque).
    pub fn factor_nnz(&self) -> usize {
        match &self.engine {
            Engine::Faer(s) => s.factor_nnz(),
            Engine::LowRank(_) => 0,
            #[cfg(feature = "petsc")]
            Engine::Petsc(_) => 0,
        }
    }

    /// Krylov iterations of the last solve (PETSc; `None` for faer's direct solves).
    pub fn krylov_iterations(&self) -> Option<usize> {
        match &self.engine {
            Engine::Faer(_) => None,
            Engine::LowRank(p) => Some(p.last_iterations),
            #[cfg(feature = "petsc")]
            Engine::Petsc(p) => Some(p.last_iterations),
        }
    }

    /// The method in a few words (`"faer"`, or PETSc's `"cg + hypre"`).
    pub fn description(&self) -> String {
        match &self.engine {
            Engine::Faer(_) => "faer".into(),
            Engine::LowRank(_) => "cg + low-rank cells".into(),
            #[cfg(feature = "petsc")]
            Engine::Petsc(p) => p.description(),
        }
    }

    /// Numeric factorisation (faer) or matrix copy and preconditioner set-up (PETSc) of the
    /// matrix with this pattern and `values`.
    ///
    /// # Errors
    /// A failed factorisation or preconditioner set-up.
    pub fn factor(&mut self, values: &[f64]) -> Result<(), LinalgError> {
        match &mut self.engine {
            Engine::Faer(s) => s.factor(values),
            Engine::LowRank(_) => Err(LinalgError::Factorization(
                "the low-rank CG needs the cell matrices (an unconstrained projection)".into(),
            )),
            #[cfg(feature = "petsc")]
            Engine::Petsc(p) => p.set_matrix(values),
        }
    }

    /// [`LinearSolver::factor`] of a matrix assembled (without constraints) from the cell
    /// matrices `cells` (`num_cells × local_dim²`, row-major), which the low-rank CG builds
    /// its preconditioner from; the other back-ends use `values` only.
    ///
    /// # Errors
    /// A failed factorisation or preconditioner set-up.
    pub fn factor_cells(&mut self, values: &[f64], cells: &[f64]) -> Result<(), LinalgError> {
        match &mut self.engine {
            Engine::LowRank(p) => p.factor(values, cells),
            _ => self.factor(values),
        }
    }

    /// Forgets the current factorisation (faer reuse).
    pub fn invalidate(&mut self) {
        match &mut self.engine {
            Engine::Faer(s) => s.invalidate(),
            Engine::LowRank(_) => {}
            #[cfg(feature = "petsc")]
            Engine::Petsc(_) => {}
        }
    }

    /// Solves `A X = B` in place for `ncols` right-hand sides stored column after column.
    ///
    /// # Errors
    /// A Krylov solve that did not converge (PETSc).
    ///
    /// # Panics
    /// faer: if [`LinearSolver::factor`] has not succeeded.
    pub fn solve_in_place(&mut self, rhs: &mut [f64], ncols: usize) -> Result<(), LinalgError> {
        self.solve_columns(rhs, ncols, false)
    }

    /// [`LinearSolver::solve_in_place`] for a correction `A d = r` of a residual `r` (an
    /// iterative-refinement step): a Krylov solve starts from zero, never from the previous
    /// solution, and does not replace it as the next solve's initial guess.
    ///
    /// # Errors
    /// A Krylov solve that did not converge (PETSc).
    pub fn solve_correction_in_place(
        &mut self,
        rhs: &mut [f64],
        ncols: usize,
    ) -> Result<(), LinalgError> {
        self.solve_columns(rhs, ncols, true)
    }

    #[cfg_attr(not(feature = "petsc"), allow(unused_variables))]
    fn solve_columns(
        &mut self,
        rhs: &mut [f64],
        ncols: usize,
        correction: bool,
    ) -> Result<(), LinalgError> {
        match &mut self.engine {
            Engine::Faer(s) => {
                s.solve_in_place(rhs, ncols);
                Ok(())
            }
            Engine::LowRank(p) => p.solve(rhs, ncols),
            #[cfg(feature = "petsc")]
            Engine::Petsc(p) => p.solve(rhs, ncols, correction),
        }
    }

    /// [`SymmetricSolver::solve_reusing`] with faer. PETSc reuses nothing across matrices
    /// (case files refuse the reuse keys with it): it sets the matrix up and solves.
    ///
    /// # Errors
    /// A failed factorisation, set-up or solve.
    pub fn solve_reusing(
        &mut self,
        plan: &ScatterPlan,
        values: &[f64],
        rhs: &mut [f64],
        ncols: usize,
        policy: &ReusePolicy,
    ) -> Result<SolveInfo, LinalgError> {
        match &mut self.engine {
            Engine::Faer(s) => s.solve_reusing(plan, values, rhs, ncols, policy),
            Engine::LowRank(_) => Err(LinalgError::Factorization(
                "the low-rank CG reuses no factorisation (case files refuse the reuse keys \
                 with it)"
                    .into(),
            )),
            #[cfg(feature = "petsc")]
            Engine::Petsc(p) => {
                let start = std::time::Instant::now();
                p.set_matrix(values)?;
                let factor_seconds = start.elapsed().as_secs_f64();
                p.solve(rhs, ncols, false)?;
                Ok(SolveInfo {
                    refactored: true,
                    iterations: p.last_iterations,
                    relative_residual: 0.0,
                    factor_seconds,
                    solve_seconds: start.elapsed().as_secs_f64() - factor_seconds,
                })
            }
        }
    }
}

/// Checks a PETSc options string on a small system of the given kind (`saddle`: two fields
/// `u`, `p`): PETSc must accept every option and read each of them during set-up and solve.
/// Case files call this before a run writes anything.
///
/// # Errors
/// PETSc's message naming the bad option, or PETSc not built in.
pub fn check_petsc_options(options: &str, saddle: bool) -> Result<(), LinalgError> {
    let (plan, kind, values) = chain_system(24, saddle);
    let backend = Backend::Petsc {
        options: options.to_string(),
    };
    let mut solver = LinearSolver::new::<1>(&plan, kind, Ordering::Amd, &[], &backend)?;
    solver.factor(&values)?;
    let mut rhs = vec![1.0; plan.num_dofs()];
    solver.solve_in_place(&mut rhs, 1)
}

/// A chain of `n − 1` two-dof elements, diagonally dominant: SPD, or (`saddle`)
/// quasi-definite with signs + on the first two thirds of the dofs and − on the last third.
fn chain_system(n: usize, saddle: bool) -> (ScatterPlan, Factorization, Vec<f64>) {
    let cell_dofs: Vec<u32> = (0..n as u32 - 1).flat_map(|i| [i, i + 1]).collect();
    let plan = ScatterPlan::build(n, 2, &cell_dofs);
    let split = 2 * n / 3;
    let sign = |i: usize| if saddle && i >= split { -1.0 } else { 1.0 };
    let (col_ptr, row_idx) = plan.pattern();
    let mut values = plan.zero_values();
    for c in 0..n {
        for k in col_ptr[c]..col_ptr[c + 1] {
            values[k] = if row_idx[k] == c { 4.0 * sign(c) } else { 1.0 };
        }
    }
    let kind = if saddle {
        Factorization::Ldlt {
            signs: (0..n).map(|i| sign(i) as i8).collect(),
        }
    } else {
        Factorization::Cholesky
    };
    (plan, kind, values)
}

#[cfg(all(test, feature = "petsc"))]
mod tests {
    use super::*;

    /// Solves the chain system for two right-hand-side columns with CG: twice, then as a
    /// correction, then once more; returns the Krylov iterations of each solve and the
    /// first two solutions.
    fn solve_sequence(options: &str) -> ([usize; 4], [Vec<f64>; 2]) {
        let (plan, kind, values) = chain_system(40, false);
        let backend = Backend::Petsc {
            options: options.into(),
        };
        let mut solver = LinearSolver::new::<1>(&plan, kind, Ordering::Amd, &[], &backend)
            .expect("PETSc system");
        solver.factor(&values).expect("set-up");
        let n = plan.num_dofs();
        let rhs: Vec<f64> = (0..2 * n).map(|i| 1.0 + (i % 7) as f64).collect();
        let mut its = [0; 4];
        let mut out: [Vec<f64>; 2] = Default::default();
        for pass in 0..4 {
            let mut x = rhs.clone();
            if pass == 2 {
                solver.solve_correction_in_place(&mut x, 2).expect("solve");
            } else {
                solver.solve_in_place(&mut x, 2).expect("solve");
            }
            its[pass] = solver.krylov_iterations().unwrap();
            if pass < 2 {
                out[pass] = x;
            }
        }
        (its, out)
    }

    /// `-ksp_initial_guess_nonzero` starts every column from its own previous solution:
    /// the same system solved again converges at once, to the same solution within the
    /// tolerance; a correction starts from zero and leaves that guess alone. Without the
    /// option every solve starts from zero and takes the same iterations.
    #[test]
    fn initial_guess_nonzero_restarts_each_column_from_its_solution() {
        let cg = "-ksp_type cg -pc_type jacobi -ksp_rtol 1e-10";
        let (cold, _) = solve_sequence(cg);
        assert!(cold[0] > 2, "{cold:?}");
        assert!(cold.iter().all(|&i| i == cold[0]), "{cold:?}");
        let (warm, [first, second]) = solve_sequence(&format!("{cg} -ksp_initial_guess_nonzero"));
        assert_eq!(warm[0], cold[0], "the first solve starts from zero");
        assert_eq!(warm[1], 0, "{warm:?}");
        assert_eq!(warm[2], cold[0], "a correction starts from zero");
        assert_eq!(
            warm[3], 0,
            "the correction did not replace the guess: {warm:?}"
        );
        let scale = first.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in first.iter().zip(&second) {
            assert!((a - b).abs() <= 1e-9 * scale, "{a} {b}");
        }
    }
}
