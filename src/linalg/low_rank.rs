//! Conjugate gradients for a facet system assembled from cell matrices, preconditioned by the
//! exact inverse (Sherman–Morrison–Woodbury) of "diagonal + one direction per cell"
//! (docs/design.md#projection-cg).
//!
//! A projection's condensed cell matrix is a β-scale facet-mass-like part plus, through the
//! cell's constant multiplier, one dominant direction (the cell's net flux). Each cell matrix
//! `C_K` is split at its largest eigenpair, `C_K = B_K + f_K f_Kᵀ` with `f_K = √λ_max v_max`,
//! and the preconditioner is `P = D + F Fᵀ`, `D` the diagonal of `Σ_K B_K` and `F` the facets ×
//! cells matrix of the `f_K`. Its inverse needs one solve with the cells × cells matrix
//! `S = I + Fᵀ D⁻¹ F` (cells coupled through a shared facet), factorised once per matrix:
//! `P⁻¹ r = D⁻¹ r − D⁻¹ F S⁻¹ Fᵀ D⁻¹ r`. Since `A − P = Σ_K B_K − D`, the condition number of
//! `P⁻¹A` is at most that of the diagonally scaled `Σ_K B_K`, whatever the size of the flux
//! terms, the mesh or β.

use super::{Factorization, LinalgError, Ordering, ScatterPlan, SymmetricSolver};
use rayon::prelude::*;

/// The solver: the matrix (the plan's pattern, its values copied at [`LowRankCg::factor`]),
/// the preconditioner's parts and the CG tolerances.
pub(crate) struct LowRankCg {
    /// For every dof, the (cell, local index) of the cells holding it (CSR).
    owner_ptr: Vec<usize>,
    owners: Vec<(u32, u16)>,
    /// Column pointers and row indices of the symmetric pattern (full storage).
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// Global dofs of every cell, `num_cells × local_dim`.
    cell_dofs: Vec<u32>,
    local_dim: usize,
    /// `D`: the diagonal of `Σ_K B_K`.
    diagonal: Vec<f64>,
    /// `f_K` of every cell, `num_cells × local_dim`.
    directions: Vec<f64>,
    /// Pattern of `S` (elements: the pairs of cells sharing a dof) and its values.
    pairs: ScatterPlan,
    pair_values: Vec<f64>,
    /// For each pair, its shared dofs as (local index in the first cell, in the second, dof).
    shared_ptr: Vec<usize>,
    shared: Vec<(u16, u16, u32)>,
    s_solver: SymmetricSolver,
    /// Stop when `‖b − A x‖ ≤ rel_tol ‖b‖` (the recursive residual).
    rel_tol: f64,
    max_iterations: usize,
    /// Iterations of the last solve (summed over its right-hand sides).
    pub(crate) last_iterations: usize,
    factored: bool,
}

impl LowRankCg {
    /// Prepares the solver of the plan's pattern: the cell pairs that share a dof, the pattern
    /// of `S` and its symbolic factorisation.
    ///
    /// # Errors
    /// A cell that shares no dof with another (a one-cell mesh), or a failed analysis.
    pub(crate) fn new(
        plan: &ScatterPlan,
        rel_tol: f64,
        max_iterations: usize,
    ) -> Result<Self, LinalgError> {
        let nc = plan.num_cells();
        let m = plan.local_dim();
        let nd = plan.num_dofs();
        let cell_dofs = plan.all_cell_dofs().to_vec();
        // dof -> (cell, local index) of the cells holding it
        let mut owners: Vec<Vec<(u32, u16)>> = vec![Vec::new(); nd];
        for c in 0..nc {
            for (i, &d) in cell_dofs[c * m..(c + 1) * m].iter().enumerate() {
                owners[d as usize].push((c as u32, i as u16));
            }
        }
        let mut links: Vec<(u32, u32, u16, u16, u32)> = Vec::new();
        for (d, o) in owners.iter().enumerate() {
            for a in 0..o.len() {
                for b in a + 1..o.len() {
                    let ((k, i), (l, j)) = if o[a].0 < o[b].0 {
                        (o[a], o[b])
                    } else {
                        (o[b], o[a])
                    };
                    if k != l {
                        links.push((k, l, i, j, d as u32));
                    }
                }
            }
        }
        links.sort_unstable();
        let mut pair_cells = Vec::new();
        let mut shared_ptr = vec![0];
        let mut shared = Vec::with_capacity(links.len());
        for (n, &(k, l, i, j, d)) in links.iter().enumerate() {
            if n > 0 && (links[n - 1].0, links[n - 1].1) != (k, l) {
                shared_ptr.push(shared.len());
            }
            if n == 0 || (links[n - 1].0, links[n - 1].1) != (k, l) {
                pair_cells.extend([k, l]);
            }
            shared.push((i, j, d));
        }
        shared_ptr.push(shared.len());
        let mut coupled = vec![false; nc];
        for &c in &pair_cells {
            coupled[c as usize] = true;
        }
        if let Some(c) = coupled.iter().position(|&x| !x) {
            return Err(LinalgError::Factorization(format!(
                "the low-rank CG needs every cell to share a facet with another (cell {c} does not)"
            )));
        }
        let pairs = ScatterPlan::build(nc, 2, &pair_cells);
        let s_solver = SymmetricSolver::analyse_with::<1>(
            &pairs,
            Factorization::Cholesky,
            Ordering::Metis,
            &[],
        )?;
        let (col_ptr, row_idx) = plan.pattern();
        let mut owner_ptr = Vec::with_capacity(nd + 1);
        owner_ptr.push(0);
        for o in &owners {
            owner_ptr.push(owner_ptr.last().unwrap() + o.len());
        }
        let owners = owners.concat();
        Ok(LowRankCg {
            owner_ptr,
            owners,
            col_ptr: col_ptr.to_vec(),
            row_idx: row_idx.to_vec(),
            values: Vec::new(),
            cell_dofs,
            local_dim: m,
            diagonal: vec![0.0; nd],
            directions: vec![0.0; nc * m],
            pair_values: pairs.zero_values(),
            pairs,
            shared_ptr,
            shared,
            s_solver,
            rel_tol,
            max_iterations,
            last_iterations: 0,
            factored: false,
        })
    }

