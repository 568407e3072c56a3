//! Deterministic parallel sums over cells: the cells are cut into fixed blocks, each block is
//! summed in cell order on some thread and the block sums are added in block order. Unlike a
//! rayon `sum`, whose reduction tree follows the work stealing of the moment, the result does
//! not depend on scheduling, so runs, restarts and thread counts agree bit for bit.

use rayon::prelude::*;

/// Cells per block (a fixed constant: it is part of the summation order).
const BLOCK: usize = 1024;

/// `Σ_{c < n} f(c)` in a fixed order, computed in parallel.
pub fn cell_sum<F: Fn(usize) -> f64 + Sync>(n: usize, f: F) -> f64 {
    cell_sum2(n, |c| [f(c), 0.0])[0]
}

/// [`cell_sum`] of a pair of values.
pub fn cell_sum2<F: Fn(usize) -> [f64; 2] + Sync>(n: usize, f: F) -> [f64; 2] {
    let add = |a: [f64; 2], v: [f64; 2]| [a[0] + v[0], a[1] + v[1]];
    let partial: Vec<[f64; 2]> = (0..n.div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            (b * BLOCK..((b + 1) * BLOCK).min(n))
                .map(&f)
                .fold([0.0; 2], add)
        })
        .collect();
    partial.into_iter().fold([0.0; 2], add)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-identical to the sequential blockwise sum, whatever the thread count.
    #[test]
    fn sum_is_the_fixed_order_sum_on_any_pool() {
        let f = |c: usize| ((c as f64) * 0.37).sin() * 1e-3 + 1.0 / (1.0 + c as f64);
        let n = 10 * BLOCK + 17;
        let mut expected = 0.0;
        for b in 0..n.div_ceil(BLOCK) {
            expected += (b * BLOCK..((b + 1) * BLOCK).min(n)).map(f).sum::<f64>();
        }
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for _ in 0..5 {
                let s = pool.install(|| cell_sum(n, f));
                assert_eq!(s.to_bits(), expected.to_bits());
                let s2 = pool.install(|| cell_sum2(n, |c| [f(c), 2.0 * f(c)]));
                assert_eq!(s2[0].to_bits(), expected.to_bits());
            }
        }
        assert_eq!(cell_sum(0, f), 0.0);
    }
}
