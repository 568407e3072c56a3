//! Fixed sparsity patterns with precomputed scatter positions, and sparse symmetric solvers
//! (faer LLᵀ / LDLᵀ) whose symbolic analysis is done once per pattern.

use super::factor::{DirectFactor, SplitFactor, SOLVE_COLUMNS};
use super::LinalgError;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{MatMut, Side};
use rayon::prelude::*;

/// Column-compressed pattern of an assembled (condensed) system plus, for every cell, the index
/// into the value array of each entry of its local `d × d` matrix.
///
/// The pattern is symmetric and complete (both triangles are stored).
#[derive(Clone, Debug)]
pub struct ScatterPlan {
    num_dofs: usize,
    local_dim: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// `positions[(c * d + i) * d + j]`: value index of (row `dof_i`, column `dof_j`).
    positions: Vec<u32>,
    diagonal: Vec<usize>,
    cell_dofs: Vec<u32>,
}

impl ScatterPlan {
    /// Builds the pattern of `Σ_c P_cᵀ A_c P_c` where `cell_dofs` holds `local_dim` global dofs
    /// per cell (repeats inside a cell are allowed and summed).
    pub fn build(num_dofs: usize, local_dim: usize, cell_dofs: &[u32]) -> Self {
        assert_eq!(cell_dofs.len() % local_dim, 0);
        let nc = cell_dofs.len() / local_dim;
        // dof -> cells adjacency (CSR)
        let mut count = vec![0usize; num_dofs + 1];
        for &d in cell_dofs {
            count[d as usize + 1] += 1;
        }
        for i in 0..num_dofs {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut dof_cells = vec![0u32; cell_dofs.len()];
        for (k, &d) in cell_dofs.iter().enumerate() {
            dof_cells[fill[d as usize]] = (k / local_dim) as u32;
            fill[d as usize] += 1;
        }
        let mut col_ptr = Vec::with_capacity(num_dofs + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::new();
        let mut rows: Vec<usize> = Vec::new();
        for d in 0..num_dofs {
            rows.clear();
            for &c in &dof_cells[count[d]..count[d + 1]] {
                let c = c as usize;
                rows.extend(
                    cell_dofs[c * local_dim..(c + 1) * local_dim]
                        .iter()
                        .map(|&r| r as usize),
                );
            }
            rows.sort_unstable();
            rows.dedup();
            if rows.binary_search(&d).is_err() {
                // an unused dof still gets a diagonal entry
                rows.push(d);
                rows.sort_unstable();
            }
            row_idx.extend_from_slice(&rows);
            col_ptr.push(row_idx.len());
        }
        let find = |row: usize, col: usize| -> usize {
            let s = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            col_ptr[col] + s.binary_search(&row).expect("entry in pattern")
        };
        let mut positions = Vec::with_capacity(nc * local_dim * local_dim);
        for c in 0..nc {
            let dofs = &cell_dofs[c * local_dim..(c + 1) * local_dim];
            for &r in dofs {
                for &cc in dofs {
                    positions.push(find(r as usize, cc as usize) as u32);
                }
            }
        }
        let diagonal = (0..num_dofs).map(|d| find(d, d)).collect();
        ScatterPlan {
            num_dofs,
            local_dim,
            col_ptr,
            row_idx,
            positions,
            diagonal,
            cell_dofs: cell_dofs.to_vec(),
        }
    }

    /// Number of rows/columns.
    pub fn num_dofs(&self) -> usize {
        self.num_dofs
    }
    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }
    /// Local matrix dimension `d`.
    pub fn local_dim(&self) -> usize {
        self.local_dim
    }
    /// Number of cells.
    pub fn num_cells(&self) -> usize {
        self.cell_dofs.len() / self.local_dim
    }
    /// The pattern `(col_ptr, row_idx)` (both triangles).
    pub fn pattern(&self) -> (&[usize], &[usize]) {
        (&self.col_ptr, &self.row_idx)
    }
    /// Global dofs of cell `c`.
    #[inline]
    pub fn cell_dofs(&self, c: usize) -> &[u32] {
        &self.cell_dofs[c * self.local_dim..(c + 1) * self.local_dim]
    }
    /// All cells' global dofs, `num_cells × local_dim`, row-major.
    pub fn all_cell_dofs(&self) -> &[u32] {
        &self.cell_dofs
    }
    /// Position in the values of every diagonal entry `(d, d)`.
    pub fn diagonal_positions(&self) -> &[usize] {
        &self.diagonal
    }
    /// Zeroed value array for this pattern.
    pub fn zero_values(&self) -> Vec<f64> {
        vec![0.0; self.nnz()]
    }

    /// `values += P_cᵀ local P_c` and `rhs += P_cᵀ local_rhs` for cell `c`, with symmetric
    /// elimination of constrained dofs (`u_d = g_d`): constrained rows are skipped and
    /// constrained columns are moved to the right side. `local` is row-major `d × d`
    /// (row = test). No search, no allocation.
    #[inline]
    pub fn add_cell(
        &self,
        c: usize,
        local: &[f64],
        local_rhs: &[f64],
        constraints: Option<&Constraints>,
        values: &mut [f64],
        rhs: &mut [f64],
    ) {
        let d = self.local_dim;
        let dofs = self.cell_dofs(c);
        let pos = &self.positions[c * d * d..(c + 1) * d * d];
        match constraints {
            None => {
                for i in 0..d {
                    rhs[dofs[i] as usize] += local_rhs[i];
                    for j in 0..d {
                        values[pos[i * d + j] as usize] += local[i * d + j];
                    }
                }
            }
            Some(cons) => {
                for i in 0..d {
                    let di = dofs[i] as usize;
                    if cons.fixed[di] {
                        continue;
                    }
                    rhs[di] += local_rhs[i];
                    for j in 0..d {
                        let dj = dofs[j] as usize;
                        if cons.fixed[dj] {
                            rhs[di] -= local[i * d + j] * cons.value[dj];
                        } else {
                            values[pos[i * d + j] as usize] += local[i * d + j];
                        }
                    }
                }
            }
        }
    }

    /// `values += P_cᵀ local P_c` only: constrained rows and columns are skipped (their
    /// right-side part is added by [`ScatterPlan::add_cell_rhs`]).
    #[inline]
    pub fn add_cell_matrix(
        &self,
        c: usize,
        local: &[f64],
        constraints: Option<&Constraints>,
        values: &mut [f64],
    ) {
        let d = self.local_dim;
        let dofs = self.cell_dofs(c);
        let pos = &self.positions[c * d * d..(c + 1) * d * d];
        for i in 0..d {
            if constraints.is_some_and(|cons| cons.fixed[dofs[i] as usize]) {
                continue;
            }
            for j in 0..d {
                if constraints.is_some_and(|cons| cons.fixed[dofs[j] as usize]) {
                    continue;
                }
                values[pos[i * d + j] as usize] += local[i * d + j];
            }
        }
    }

    /// The gather form of [`ScatterPlan::add_cell_matrix`] over all cells in cell order (see
    /// [`GatherPlan`]) for the given constraints.
    pub fn gather_plan(&self, constraints: Option<&Constraints>) -> GatherPlan {
        let d = self.local_dim;
        let free = |dof: u32| constraints.is_none_or(|cons| !cons.fixed[dof as usize]);
        let mut ptr = vec![0u32; self.nnz() + 1];
        let each = |f: &mut dyn FnMut(usize, usize)| {
            for c in 0..self.num_cells() {
                let dofs = self.cell_dofs(c);
                let pos = &self.positions[c * d * d..(c + 1) * d * d];
                for i in 0..d {
                    if !free(dofs[i]) {
                        continue;
                    }
                    for j in 0..d {
                        if free(dofs[j]) {
                            f(pos[i * d + j] as usize, (c * d + i) * d + j);
                        }
                    }
                }
            }
        };
        each(&mut |k, _| ptr[k + 1] += 1);
        for k in 0..self.nnz() {
            ptr[k + 1] += ptr[k];
        }
        let mut fill = ptr.clone();
        let mut source = vec![0u32; ptr[self.nnz()] as usize];
        each(&mut |k, src| {
            source[fill[k] as usize] = src as u32;
            fill[k] += 1;
        });
        GatherPlan { ptr, source }
    }

    /// Sets the diagonal of constrained dofs (matrix part of [`ScatterPlan::finish_constraints`]).
    pub fn finish_constraints_matrix(&self, constraints: &Constraints, values: &mut [f64]) {
        for d in 0..self.num_dofs {
            if constraints.fixed[d] {
                values[self.diagonal[d]] = constraints.diagonal;
            }
        }
    }

    /// `rhs += P_cᵀ local_rhs` only (extra right-hand sides sharing the matrix of
    /// [`ScatterPlan::add_cell`]); constrained columns of `local` are moved to the right side.
    #[inline]
    pub fn add_cell_rhs(
        &self,
        c: usize,
        local: &[f64],
        local_rhs: &[f64],
        constraints: Option<&Constraints>,
        rhs: &mut [f64],
    ) {
        let d = self.local_dim;
        let dofs = self.cell_dofs(c);
        for i in 0..d {
            let di = dofs[i] as usize;
            match constraints {
                Some(cons) if cons.fixed[di] => continue,
                Some(cons) => {
                    rhs[di] += local_rhs[i];
                    for j in 0..d {
                        let dj = dofs[j] as usize;
                        if cons.fixed[dj] {
                            rhs[di] -= local[i * d + j] * cons.value[dj];
                        }
                    }
                }
                None => rhs[di] += local_rhs[i],
            }
        }
    }

    /// Sets `rhs = diagonal · g` on constrained dofs (for extra right-hand sides).
    pub fn finish_constraints_rhs(&self, constraints: &Constraints, rhs: &mut [f64]) {
        for d in 0..self.num_dofs {
            if constraints.fixed[d] {
                rhs[d] = constraints.diagonal * constraints.value[d];
            }
        }
    }

    /// Finishes a constrained assembly: unit diagonal and `rhs = g` on constrained dofs.
    pub fn finish_constraints(
        &self,
        constraints: &Constraints,
        values: &mut [f64],
        rhs: &mut [f64],
    ) {
        for d in 0..self.num_dofs {
            if constraints.fixed[d] {
                values[self.diagonal[d]] = constraints.diagonal;
                rhs[d] = constraints.diagonal * constraints.value[d];
            }
        }
    }

    /// `y = A x` for a matrix with this (symmetric) pattern and symmetric values; row `i` of
    /// `y` is computed from column `i` (parallel, deterministic).
    pub fn matvec(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().for_each(|(col, yc)| {
            let mut s = 0.0;
            for k in self.col_ptr[col]..self.col_ptr[col + 1] {
                s += values[k] * x[self.row_idx[k]];
            }
            *yc = s;
        });
    }

    pub(crate) fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.num_dofs,
            self.num_dofs,
            &self.col_ptr,
            None,
            &self.row_idx,
        )
    }
}