    /// Takes the matrix `values` (the plan's order) and the cell matrices it was assembled
    /// from (`num_cells × local_dim²`, row-major), and builds the preconditioner.
    ///
    /// # Errors
    /// A non-positive entry of `D` or a failed factorisation of `S`: the matrix is not SPD.
    pub(crate) fn factor(&mut self, values: &[f64], cells: &[f64]) -> Result<(), LinalgError> {
        let m = self.local_dim;
        let nc = self.cell_dofs.len() / m;
        if cells.len() != nc * m * m || values.len() != self.row_idx.len() {
            return Err(LinalgError::Factorization(
                "the low-rank CG got matrices of the wrong size".into(),
            ));
        }
        self.factored = false;
        self.values.clear();
        self.values.extend_from_slice(values);
        // f_K from each cell's largest eigenpair
        self.directions
            .par_chunks_mut(m)
            .zip(cells.par_chunks(m * m))
            .for_each(|(f, c)| {
                let eig = nalgebra::DMatrix::from_row_slice(m, m, c).symmetric_eigen();
                let top = eig.eigenvalues.imax();
                let scale = eig.eigenvalues[top].max(0.0).sqrt();
                for (fi, vi) in f.iter_mut().zip(eig.eigenvectors.column(top).iter()) {
                    *fi = scale * vi;
                }
            });
        // D = diag(Σ C_K) − Σ diag(f_K f_Kᵀ)
        self.diagonal.iter_mut().for_each(|d| *d = 0.0);
        for c in 0..nc {
            let dofs = &self.cell_dofs[c * m..(c + 1) * m];
            let f = &self.directions[c * m..(c + 1) * m];
            for i in 0..m {
                self.diagonal[dofs[i] as usize] += cells[c * m * m + i * m + i] - f[i] * f[i];
            }
        }
        if let Some(d) = self.diagonal.iter().position(|&v| !(v > 0.0)) {
            return Err(LinalgError::NotPositiveDefinite {
                index: d,
                value: self.diagonal[d],
            });
        }
        // S = I + Fᵀ D⁻¹ F
        self.pair_values.iter_mut().for_each(|v| *v = 0.0);
        let diag = self.pairs.diagonal_positions();
        for c in 0..nc {
            let dofs = &self.cell_dofs[c * m..(c + 1) * m];
            let f = &self.directions[c * m..(c + 1) * m];
            let s: f64 = (0..m)
                .map(|i| f[i] * f[i] / self.diagonal[dofs[i] as usize])
                .sum();
            self.pair_values[diag[c]] += 1.0 + s;
        }
        for p in 0..self.pairs.num_cells() {
            let pair = self.pairs.cell_dofs(p);
            let (k, l) = (pair[0] as usize, pair[1] as usize);
            let mut s = 0.0;
            for &(i, j, d) in &self.shared[self.shared_ptr[p]..self.shared_ptr[p + 1]] {
                s += self.directions[k * m + i as usize] * self.directions[l * m + j as usize]
                    / self.diagonal[d as usize];
            }
            // the pair's off-diagonal entries S_KL = S_LK
            self.pairs
                .add_cell_matrix(p, &[0.0, s, s, 0.0], None, &mut self.pair_values);
        }
        self.s_solver.factor(&self.pair_values)?;
        self.factored = true;
        Ok(())
    }

