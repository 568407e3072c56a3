//! Numeric factorisations behind [`super::SymmetricSolver`]: one faer supernodal `LLᵀ` / `LDLᵀ`
//! of a fixed, already ordered pattern ([`DirectFactor`]), and the same matrix split at the
//! top separator of a nested dissection into two halves factored side by side
//! ([`SplitFactor`]).
//!
//! faer's supernodal factorisation walks the supernodes one after another (its parallelism is
//! inside the dense blocks, which are small for 2-D meshes), so the elimination tree's two
//! independent subtrees are handed to two cores here. With the order `[D₁, D₂, S]` (halves,
//! separator) and `A_{D₁D₂} = 0`, each principal submatrix `M_i = A[D_i ∪ S]` is factored on
//! its own (a principal submatrix of an SPD or quasi-definite matrix is one too, so it needs
//! no pivoting either); the trailing block of its factor is its separator Schur complement
//! `T_i = A_SS − A_{S D_i} A_{D_i}⁻¹ A_{D_i S}`, and the separator system of the whole matrix
//! is the small dense `S = T₁ + T₂ − A_SS`.

use super::LinalgError;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::linalg::solvers::{Lblt, Llt, SolveCore};
use faer::linalg::triangular_solve;
use faer::sparse::linalg::cholesky::supernodal::{SupernodalLdltRef, SupernodalLltRef};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{Accum, Conj, Mat, MatMut, MatRef, Par, Side};

/// Right-hand sides a factor solves at once (its scratch is sized for this many).
pub(crate) const SOLVE_COLUMNS: usize = 2;

fn faer_error(e: impl std::fmt::Debug) -> LinalgError {
    LinalgError::Factorization(format!("{e:?}"))
}