/// Assembly of the cell matrices as a gather: for every value entry, the positions in the
/// concatenated row-major cell matrices that add into it, in cell order. Entries are summed
/// in parallel, in the same order as the serial cell-by-cell scatter, so the result is the
/// same to the last bit.
#[derive(Clone, Debug)]
pub struct GatherPlan {
    ptr: Vec<u32>,
    source: Vec<u32>,
}

impl GatherPlan {
    /// `values[k] = Σ locals[src]` over the sources of every entry `k` (constrained rows and
    /// columns get nothing; their diagonal is set by
    /// [`ScatterPlan::finish_constraints_matrix`]).
    pub fn assemble(&self, locals: &[f64], values: &mut [f64]) {
        const BLOCK: usize = 4096;
        assert_eq!(values.len() + 1, self.ptr.len());
        values
            .par_chunks_mut(BLOCK)
            .enumerate()
            .for_each(|(block, out)| {
                let k0 = block * BLOCK;
                for (dk, v) in out.iter_mut().enumerate() {
                    let range = self.ptr[k0 + dk] as usize..self.ptr[k0 + dk + 1] as usize;
                    let mut sum = 0.0;
                    for &src in &self.source[range] {
                        sum += locals[src as usize];
                    }
                    *v = sum;
                }
            });
    }
}