    /// `z = P⁻¹ r` for `ncols` vectors stored one after another (`t`: `ncols × num_cells`
    /// scratch).
    fn precondition(&mut self, r: &[f64], z: &mut [f64], t: &mut [f64], ncols: usize) {
        let m = self.local_dim;
        let n = self.diagonal.len();
        let nc = self.directions.len() / m;
        for c in 0..ncols {
            let (zc, rc) = (&mut z[c * n..(c + 1) * n], &r[c * n..(c + 1) * n]);
            zc.par_iter_mut()
                .zip(rc.par_iter().zip(self.diagonal.par_iter()))
                .for_each(|(zi, (ri, di))| *zi = ri / di);
            let zc = &*zc;
            t[c * nc..(c + 1) * nc]
                .par_iter_mut()
                .zip(
                    self.cell_dofs
                        .par_chunks(m)
                        .zip(self.directions.par_chunks(m)),
                )
                .for_each(|(t, (dofs, f))| {
                    *t = dofs.iter().zip(f).map(|(&d, fi)| fi * zc[d as usize]).sum();
                });
        }
        self.s_solver.solve_in_place(&mut t[..ncols * nc], ncols);
        let (ptr, owners, f) = (&self.owner_ptr, &self.owners, &self.directions);
        for c in 0..ncols {
            let tc = &t[c * nc..(c + 1) * nc];
            z[c * n..(c + 1) * n]
                .par_iter_mut()
                .zip(self.diagonal.par_iter())
                .enumerate()
                .for_each(|(d, (zd, dd))| {
                    let mut s = 0.0;
                    for &(k, i) in &owners[ptr[d]..ptr[d + 1]] {
                        s += f[k as usize * m + i as usize] * tc[k as usize];
                    }
                    *zd -= s / dd;
                });
        }
    }

    /// `y = A x` for `ncols` vectors stored one after another, the matrix read once for up to
    /// three of them (rayon over rows; each row summed in order, so the result is
    /// deterministic).
    fn apply(&self, x: &[f64], y: &mut [f64], ncols: usize) {
        let (cp, ri, v) = (&self.col_ptr, &self.row_idx, &self.values);
        let n = self.diagonal.len();
        // row i of the columns c0..c0 + width
        let rows = |i: usize, c0: usize, out: &mut [f64]| {
            for k in cp[i]..cp[i + 1] {
                for (c, o) in out.iter_mut().enumerate() {
                    *o += v[k] * x[(c0 + c) * n + ri[k]];
                }
            }
        };
        let mut c0 = 0;
        for group in y[..n * ncols].chunks_mut(3 * n) {
            match group.len() / n {
                1 => group.par_iter_mut().enumerate().for_each(|(i, y0)| {
                    let mut o = [0.0];
                    rows(i, c0, &mut o);
                    *y0 = o[0];
                }),
                2 => {
                    let (a, b) = group.split_at_mut(n);
                    a.par_iter_mut()
                        .zip(b.par_iter_mut())
                        .enumerate()
                        .for_each(|(i, (y0, y1))| {
                            let mut o = [0.0; 2];
                            rows(i, c0, &mut o);
                            (*y0, *y1) = (o[0], o[1]);
                        });
                }
                _ => {
                    let (a, bc) = group.split_at_mut(n);
                    let (b, c) = bc.split_at_mut(n);
                    a.par_iter_mut()
                        .zip(b.par_iter_mut().zip(c.par_iter_mut()))
                        .enumerate()
                        .for_each(|(i, (y0, (y1, y2)))| {
                            let mut o = [0.0; 3];
                            rows(i, c0, &mut o);
                            (*y0, *y1, *y2) = (o[0], o[1], o[2]);
                        });
                }
            }
            c0 += 3;
        }
    }

