//! Box-bounded ℓ² projection (docs/method.md#bounded-l2-projection): per cell the convex QP
//! `min ½ cᵀ N_p c − Q_pᵀ c` subject to `l ≤ c_i ≤ u` on the Lagrange nodal values, solved
//! exactly by a primal active-set method. Overshoot-free for `P_1`; not conservative.

use super::{particle_contributions, ParticleView, ProjectionError, UNISOLVENCE_TOL};
use crate::fem::{Buffer, CellBasis, DgField};
use crate::linalg::{cholesky_in_place, cholesky_solve_in_place};
use crate::mesh::{Mesh, ReferenceCell};
use rayon::prelude::*;

/// Bounded ℓ² fit of a scalar particle property into `DG P_k` with nodal bounds `[lower, upper]`.
///
/// # Errors
/// As [`super::project_l2`].
pub fn project_bounded_l2<const D: usize, C: ReferenceCell<D>, B: CellBasis<D>>(
    mesh: &Mesh<D, C>,
    basis: &B,
    particles: &ParticleView<D>,
    lower: f64,
    upper: f64,
) -> Result<DgField, ProjectionError> {
    assert_eq!(particles.dim, 1, "bounded projection is scalar");
    let n = basis.dim();
    let degree = basis.degree();
    let mut field = DgField::zeros_for(mesh.num_cells(), basis, 1);
    field
        .values
        .par_chunks_mut(n)
        .enumerate()
        .try_for_each(|(c, out)| {
            let mut np = B::Matrix::zeroed();
            let mut qp = B::Values::zeroed();
            let (np, qp) = (np.as_mut(), qp.as_mut());
            let found = particle_contributions(mesh, basis, particles, c, np, qp);
            if found < n {
                return Err(ProjectionError::TooFewParticles {
                    cell: c,
                    found,
                    needed: n,
                    degree,
                });
            }
            box_qp::<B::Matrix, B::Values>(&np[..n * n], &qp[..n], n, lower, upper, out).map_err(
                |_| ProjectionError::NotUnisolvent {
                    cell: c,
                    found,
                    degree,
                },
            )
        })?;
    Ok(field)
}

/// Exact solution of `min ½ xᵀ A x − bᵀ x`, `lo ≤ x ≤ hi`, `A` SPD, by a primal active-set
/// method started from the clipped unconstrained minimiser. The work arrays are an `M`
/// (`n × n` entries or more) and a `V` (`n` or more).
pub(crate) fn box_qp<M: Buffer<f64>, V: Buffer<f64>>(
    a: &[f64],
    b: &[f64],
    n: usize,
    lo: f64,
    hi: f64,
    x: &mut [f64],
) -> Result<(), ()> {
    // unconstrained minimiser, clipped
    let mut l = M::zeroed();
    let l = l.as_mut();
    l[..n * n].copy_from_slice(a);
    cholesky_in_place(&mut l[..n * n], n, UNISOLVENCE_TOL).map_err(|_| ())?;
    x[..n].copy_from_slice(&b[..n]);
    cholesky_solve_in_place(&l[..n * n], n, &mut x[..n]);
    // 0 free, -1 at lower, +1 at upper
    let mut state = vec![0i8; n];
    for i in 0..n {
        if x[i] <= lo {
            x[i] = lo;
            state[i] = -1;
        } else if x[i] >= hi {
            x[i] = hi;
            state[i] = 1;
        }
    }
    for _ in 0..10 * n + 10 {
        // minimise over the free set with the active set fixed
        let free: Vec<usize> = (0..n).filter(|&i| state[i] == 0).collect();
        let m = free.len();
        if m > 0 {
            let mut af = M::zeroed();
            let mut rhs = V::zeroed();
            let (af, rhs) = (af.as_mut(), rhs.as_mut());
            for (r, &i) in free.iter().enumerate() {
                rhs[r] = b[i];
                for j in 0..n {
                    if state[j] != 0 {
                        rhs[r] -= a[i * n + j] * x[j];
                    }
                }
                for (s, &j) in free.iter().enumerate() {
                    af[r * m + s] = a[i * n + j];
                }
            }
            cholesky_in_place(&mut af[..m * m], m, UNISOLVENCE_TOL).map_err(|_| ())?;
            cholesky_solve_in_place(&af[..m * m], m, &mut rhs[..m]);
            // step from the feasible x towards the free minimiser, stop at the first bound
            let mut alpha = 1.0f64;
            let mut block = None;
            for (r, &i) in free.iter().enumerate() {
                let step = rhs[r] - x[i];
                if step < 0.0 && x[i] + step < lo {
                    let t = (lo - x[i]) / step;
                    if t < alpha {
                        alpha = t;
                        block = Some((i, -1i8));
                    }
                } else if step > 0.0 && x[i] + step > hi {
                    let t = (hi - x[i]) / step;
                    if t < alpha {
                        alpha = t;
                        block = Some((i, 1i8));
                    }
                }
            }
            for (r, &i) in free.iter().enumerate() {
                x[i] += alpha * (rhs[r] - x[i]);
            }
            if let Some((i, s)) = block {
                x[i] = if s < 0 { lo } else { hi };
                state[i] = s;
                continue;
            }
        }
        // KKT check on the active set: gradient g = A x − b
        let mut worst = None;
        let mut worst_v = 0.0;
        for i in 0..n {
            if state[i] == 0 {
                continue;
            }
            let g: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum::<f64>() - b[i];
            // at lower bound need g ≥ 0, at upper need g ≤ 0
            let violation = if state[i] < 0 { -g } else { g };
            if violation > worst_v + 1e-14 * b.iter().fold(1.0f64, |s, v| s.max(v.abs())) {
                worst_v = violation;
                worst = Some(i);
            }
        }
        match worst {
            Some(i) => state[i] = 0,
            None => return Ok(()),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_qp_matches_brute_force() {
        let mut rng = crate::particles::Rng::new(7);
        for _ in 0..200 {
            let n = 3;
            let m: Vec<f64> = (0..n * n).map(|_| rng.uniform() - 0.5).collect();
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = (0..n).map(|k| m[k * n + i] * m[k * n + j]).sum::<f64>()
                        + if i == j { 0.1 } else { 0.0 };
                }
            }
            let b: Vec<f64> = (0..n).map(|_| 4.0 * (rng.uniform() - 0.5)).collect();
            let mut x = vec![0.0; n];
            box_qp::<[f64; 100], [f64; 10]>(&a, &b, n, -1.0, 1.0, &mut x).unwrap();
            let f = |x: &[f64]| {
                let mut v = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        v += 0.5 * x[i] * a[i * n + j] * x[j];
                    }
                    v -= b[i] * x[i];
                }
                v
            };
            // compare against a fine grid search
            let fx = f(&x);
            let g = 40;
            let mut best = f64::INFINITY;
            for i in 0..=g {
                for j in 0..=g {
                    for k in 0..=g {
                        let y = [
                            -1.0 + 2.0 * i as f64 / g as f64,
                            -1.0 + 2.0 * j as f64 / g as f64,
                            -1.0 + 2.0 * k as f64 / g as f64,
                        ];
                        best = best.min(f(&y));
                    }
                }
            }
            assert!(x.iter().all(|v| (-1.0..=1.0).contains(v)));
            assert!(fx <= best + 1e-12, "active set {fx} vs grid {best}");
        }
    }
}