/// Dofs with prescribed values (eliminated symmetrically, see [`ScatterPlan::add_cell`]).
#[derive(Clone, Debug)]
pub struct Constraints {
    /// Whether each dof is constrained.
    pub fixed: Vec<bool>,
    /// Prescribed values (read only where `fixed`).
    pub value: Vec<f64>,
    /// Diagonal entry placed on constrained rows (sign and scale matter for LDLᵀ inertia).
    pub diagonal: f64,
}

impl Constraints {
    /// No dof constrained.
    pub fn none(num_dofs: usize) -> Self {
        Constraints {
            fixed: vec![false; num_dofs],
            value: vec![0.0; num_dofs],
            diagonal: 1.0,
        }
    }
    /// Constrains `dof` to `value`.
    pub fn fix(&mut self, dof: usize, value: f64) {
        self.fixed[dof] = true;
        self.value[dof] = value;
    }
    /// Number of constrained dofs.
    pub fn count(&self) -> usize {
        self.fixed.iter().filter(|f| **f).count()
    }
}

/// When to reuse the numeric factorisation of an earlier matrix with the same pattern as the
/// preconditioner of a stationary (Richardson) iteration `x += M⁻¹(b − A x)` instead of
/// refactorising (docs/design.md#performance-architecture).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReusePolicy {
    /// Target relative residual `max_col ‖b − A x‖₂ / ‖b‖₂`.
    pub rel_tol: f64,
    /// Iterations with a stale factor before refactorising.
    pub max_iterations: usize,
    /// Refactorise at least every `max_age` solves.
    pub max_age: usize,
}