    /// Solves `A X = B` in place for `ncols` right-hand sides stored column after column:
    /// preconditioned CG from zero on all columns at once (one matrix pass per iteration),
    /// then each column checked against its true residual and, where that is above the
    /// tolerance, continued alone from the true residual while that keeps improving
    /// (round-off makes the tracked and the true residual drift apart on ill-conditioned
    /// systems).
    ///
    /// # Errors
    /// No matrix yet, or a column that did not reach the tolerance in the iteration limit.
    pub(crate) fn solve(&mut self, rhs: &mut [f64], ncols: usize) -> Result<(), LinalgError> {
        if !self.factored {
            return Err(LinalgError::Factorization(
                "low-rank CG solve before a matrix was set".into(),
            ));
        }
        let n = self.diagonal.len();
        let b = rhs[..n * ncols].to_vec();
        rhs[..n * ncols].iter_mut().for_each(|x| *x = 0.0);
        self.last_iterations = self.cg(&b, &mut rhs[..n * ncols], ncols)?;
        for c in 0..ncols {
            let (bc, xc) = (&b[c * n..(c + 1) * n], &mut rhs[c * n..(c + 1) * n]);
            let mut best = f64::INFINITY;
            loop {
                let now = self.true_residual(bc, xc);
                if now <= self.rel_tol || now >= 0.5 * best {
                    break;
                }
                best = now;
                self.last_iterations += self.cg(bc, xc, 1)?;
            }
        }
        Ok(())
    }

    /// `‖b − A x‖ / ‖b‖` of one column (0 for `b = 0`).
    fn true_residual(&self, b: &[f64], x: &[f64]) -> f64 {
        let mut ax = vec![0.0; b.len()];
        self.apply(x, &mut ax, 1);
        let b_norm = dot(b, b).sqrt();
        if b_norm == 0.0 {
            return 0.0;
        }
        ax.par_iter_mut()
            .zip(b.par_iter())
            .for_each(|(a, b)| *a = b - *a);
        dot(&ax, &ax).sqrt() / b_norm
    }

    /// Preconditioned CG on `ncols` columns at once from the `x` given, each column until its
    /// tracked residual is below `rel_tol ‖b‖`: the iterations, summed over the columns.
    fn cg(&mut self, b: &[f64], x: &mut [f64], ncols: usize) -> Result<usize, LinalgError> {
        let n = self.diagonal.len();
        let nc = self.directions.len() / self.local_dim;
        let (mut z, mut p, mut q) = (
            vec![0.0; n * ncols],
            vec![0.0; n * ncols],
            vec![0.0; n * ncols],
        );
        let mut t = vec![0.0; nc * ncols];
        let mut r = vec![0.0; n * ncols];
        self.apply(x, &mut q, ncols);
        r.par_iter_mut()
            .zip(b.par_iter().zip(q.par_iter()))
            .for_each(|(r, (b, q))| *r = b - q);
        let col = |v: &[f64], c: usize| v[c * n..(c + 1) * n].to_vec();
        let b_norm: Vec<f64> = (0..ncols)
            .map(|c| dot(&col(b, c), &col(b, c)).sqrt())
            .collect();
        let norm_of = |r: &[f64], c: usize| {
            let rc = &r[c * n..(c + 1) * n];
            dot(rc, rc).sqrt() / b_norm[c]
        };
        let mut active: Vec<bool> = (0..ncols)
            .map(|c| b_norm[c] > 0.0 && norm_of(&r, c) > self.rel_tol)
            .collect();
        self.precondition(&r, &mut z, &mut t, ncols);
        p.copy_from_slice(&z);
        let mut rz: Vec<f64> = (0..ncols)
            .map(|c| dot(&r[c * n..(c + 1) * n], &z[c * n..(c + 1) * n]))
            .collect();
        let mut used = 0;
        let mut steps = 0;
        while active.iter().any(|&a| a) {
            if steps == self.max_iterations {
                let c = active.iter().position(|&a| a).unwrap_or(0);
                return Err(LinalgError::Krylov(format!(
                    "low-rank CG did not converge: relative residual {:.1e} after {} \
                     iterations (solver.cg_max_iterations)",
                    norm_of(&r, c),
                    self.max_iterations
                )));
            }
            steps += 1;
            self.apply(&p, &mut q, ncols);
            let moving: Vec<usize> = (0..ncols).filter(|&c| active[c]).collect();
            for c in moving {
                used += 1;
                let s = c * n..(c + 1) * n;
                let alpha = rz[c] / dot(&p[s.clone()], &q[s.clone()]);
                x[s.clone()]
                    .par_iter_mut()
                    .zip(r[s.clone()].par_iter_mut())
                    .zip(p[s.clone()].par_iter().zip(q[s.clone()].par_iter()))
                    .for_each(|((x, r), (p, q))| {
                        *x += alpha * p;
                        *r -= alpha * q;
                    });
                let res = norm_of(&r, c);
                if !res.is_finite() {
                    return Err(LinalgError::Krylov(format!(
                        "low-rank CG broke down after {steps} iterations (a residual of {res}): \
                         the matrix is not SPD"
                    )));
                }
                if res <= self.rel_tol {
                    active[c] = false;
                }
            }
            self.precondition(&r, &mut z, &mut t, ncols);
            for c in (0..ncols).filter(|&c| active[c]) {
                let s = c * n..(c + 1) * n;
                let rz_new = dot(&r[s.clone()], &z[s.clone()]);
                let beta = rz_new / rz[c];
                rz[c] = rz_new;
                p[s.clone()]
                    .par_iter_mut()
                    .zip(z[s].par_iter())
                    .for_each(|(p, z)| *p = z + beta * *p);
            }
        }
        Ok(used)
    }
}