/// The transpose of a column-compressed pattern (rows of the result sorted).
fn transpose(a: SymbolicSparseColMatRef<'_, usize>) -> SymbolicSparseColMat<usize> {
    let n = a.ncols();
    let mut count = vec![0usize; a.nrows() + 1];
    for c in 0..n {
        for &r in a.row_idx_of_col_raw(c) {
            count[r + 1] += 1;
        }
    }
    for i in 0..a.nrows() {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut row_idx = vec![0usize; count[a.nrows()]];
    for c in 0..n {
        for &r in a.row_idx_of_col_raw(c) {
            row_idx[fill[r]] = c;
            fill[r] += 1;
        }
    }
    SymbolicSparseColMat::new_checked(n, a.nrows(), count, None, row_idx)
}

/// One faer supernodal factorisation of a fixed lower-triangular pattern, in its own (already
/// fill-reducing) order; its values are gathered from a plan's value array.
pub(crate) struct DirectFactor {
    symbolic: SymbolicCholesky<usize>,
    /// Lower triangle.
    pattern: SymbolicSparseColMat<usize>,
    /// `source[k]`: index into the plan's values of entry `k` of `pattern`.
    source: Vec<usize>,
    values: Vec<f64>,
    /// Expected pivot signs (`LDLᵀ`), `None` for Cholesky.
    signs: Option<Vec<i8>>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    /// Scratch of the partial substitutions.
    tmp: Vec<f64>,
}

impl DirectFactor {
    /// Symbolic analysis (identity ordering, supernodal) of `pattern` (lower triangle).
    pub(crate) fn new(
        pattern: SymbolicSparseColMat<usize>,
        source: Vec<usize>,
        signs: Option<Vec<i8>>,
    ) -> Result<Self, LinalgError> {
        // faer's automatic choice takes the simplicial factorisation for the systems of the
        // 15 × 60 case, which measured 2.2× slower than the supernodal one (Stokes, 14 k
        // unknowns: 0.019 vs 0.0086 s)
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        // with the identity ordering faer's symbolic analysis reads its input as the upper
        // triangle, whatever `side` says: give it the upper triangle
        let upper = transpose(pattern.as_ref());
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            params,
        )
        .map_err(faer_error)?;
        // Sequential faer kernels: on this project's 2-D condensed systems faer's parallel
        // supernodal factorisation measured no faster on 2 cores (60 × 240 Stokes system:
        // 0.37–0.41 s sequential, 0.40–0.50 s parallel); the cores are used by factoring
        // independent subtrees ([`SplitFactor`]) and independent systems side by side.
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(SOLVE_COLUMNS, par),
        ]);
        let mem = MemBuffer::try_new(req).map_err(faer_error)?;
        Ok(DirectFactor {
            l_values: vec![0.0; symbolic.len_val()],
            values: vec![0.0; source.len()],
            symbolic,
            pattern,
            source,
            signs,
            mem,
            tmp: Vec::new(),
        })
    }

    /// Stored entries of the factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Numeric factorisation with the values taken from `plan_values`.
    pub(crate) fn factor(&mut self, plan_values: &[f64]) -> Result<(), LinalgError> {
        for (v, &k) in self.values.iter_mut().zip(&self.source) {
            *v = plan_values[k];
        }
        let a = SparseColMatRef::new(self.pattern.as_ref(), &self.values);
        let stack = MemStack::new(&mut self.mem);
        match &self.signs {
            None => {
                self.symbolic
                    .factorize_numeric_llt::<f64>(
                        &mut self.l_values,
                        a,
                        Side::Lower,
                        LltRegularization {
                            dynamic_regularization_delta: 0.0,
                            dynamic_regularization_epsilon: 0.0,
                        },
                        Par::Seq,
                        stack,
                        Default::default(),
                    )
                    .map_err(faer_error)?;
            }
            Some(signs) => {
                self.symbolic
                    .factorize_numeric_ldlt::<f64>(
                        &mut self.l_values,
                        a,
                        Side::Lower,
                        LdltRegularization {
                            dynamic_regularization_signs: Some(signs),
                            dynamic_regularization_delta: 1e-12,
                            dynamic_regularization_epsilon: 1e-15,
                        },
                        Par::Seq,
                        stack,
                        Default::default(),
                    )
                    .map_err(faer_error)?;
            }
        }
        Ok(())
    }

    /// Solves in place for at most [`SOLVE_COLUMNS`] columns (after [`DirectFactor::factor`]).
    pub(crate) fn solve_in_place(&mut self, x: MatMut<'_, f64>) {
        debug_assert!(x.ncols() <= SOLVE_COLUMNS);
        let stack = MemStack::new(&mut self.mem);
        match &self.signs {
            None => LltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                x,
                Par::Seq,
                stack,
            ),
            Some(_) => LdltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                x,
                Par::Seq,
                stack,
            ),
        }
    }

    /// Supernode `s`: first column, values (diagonal block on top) and the rows below it.
    fn supernode(&self, s: usize) -> (usize, MatRef<'_, f64>, &[usize]) {
        let SymbolicCholeskyRaw::Supernodal(sym) = self.symbolic.raw() else {
            unreachable!("the symbolic analysis forces the supernodal factorisation")
        };
        if self.signs.is_some() {
            let node = SupernodalLdltRef::new(sym, &self.l_values).supernode(s);
            (node.start(), node.val(), node.pattern())
        } else {
            let node = SupernodalLltRef::new(sym, &self.l_values).supernode(s);
            (node.start(), node.val(), node.pattern())
        }
    }

    fn n_supernodes(&self) -> usize {
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(sym) => sym.n_supernodes(),
            SymbolicCholeskyRaw::Simplicial(_) => unreachable!("supernodal factorisation"),
        }
    }

    /// Forward substitution through the columns `..limit` only: with `L = [L₁₁ 0; L₂₁ L₂₂]`
    /// split at `limit`, `x₁ ← L₁₁⁻¹ x₁` and `x₂ ← x₂ − L₂₁ x₁`.
    fn forward_leading(&mut self, mut x: MatMut<'_, f64>, limit: usize) {
        let k = x.ncols();
        let unit = self.signs.is_some();
        let mut tmp = std::mem::take(&mut self.tmp);
        for s in 0..self.n_supernodes() {
            let (begin, val, below) = self.supernode(s);
            if begin >= limit {
                break;
            }
            let size = val.ncols();
            let w = size.min(limit - begin);
            let top = val.submatrix(0, 0, w, w);
            let mut x_top = x.as_mut().subrows_mut(begin, w);
            if unit {
                triangular_solve::solve_unit_lower_triangular_in_place(
                    top,
                    x_top.as_mut(),
                    Par::Seq,
                );
            } else {
                triangular_solve::solve_lower_triangular_in_place(top, x_top.as_mut(), Par::Seq);
            }
            // rows below the solved columns: the rest of the diagonal block, then `below`
            let rows = val.nrows() - w;
            tmp.clear();
            tmp.resize(rows * k, 0.0);
            let mut t = MatMut::from_column_major_slice_mut(&mut tmp, rows, k);
            faer::linalg::matmul::matmul(
                t.as_mut(),
                Accum::Replace,
                val.submatrix(w, 0, rows, w),
                x.as_ref().subrows(begin, w),
                1.0,
                Par::Seq,
            );
            for j in 0..k {
                for r in 0..size - w {
                    x[(begin + w + r, j)] -= t[(r, j)];
                }
                for (r, &row) in below.iter().enumerate() {
                    x[(row, j)] -= t[(size - w + r, j)];
                }
            }
        }
        self.tmp = tmp;
    }

    /// Backward substitution through the columns `..limit` only, the rows `limit..` of `x`
    /// being given: `x₁ ← L₁₁⁻ᵀ (D₁⁻¹ x₁ − L₂₁ᵀ x₂)` (no `D₁⁻¹` for Cholesky).
    fn backward_leading(&mut self, mut x: MatMut<'_, f64>, limit: usize) {
        let k = x.ncols();
        let unit = self.signs.is_some();
        let mut tmp = std::mem::take(&mut self.tmp);
        let n_super = self.n_supernodes();
        for s in (0..n_super).rev() {
            let (begin, val, below) = self.supernode(s);
            if begin >= limit {
                continue;
            }
            let size = val.ncols();
            let w = size.min(limit - begin);
            if unit {
                for j in 0..k {
                    for c in 0..w {
                        x[(begin + c, j)] /= val[(c, c)];
                    }
                }
            }
            let rows = val.nrows() - w;
            tmp.clear();
            tmp.resize(rows * k, 0.0);
            let mut t = MatMut::from_column_major_slice_mut(&mut tmp, rows, k);
            for j in 0..k {
                for r in 0..size - w {
                    t[(r, j)] = x[(begin + w + r, j)];
                }
                for (r, &row) in below.iter().enumerate() {
                    t[(size - w + r, j)] = x[(row, j)];
                }
            }
            let mut x_top = x.as_mut().subrows_mut(begin, w);
            faer::linalg::matmul::matmul(
                x_top.as_mut(),
                Accum::Add,
                val.submatrix(w, 0, rows, w).transpose(),
                t.as_ref(),
                -1.0,
                Par::Seq,
            );
            let top = val.submatrix(0, 0, w, w).transpose();
            if unit {
                triangular_solve::solve_unit_upper_triangular_in_place(top, x_top, Par::Seq);
            } else {
                triangular_solve::solve_upper_triangular_in_place(top, x_top, Par::Seq);
            }
        }
        self.tmp = tmp;
    }

    /// `L_SS D_S L_SSᵀ` (`L_SS L_SSᵀ` for Cholesky) of the trailing rows and columns
    /// `start..` of the factor: the Schur complement of the leading block.
    fn trailing_schur(&self, start: usize) -> Mat<f64> {
        let m = self.pattern.nrows() - start;
        let mut l = Mat::<f64>::zeros(m, m);
        let mut d = vec![1.0; m];
        let ldlt = self.signs.is_some();
        for s in 0..self.n_supernodes() {
            let (begin, val, rows) = self.supernode(s);
            let width = val.ncols();
            let end = begin + width;
            if end <= start {
                continue;
            }
            for col in begin.max(start)..end {
                let lc = col - begin;
                let jc = col - start;
                for row in col..end {
                    let v = val[(row - begin, lc)];
                    if row == col && ldlt {
                        d[jc] = v;
                        l[(jc, jc)] = 1.0;
                    } else {
                        l[(row - start, jc)] = v;
                    }
                }
                for (k, &row) in rows.iter().enumerate() {
                    l[(row - start, jc)] = val[(width + k, lc)];
                }
            }
        }
        let mut ld = l.clone();
        for (j, dj) in d.iter().enumerate() {
            ld.col_mut(j).iter_mut().for_each(|v| *v *= dj);
        }
        let mut t = Mat::<f64>::zeros(m, m);
        faer::linalg::matmul::matmul(
            t.as_mut(),
            Accum::Replace,
            ld.as_ref(),
            l.transpose(),
            1.0,
            Par::Seq,
        );
        t
    }
}