/// What [`SymmetricSolver::solve_reusing`] did.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct SolveInfo {
    /// A numeric factorisation of the current matrix was computed.
    pub refactored: bool,
    /// Richardson iterations (0: the plain direct solve sufficed).
    pub iterations: usize,
    /// Final relative residual.
    pub relative_residual: f64,
    /// Seconds spent in numeric factorisation.
    pub factor_seconds: f64,
    /// Seconds spent in triangular solves and residuals.
    pub solve_seconds: f64,
}

/// Which numeric factorisation a [`SymmetricSolver`] uses.
#[derive(Clone, Debug)]
pub enum Factorization {
    /// Sparse Cholesky `LLᵀ` (SPD matrices).
    Cholesky,
    /// Sparse `LDLᵀ` without pivoting, with dynamic regularisation towards the expected sign
    /// of each pivot (+1 / −1) for symmetric quasi-definite matrices.
    Ldlt {
        /// Expected sign of each diagonal pivot.
        signs: Vec<i8>,
    },
}

/// `inverse[old] = new` of the elimination order `order[new] = old`, which must be a
/// permutation of `0..n`.
fn inverse_permutation(order: &[usize], n: usize) -> Result<Vec<usize>, LinalgError> {
    if order.len() != n {
        return Err(LinalgError::Factorization(format!(
            "ordering of length {} for {n} unknowns",
            order.len()
        )));
    }
    let mut inverse = vec![usize::MAX; n];
    for (new, &old) in order.iter().enumerate() {
        if old >= n || inverse[old] != usize::MAX {
            return Err(LinalgError::Factorization(
                "ordering is not a permutation".into(),
            ));
        }
        inverse[old] = new;
    }
    Ok(inverse)
}

/// Exact number of entries of the Cholesky factor `L` (diagonal included, no supernode padding)
/// of the plan's pattern in the elimination order `order` (`order[new] = old`; `None`: AMD).
///
/// # Errors
/// An order that is not a permutation of the plan's dofs.
pub fn exact_factor_nnz(plan: &ScatterPlan, order: Option<&[usize]>) -> Result<usize, LinalgError> {
    Ok(symbolic_cholesky(plan, order, SupernodalThreshold::FORCE_SIMPLICIAL)?.len_val())
}