/// `a · b` summed in fixed blocks (in parallel) and the blocks in order: the same result
/// whatever the number of threads.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    const BLOCK: usize = 4096;
    let partial: Vec<f64> = a
        .par_chunks(BLOCK)
        .zip(b.par_chunks(BLOCK))
        .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u * v).sum::<f64>())
        .collect();
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cells of a chain of `n` "facets" of two dofs each, every cell holding two neighbouring
    /// facets (4 dofs): `C_K = ε M + w f fᵀ`, a small mass-like part and one large direction.
    fn chain(n: usize, eps: f64) -> (ScatterPlan, Vec<f64>, Vec<f64>) {
        let nc = n - 1;
        let cell_dofs: Vec<u32> = (0..nc as u32)
            .flat_map(|c| [2 * c, 2 * c + 1, 2 * c + 2, 2 * c + 3])
            .collect();
        let plan = ScatterPlan::build(2 * n, 4, &cell_dofs);
        let mut cells = Vec::new();
        for c in 0..nc {
            let w = 1.0 + (c % 7) as f64;
            let f = [1.0, -0.5 + 0.1 * (c % 3) as f64, -1.0, 0.7];
            for i in 0..4 {
                for j in 0..4 {
                    let mass = if i == j {
                        2.0
                    } else if i / 2 == j / 2 {
                        1.0
                    } else {
                        0.0
                    };
                    cells.push(eps * mass + w * f[i] * f[j]);
                }
            }
        }
        let mut values = plan.zero_values();
        for c in 0..nc {
            plan.add_cell_matrix(c, &cells[c * 16..(c + 1) * 16], None, &mut values);
        }
        (plan, values, cells)
    }

    #[test]
    fn solves_to_tolerance_in_few_iterations_whatever_the_scale_split() {
        for eps in [1e-2, 1e-6, 1e-9] {
            let (plan, values, cells) = chain(200, eps);
            let n = plan.num_dofs();
            let mut cg = LowRankCg::new(&plan, 1e-12, 200).unwrap();
            cg.factor(&values, &cells).unwrap();
            // 1, 2, 3 and 4 columns at once (the matrix pass takes up to three together): each
            // column solves its own system (its own backward error)
            let b: Vec<f64> = (0..4 * n)
                .map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.1 + (i / n) as f64 * 0.01)
                .collect();
            for ncols in 1..=4 {
                let mut x = b[..ncols * n].to_vec();
                cg.solve(&mut x, ncols).unwrap();
                // one rank-one term per cell: the preconditioner is nearly exact
                assert!(
                    cg.last_iterations <= ncols * 30,
                    "eps {eps}: {} iterations for {ncols} columns",
                    cg.last_iterations
                );
                let (cp, ri) = plan.pattern();
                for c in 0..ncols {
                    let (xc, bc) = (&x[c * n..(c + 1) * n], &b[c * n..(c + 1) * n]);
                    let mut r2 = 0.0;
                    for i in 0..n {
                        let ax: f64 = (cp[i]..cp[i + 1]).map(|k| values[k] * xc[ri[k]]).sum();
                        r2 += (bc[i] - ax).powi(2);
                    }
                    // normwise backward error ‖b − A x‖ / (‖A‖_F ‖x‖ + ‖b‖), a direct solve's
                    // ~1e-16
                    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
                    let eta = r2.sqrt() / (norm(&values) * norm(xc) + norm(bc));
                    assert!(eta < 1e-14, "eps {eps}, column {c}: backward error {eta:e}");
                }
            }
        }
    }

    #[test]
    fn refuses_a_solve_before_a_matrix_and_a_non_spd_matrix() {
        let (plan, values, mut cells) = chain(10, 1e-3);
        let mut cg = LowRankCg::new(&plan, 1e-12, 50).unwrap();
        let mut x = vec![1.0; plan.num_dofs()];
        assert!(cg.solve(&mut x, 1).is_err());
        cells.iter_mut().for_each(|v| *v = -*v);
        let negated: Vec<f64> = values.iter().map(|v| -v).collect();
        assert!(cg.factor(&negated, &cells).is_err());
    }
}