/// Dense factorisation of the separator system.
enum DenseFactor {
    Llt(Llt<f64>),
    Lblt(Lblt<f64>),
}

impl DenseFactor {
    fn solve_in_place(&self, x: MatMut<'_, f64>) {
        match self {
            DenseFactor::Llt(f) => f.solve_in_place_with_conj(Conj::No, x),
            DenseFactor::Lblt(f) => f.solve_in_place_with_conj(Conj::No, x),
        }
    }
}

/// Matrices with fewer unknowns are factored whole.
pub(crate) const SPLIT_MIN_DOFS: usize = 2000;
/// Separators with more unknowns than this are not worth a dense factorisation.
const SPLIT_MAX_SEPARATOR: usize = 3000;

/// The matrix split at the top separator: halves `D₁ = 0..n₁`, `D₂ = n₁..n₁+n₂`, separator
/// `S` = the rest (see the module documentation).
pub(crate) struct SplitFactor {
    sizes: [usize; 3],
    parts: [DirectFactor; 2],
    /// Lower entries of `A_SS`: `(row, column, plan value index)` in separator numbering.
    separator_entries: Vec<(usize, usize, usize)>,
    spd: bool,
    separator: Option<DenseFactor>,
    work: [Vec<f64>; 2],
}

impl SplitFactor {
    /// The split of the ordered lower triangle `pattern` (entry `k` taken from plan value
    /// `source[k]`) into halves of `n1` and `n2` unknowns; `None` when it does not pay or the
    /// halves are coupled (then the order was no dissection).
    pub(crate) fn new(
        pattern: SymbolicSparseColMatRef<'_, usize>,
        source: &[usize],
        signs: Option<&[i8]>,
        [n1, n2, ns]: [usize; 3],
    ) -> Result<Option<Self>, LinalgError> {
        let n = pattern.nrows();
        if n < SPLIT_MIN_DOFS || n1 == 0 || n2 == 0 || ns == 0 || ns > SPLIT_MAX_SEPARATOR {
            return Ok(None);
        }
        assert_eq!(n1 + n2 + ns, n, "split sizes");
        // local index of global (ordered) index `i` in part `p`
        let local = |p: usize, i: usize| -> Option<usize> {
            match (p, i) {
                (0, i) if i < n1 => Some(i),
                (0, i) if i >= n1 + n2 => Some(i - n2),
                (1, i) if i >= n1 => Some(i - n1),
                _ => None,
            }
        };
        let mut parts = Vec::with_capacity(2);
        for p in 0..2 {
            let size = [n1, n2][p] + ns;
            let mut col_ptr = Vec::with_capacity(size + 1);
            col_ptr.push(0);
            let mut row_idx = Vec::new();
            let mut part_source = Vec::new();
            for col in 0..n {
                if local(p, col).is_none() {
                    continue;
                }
                let range = pattern.col_range(col);
                for (&row, &src) in pattern.row_idx()[range.clone()].iter().zip(&source[range]) {
                    match local(p, row) {
                        Some(r) => {
                            row_idx.push(r);
                            part_source.push(src);
                        }
                        // an entry coupling the two halves: not a dissection
                        None => return Ok(None),
                    }
                }
                col_ptr.push(row_idx.len());
            }
            let lower = SymbolicSparseColMat::new_checked(size, size, col_ptr, None, row_idx);
            let part_signs = signs.map(|s| {
                (0..n)
                    .filter(|&i| local(p, i).is_some())
                    .map(|i| s[i])
                    .collect()
            });
            parts.push(DirectFactor::new(lower, part_source, part_signs)?);
        }
        let mut separator_entries = Vec::new();
        for col in n1 + n2..n {
            let range = pattern.col_range(col);
            for (&row, &src) in pattern.row_idx()[range.clone()].iter().zip(&source[range]) {
                separator_entries.push((row - n1 - n2, col - n1 - n2, src));
            }
        }
        let second = parts.pop().expect("two parts");
        let first = parts.pop().expect("two parts");
        Ok(Some(SplitFactor {
            sizes: [n1, n2, ns],
            parts: [first, second],
            separator_entries,
            spd: signs.is_none(),
            separator: None,
            work: [Vec::new(), Vec::new()],
        }))
    }