/// Symbolic Cholesky structure of the plan's pattern for the elimination order `order`
/// (`order[new] = old`; `None`: AMD) with the given supernodal/simplicial choice.
pub(crate) fn symbolic_cholesky(
    plan: &ScatterPlan,
    order: Option<&[usize]>,
    threshold: SupernodalThreshold,
) -> Result<SymbolicCholesky<usize>, LinalgError> {
    let inverse: Vec<usize>;
    let ordering = match order {
        Some(fwd) => {
            inverse = inverse_permutation(fwd, plan.num_dofs)?;
            SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(fwd, &inverse, fwd.len()))
        }
        None => SymmetricOrdering::Amd,
    };
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: threshold,
        ..Default::default()
    };
    factorize_symbolic_cholesky(plan.symbolic(), Side::Lower, ordering, params)
        .map_err(|e| LinalgError::Factorization(format!("{e:?}")))
}

/// A sparse symmetric direct solver for one [`ScatterPlan`]: the symbolic analysis (ordering,
/// elimination tree, supernodes) is done once, numeric factorisations reuse it and its
/// buffers. With a nested-dissection order the matrix is split at the top separator and its
/// two halves are factored side by side (`SplitFactor` in `linalg/factor.rs`).
pub struct SymmetricSolver {
    /// `order[new] = old`: the elimination order.
    order: Vec<usize>,
    /// `inverse[old] = new`.
    inverse: Vec<usize>,
    engine: Engine,
    /// Right-hand sides in the elimination order.
    permuted_rhs: Vec<f64>,
    factored: bool,
    age: usize,
}

/// The numeric factorisation of `P A Pᵀ`.
enum Engine {
    Whole(Box<DirectFactor>),
    Split(Box<SplitFactor>),
}

impl SymmetricSolver {
    /// Symbolic analysis of the plan's pattern with the AMD ordering.
    pub fn analyse(plan: &ScatterPlan, kind: Factorization) -> Result<Self, LinalgError> {
        Self::analyse_ordered(plan, kind, None)
    }

    /// Symbolic analysis with the given fill-reducing `ordering`; `cell_points[c]` (one point per
    /// cell of the plan, e.g. its centroid) locates the dofs for geometric nested dissection
    /// (the other orderings do not read it). Both nested dissections split the matrix at their
    /// top separator.
    pub fn analyse_with<const D: usize>(
        plan: &ScatterPlan,
        kind: Factorization,
        ordering: super::Ordering,
        cell_points: &[[f64; D]],
    ) -> Result<Self, LinalgError> {
        match ordering {
            super::Ordering::Amd => Self::analyse_ordered(plan, kind, None),
            super::Ordering::NestedDissection => {
                let dissection = super::dissect(plan, cell_points);
                Self::analyse_split(plan, kind, Some(&dissection.order), dissection.top)
            }
            super::Ordering::Metis => {
                let dissection = super::ordering::metis_dissect(plan)?;
                Self::analyse_split(plan, kind, Some(&dissection.order), dissection.top)
            }
        }
    }

    /// Symbolic analysis with a given elimination order (`order[new] = old`, e.g. from
    /// [`super::nested_dissection`]); `None` is AMD. The matrix is factored whole.
    pub fn analyse_ordered(
        plan: &ScatterPlan,
        kind: Factorization,
        order: Option<&[usize]>,
    ) -> Result<Self, LinalgError> {
        Self::analyse_split(plan, kind, order, None)
    }

