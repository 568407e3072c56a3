//! Linear algebra (a leaf layer): small dense kernels for cell-local solves, fixed sparsity
//! patterns with precomputed scatter positions, and sparse symmetric factorisations whose
//! symbolic analysis is reused, behind one [`LinearSolver`] with a faer or PETSc back-end (docs/design.md#performance-architecture). No other layer names faer types.

pub mod dense;
mod factor;
mod low_rank;
pub mod ordering;
#[cfg(feature = "petsc")]
mod petsc;
mod solver;
pub mod sparse;

pub use dense::{cholesky_in_place, cholesky_solve_in_place, SaddleFactor};
pub use ordering::{dissect, metis_dissect, nested_dissection, Dissection, Ordering};
pub use solver::{
    check_petsc_options, petsc_direct_options, Backend, LinearSolver, PETSC_AMG_OPTIONS,
    PETSC_AVAILABLE, PETSC_DIRECT_OPTIONS, PETSC_FIELDSPLIT_OPTIONS,
};
pub use sparse::{
    exact_factor_nnz, Constraints, Factorization, GatherPlan, ReusePolicy, ScatterPlan, SolveInfo,
    SymmetricSolver,
};

/// Errors of the linear-algebra layer.
#[derive(Debug, thiserror::Error)]
pub enum LinalgError {
    /// A dense Cholesky factorisation met a non-positive pivot.
    #[error("matrix is not positive definite (pivot {index} = {value:e})")]
    NotPositiveDefinite {
        /// Pivot index.
        index: usize,
        /// Pivot value.
        value: f64,
    },
    /// The sparse factorisation failed.
    #[error("sparse factorisation failed: {0}")]
    Factorization(String),
    /// pmflow's own Krylov solve did not converge or broke down.
    #[error("{0}")]
    Krylov(String),
    /// PETSc reported an error, a Krylov solve did not converge, or PETSc is not built in.
    #[error("PETSc: {0}")]
    Petsc(String),
}

/// Test fixture: the bilinear-element pattern of an `n × n` grid of unit squares and the
/// square centres.
#[cfg(test)]
pub(crate) fn bilinear_grid(n: usize) -> (ScatterPlan, Vec<[f64; 2]>) {
    let v = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut dofs = Vec::new();
    let mut pts = Vec::new();
    for j in 0..n {
        for i in 0..n {
            dofs.extend([v(i, j), v(i + 1, j), v(i, j + 1), v(i + 1, j + 1)]);
            pts.push([i as f64 + 0.5, j as f64 + 0.5]);
        }
    }
    (ScatterPlan::build((n + 1) * (n + 1), 4, &dofs), pts)
}