    /// `[n₁, n₂, n_S]`.
    pub(crate) fn sizes(&self) -> [usize; 3] {
        self.sizes
    }

    /// Stored entries of the two sparse factors and the dense separator factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        let ns = self.sizes[2];
        self.parts[0].factor_nnz() + self.parts[1].factor_nnz() + ns * (ns + 1) / 2
    }

    /// Factors the two halves side by side, then the dense separator system.
    pub(crate) fn factor(&mut self, plan_values: &[f64]) -> Result<(), LinalgError> {
        self.separator = None;
        let [n1, n2, ns] = self.sizes;
        let [first, second] = &mut self.parts;
        let (t1, t2) = rayon::join(
            || -> Result<Mat<f64>, LinalgError> {
                first.factor(plan_values)?;
                Ok(first.trailing_schur(n1))
            },
            || -> Result<Mat<f64>, LinalgError> {
                second.factor(plan_values)?;
                Ok(second.trailing_schur(n2))
            },
        );
        let (t1, t2) = (t1?, t2?);
        let mut s = Mat::<f64>::from_fn(ns, ns, |i, j| t1[(i, j)] + t2[(i, j)]);
        for &(i, j, k) in &self.separator_entries {
            s[(i, j)] -= plan_values[k];
            if i != j {
                s[(j, i)] -= plan_values[k];
            }
        }
        self.separator = Some(if self.spd {
            DenseFactor::Llt(s.llt(Side::Lower).map_err(faer_error)?)
        } else {
            DenseFactor::Lblt(s.lblt(Side::Lower))
        });
        Ok(())
    }

    /// Solves in place for at most [`SOLVE_COLUMNS`] columns given in the split's order.
    ///
    /// Forward substitution through each half's own columns turns `[b_i; 0]` into
    /// `[y_i; −A_{S D_i} A_{D_i}⁻¹ b_i]`, so the separator unknowns solve
    /// `S x_S = b_S + (tails of both)`; backward substitution through each half's columns with
    /// its separator rows set to `x_S` then gives `x_i = A_{D_i}⁻¹ (b_i − A_{D_i S} x_S)`.
    pub(crate) fn solve_in_place(&mut self, mut x: MatMut<'_, f64>) {
        let [n1, n2, ns] = self.sizes;
        let ncols = x.ncols();
        let off = n1 + n2;
        let halves = [(0, n1), (n1, n2)];
        for (w, &(start, len)) in self.work.iter_mut().zip(&halves) {
            let m = len + ns;
            w.clear();
            w.resize(m * ncols, 0.0);
            for c in 0..ncols {
                for i in 0..len {
                    w[c * m + i] = x[(start + i, c)];
                }
            }
        }
        self.sweep_halves(false);
        let mut xs = Mat::<f64>::from_fn(ns, ncols, |k, c| {
            let tail = |w: &[f64], len: usize| w[c * (len + ns) + len + k];
            x[(off + k, c)] + tail(&self.work[0], n1) + tail(&self.work[1], n2)
        });
        self.separator
            .as_ref()
            .expect("solve before a successful factorisation")
            .solve_in_place(xs.as_mut());
        for (w, &(_, len)) in self.work.iter_mut().zip(&halves) {
            for c in 0..ncols {
                for k in 0..ns {
                    w[c * (len + ns) + len + k] = xs[(k, c)];
                }
            }
        }
        self.sweep_halves(true);
        for (w, &(start, len)) in self.work.iter().zip(&halves) {
            for c in 0..ncols {
                for i in 0..len {
                    x[(start + i, c)] = w[c * (len + ns) + i];
                }
            }
        }
        for c in 0..ncols {
            for k in 0..ns {
                x[(off + k, c)] = xs[(k, c)];
            }
        }
    }

    /// Forward (`backward = false`) or backward substitution through each half's own columns
    /// of its work vectors, both halves side by side.
    fn sweep_halves(&mut self, backward: bool) {
        let [n1, n2, ns] = self.sizes;
        let [p1, p2] = &mut self.parts;
        let [w1, w2] = &mut self.work;
        let ncols = w1.len() / (n1 + ns);
        let sweep = |p: &mut DirectFactor, w: &mut Vec<f64>, len: usize| {
            let x = MatMut::from_column_major_slice_mut(w, len + ns, ncols);
            if backward {
                p.backward_leading(x, len);
            } else {
                p.forward_leading(x, len);
            }
        };
        rayon::join(|| sweep(p1, w1, n1), || sweep(p2, w2, n2));
    }
}