    /// [`SymmetricSolver::analyse_ordered`], splitting the ordered matrix into halves of
    /// `top = [n₁, n₂, n_S]` unknowns when that pays (a dissection's top-level split).
    pub fn analyse_split(
        plan: &ScatterPlan,
        kind: Factorization,
        order: Option<&[usize]>,
        top: Option<[usize; 3]>,
    ) -> Result<Self, LinalgError> {
        // The elimination order is applied once here: the lower triangle of `P A Pᵀ` is
        // gathered straight from the plan's values at each factorisation, so faer (identity
        // ordering) need not permute the whole matrix every time (`perf`: ≈ 5 % of a
        // 60 × 240 step in `permute_self_adjoint_to_unsorted`).
        let order: Vec<usize> = match order {
            Some(o) => o.to_vec(),
            None => {
                let amd = symbolic_cholesky(plan, None, SupernodalThreshold::FORCE_SIMPLICIAL)?;
                match amd.perm() {
                    Some(p) => p.arrays().0.to_vec(),
                    None => (0..plan.num_dofs).collect(),
                }
            }
        };
        let inverse = inverse_permutation(&order, plan.num_dofs)?;
        let (pattern, source) = permuted_lower(plan, &order, &inverse);
        let signs: Option<Vec<i8>> = match kind {
            Factorization::Ldlt { signs } => Some(order.iter().map(|&old| signs[old]).collect()),
            Factorization::Cholesky => None,
        };
        let split = match top {
            Some(sizes) => SplitFactor::new(pattern.as_ref(), &source, signs.as_deref(), sizes)?,
            None => None,
        };
        let engine = match split {
            Some(split) => Engine::Split(Box::new(split)),
            None => Engine::Whole(Box::new(DirectFactor::new(pattern, source, signs)?)),
        };
        Ok(SymmetricSolver {
            order,
            inverse,
            engine,
            permuted_rhs: Vec::new(),
            factored: false,
            age: 0,
        })
    }

    /// `[n₁, n₂, n_S]` when the matrix is factored as two halves and a separator.
    pub fn split_sizes(&self) -> Option<[usize; 3]> {
        match &self.engine {
            Engine::Whole(_) => None,
            Engine::Split(f) => Some(f.sizes()),
        }
    }

    /// Number of stored entries of the factor.
    pub fn factor_nnz(&self) -> usize {
        match &self.engine {
            Engine::Whole(f) => f.factor_nnz(),
            Engine::Split(f) => f.factor_nnz(),
        }
    }

    /// Numeric factorisation of the matrix with this pattern and `values`.
    pub fn factor(&mut self, values: &[f64]) -> Result<(), LinalgError> {
        self.factored = false;
        match &mut self.engine {
            Engine::Whole(f) => f.factor(values)?,
            Engine::Split(f) => f.factor(values)?,
        }
        self.factored = true;
        Ok(())
    }

    /// Forgets the current factorisation: the next [`SymmetricSolver::solve_reusing`] refactors.
    pub fn invalidate(&mut self) {
        self.factored = false;
    }

