//! Linear algebra (a leaf layer): small dense kernels for cell-local solves, fixed sparsity
//! patterns with precomputed scatter positions, and sparse symmetric factorisations whose
//! symbolic analysis is reused (design.md §4). No other layer names faer types.

pub mod dense;
mod factor;
pub mod ordering;
pub mod sparse;

pub use dense::{cholesky_in_place, cholesky_solve_in_place, SaddleFactor};
pub use ordering::{dissect, nested_dissection, Dissection, Ordering};
pub use sparse::{
    Constraints, Factorization, GatherPlan, ReusePolicy, ScatterPlan, SolveInfo, SymmetricSolver,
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
}