#[cfg(test)]
mod tests {
    use crate::linalg::{
        dissect, metis_dissect, Dissection, Factorization, ScatterPlan, SymmetricSolver,
    };

    /// Bilinear-element pattern of an `n × n` grid of squares, the cell centres, and values
    /// with `signs[d]`·(1 + |r|) on the diagonal plus a small symmetric random coupling: SPD for
    /// all-positive signs, quasi-definite otherwise.
    fn system(n: usize, signs: &[i8]) -> (ScatterPlan, Vec<[f64; 2]>, Vec<f64>) {
        let (plan, pts) = crate::linalg::bilinear_grid(n);
        let mut values = plan.zero_values();
        let mut rhs = vec![0.0; plan.num_dofs()];
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for c in 0..n * n {
            let cd = plan.cell_dofs(c);
            let mut a = [0.0; 16];
            for i in 0..4 {
                for j in 0..i {
                    let e = 0.3 * rand();
                    a[i * 4 + j] = e;
                    a[j * 4 + i] = e;
                }
                a[i * 4 + i] = signs[cd[i] as usize] as f64 * (1.0 + rand().abs());
            }
            plan.add_cell(c, &a, &[0.0; 4], None, &mut values, &mut rhs);
        }
        (plan, pts, values)
    }

    fn check(signs: Vec<i8>, n: usize) {
        let (plan, pts, values) = system(n, &signs);
        let kind = || {
            if signs.iter().all(|&s| s > 0) {
                Factorization::Cholesky
            } else {
                Factorization::Ldlt {
                    signs: signs.clone(),
                }
            }
        };
        for dissection in [dissect(&plan, &pts), metis_dissect(&plan).unwrap()] {
            check_order(&plan, &values, &kind, dissection);
        }
    }