    /// Solves `A X = B` (`ncols` columns, column after column in `rhs`) for the matrix `values`
    /// of `plan`, reusing the last factorisation as preconditioner where `policy` allows and
    /// refactorising when the iteration does not reach `policy.rel_tol` in
    /// `policy.max_iterations` steps (or the factor is older than `policy.max_age` solves).
    /// After a refactorisation, one refinement step is always taken.
    ///
    /// # Errors
    /// A failed numeric factorisation.
    pub fn solve_reusing(
        &mut self,
        plan: &ScatterPlan,
        values: &[f64],
        rhs: &mut [f64],
        ncols: usize,
        policy: &ReusePolicy,
    ) -> Result<SolveInfo, LinalgError> {
        use std::time::Instant;
        let start = Instant::now();
        let n = plan.num_dofs;
        let mut info = SolveInfo::default();
        let b = rhs.to_vec();
        let mut r = vec![0.0; n * ncols];
        let bnorm: Vec<f64> = (0..ncols)
            .map(|c| {
                b[c * n..(c + 1) * n]
                    .iter()
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        // relative residual of the current rhs (= x), leaving b − A x in r
        let residual = |x: &[f64], r: &mut [f64]| -> f64 {
            let mut worst: f64 = 0.0;
            for c in 0..ncols {
                let rc = &mut r[c * n..(c + 1) * n];
                plan.matvec(values, &x[c * n..(c + 1) * n], rc);
                rc.iter_mut()
                    .zip(&b[c * n..(c + 1) * n])
                    .for_each(|(v, bb)| *v = bb - *v);
                let rn = rc.iter().map(|v| v * v).sum::<f64>().sqrt();
                worst = worst.max(if bnorm[c] > 0.0 { rn / bnorm[c] } else { rn });
            }
            worst
        };
        if self.factored && self.age < policy.max_age {
            // stationary iteration with the stale factor; give up at the first step that does
            // not at least halve the residual
            self.solve_in_place(rhs, ncols);
            let mut res = residual(rhs, &mut r);
            let mut ok = res <= policy.rel_tol;
            while !ok && info.iterations < policy.max_iterations {
                self.solve_in_place(&mut r, ncols);
                rhs.iter_mut().zip(&r).for_each(|(x, d)| *x += d);
                info.iterations += 1;
                let new = residual(rhs, &mut r);
                if !(new <= 0.5 * res) {
                    res = new;
                    break;
                }
                res = new;
                ok = res <= policy.rel_tol;
            }
            info.relative_residual = res;
            if ok {
                self.age += 1;
                info.solve_seconds = start.elapsed().as_secs_f64();
                return Ok(info);
            }
            rhs.copy_from_slice(&b);
        }
        // fresh factorisation, direct solve and one refinement step
        let tf = Instant::now();
        self.factor(values)?;
        info.factor_seconds = tf.elapsed().as_secs_f64();
        info.refactored = true;
        self.age = 1;
        self.solve_in_place(rhs, ncols);
        let res = residual(rhs, &mut r);
        if res > 0.0 {
            self.solve_in_place(&mut r, ncols);
            rhs.iter_mut().zip(&r).for_each(|(x, d)| *x += d);
            info.iterations += 1;
        }
        info.relative_residual = residual(rhs, &mut r);
        info.solve_seconds = start.elapsed().as_secs_f64() - info.factor_seconds;
        Ok(info)
    }

    /// Solves `A X = B` in place for `ncols` right-hand sides stored column after column in
    /// `rhs` (`rhs.len() = n · ncols`).
    ///
    /// # Panics
    /// If [`SymmetricSolver::factor`] has not succeeded.
    pub fn solve_in_place(&mut self, rhs: &mut [f64], ncols: usize) {
        assert!(self.factored, "solve before a successful factorisation");
        let n = self.order.len();
        assert_eq!(rhs.len(), n * ncols);
        let mut work = std::mem::take(&mut self.permuted_rhs);
        work.resize(SOLVE_COLUMNS * n, 0.0);
        for c0 in (0..ncols).step_by(SOLVE_COLUMNS) {
            let c1 = (c0 + SOLVE_COLUMNS).min(ncols);
            for c in c0..c1 {
                let (src, dst) = (&rhs[c * n..(c + 1) * n], &mut work[(c - c0) * n..][..n]);
                dst.par_iter_mut()
                    .zip(self.order.par_iter())
                    .for_each(|(d, &old)| *d = src[old]);
            }
            let sub = MatMut::from_column_major_slice_mut(&mut work[..(c1 - c0) * n], n, c1 - c0);
            match &mut self.engine {
                Engine::Whole(f) => f.solve_in_place(sub),
                Engine::Split(f) => f.solve_in_place(sub),
            }
            for c in c0..c1 {
                let (src, dst) = (
                    &work[(c - c0) * n..(c - c0 + 1) * n],
                    &mut rhs[c * n..][..n],
                );
                dst.par_iter_mut()
                    .zip(self.inverse.par_iter())
                    .for_each(|(d, &new)| *d = src[new]);
            }
        }
        self.permuted_rhs = work;
    }
}

/// The lower triangle of `P A Pᵀ` for the plan's (symmetric, both-triangle) pattern and the
/// order `order[new] = old` (`inverse[old] = new`), plus for each of its entries the index of
/// the plan value it takes.
fn permuted_lower(
    plan: &ScatterPlan,
    order: &[usize],
    inverse: &[usize],
) -> (SymbolicSparseColMat<usize>, Vec<usize>) {
    let n = plan.num_dofs;
    let mut col_ptr = Vec::with_capacity(n + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::with_capacity(plan.nnz() / 2 + n);
    let mut source = Vec::with_capacity(plan.nnz() / 2 + n);
    let mut column: Vec<(usize, usize)> = Vec::new();
    for (new_col, &old_col) in order.iter().enumerate() {
        column.clear();
        for k in plan.col_ptr[old_col]..plan.col_ptr[old_col + 1] {
            let new_row = inverse[plan.row_idx[k]];
            if new_row >= new_col {
                column.push((new_row, k));
            }
        }
        column.sort_unstable();
        for &(r, k) in &column {
            row_idx.push(r);
            source.push(k);
        }
        col_ptr.push(row_idx.len());
    }
    (
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        source,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D Laplacian assembled from 2-dof "cells" plus a mass term.
    fn laplace_plan(n: usize) -> (ScatterPlan, Vec<f64>) {
        let cell_dofs: Vec<u32> = (0..n as u32 - 1).flat_map(|i| [i, i + 1]).collect();
        let plan = ScatterPlan::build(n, 2, &cell_dofs);
        let mut values = plan.zero_values();
        let mut rhs = vec![0.0; n];
        for c in 0..n - 1 {
            plan.add_cell(
                c,
                &[1.1, -1.0, -1.0, 1.1],
                &[1.0, 1.0],
                None,
                &mut values,
                &mut rhs,
            );
        }
        (plan, values)
    }

    #[test]
    fn cholesky_and_ldlt_solve() {
        let n = 50;
        let (plan, values) = laplace_plan(n);
        let x0: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut b = vec![0.0; n];
        plan.matvec(&values, &x0, &mut b);
        for kind in [
            Factorization::Cholesky,
            Factorization::Ldlt { signs: vec![1; n] },
        ] {
            let mut s = SymmetricSolver::analyse(&plan, kind).unwrap();
            s.factor(&values).unwrap();
            let mut x = [b.clone(), b.clone()].concat();
            s.solve_in_place(&mut x, 2);
            for i in 0..n {
                assert!((x[i] - x0[i]).abs() < 1e-10);
                assert!((x[n + i] - x0[i]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn gather_assembly_equals_the_serial_scatter_bit_for_bit() {
        // 2-D grid of 3-dof "cells" with a repeated dof, some dofs constrained
        let n = 40usize;
        let cell_dofs: Vec<u32> = (0..n as u32 - 2)
            .flat_map(|i| [i, i + 1, if i % 5 == 0 { i } else { i + 2 }])
            .collect();
        let plan = ScatterPlan::build(n, 3, &cell_dofs);
        let locals: Vec<f64> = (0..plan.num_cells() * 9)
            .map(|i| ((i * 37 % 101) as f64).sin() * 1e3)
            .collect();
        let mut cons = Constraints::none(n);
        cons.fix(0, 1.0);
        cons.fix(17, -2.0);
        for constraints in [None, Some(&cons)] {
            let mut serial = plan.zero_values();
            for c in 0..plan.num_cells() {
                plan.add_cell_matrix(c, &locals[c * 9..(c + 1) * 9], constraints, &mut serial);
            }
            let mut gathered = vec![f64::NAN; plan.nnz()];
            plan.gather_plan(constraints)
                .assemble(&locals, &mut gathered);
            assert!(serial
                .iter()
                .zip(&gathered)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let n = 5;
        let cell_dofs: Vec<u32> = (0..n as u32 - 1).flat_map(|i| [i, i + 1]).collect();
        let plan = ScatterPlan::build(n, 2, &cell_dofs);
        let mut values = plan.zero_values();
        let mut rhs = vec![0.0; n];
        for c in 0..n - 1 {
            plan.add_cell(
                c,
                &[-1.0, 0.0, 0.0, -1.0],
                &[0.0, 0.0],
                None,
                &mut values,
                &mut rhs,
            );
        }
        let mut s = SymmetricSolver::analyse(&plan, Factorization::Cholesky).unwrap();
        assert!(s.factor(&values).is_err());
    }
}