    fn check_order(
        plan: &ScatterPlan,
        values: &[f64],
        kind: &dyn Fn() -> Factorization,
        dissection: Dissection,
    ) {
        let nd = plan.num_dofs();
        let mut split =
            SymmetricSolver::analyse_split(plan, kind(), Some(&dissection.order), dissection.top)
                .unwrap();
        assert!(
            split.split_sizes().is_some(),
            "the {nd}-dof system is split"
        );
        let mut whole =
            SymmetricSolver::analyse_ordered(plan, kind(), Some(&dissection.order)).unwrap();
        assert!(whole.split_sizes().is_none());
        split.factor(values).unwrap();
        whole.factor(values).unwrap();
        let x0: Vec<f64> = (0..2 * nd).map(|i| ((i * 7) as f64).sin()).collect();
        let mut b = vec![0.0; 2 * nd];
        plan.matvec(values, &x0[..nd], &mut b[..nd]);
        plan.matvec(values, &x0[nd..], &mut b[nd..]);
        let (mut xs, mut xw) = (b.clone(), b.clone());
        split.solve_in_place(&mut xs, 2);
        whole.solve_in_place(&mut xw, 2);
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let diff =
            |a: &[f64], b: &[f64]| norm(&a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<_>>());
        let (es, ew) = (diff(&xs, &x0) / norm(&x0), diff(&xw, &x0) / norm(&x0));
        // both solve to round-off (the matrix is well conditioned)
        assert!(
            es < 1e-12 && ew < 1e-12,
            "errors: split {es:e}, whole {ew:e}"
        );
        assert!(diff(&xs, &xw) / norm(&xw) < 1e-12);
    }

    #[test]
    fn split_cholesky_solves_like_the_whole_factor() {
        check(vec![1; 61 * 61], 60);
    }

    #[test]
    fn split_ldlt_solves_quasi_definite_systems_like_the_whole_factor() {
        let signs: Vec<i8> = (0..61 * 61)
            .map(|d| if d % 3 == 0 { -1 } else { 1 })
            .collect();
        check(signs, 60);
    }
}
