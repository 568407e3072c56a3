//! Nested-dissection orderings for the condensed systems (docs/design.md#performance-architecture).
//!
//! Geometric ([`dissect`]): every dof gets a point (the mean centroid of the cells that use it);
//! the dof set is split recursively at the median of its longer extent, and the dofs of the first
//! half that touch the second half form the separator, numbered after both halves. On the 2-D
//! meshes of this project this gives less fill and fewer flops than AMD, and a balanced
//! elimination tree.
//!
//! METIS ([`metis_dissect`]): the multilevel nested dissection of the plan's graph by METIS
//! (vendored and compiled by the `metis-sys` crate, no system library), which needs no
//! coordinates.

use super::{LinalgError, ScatterPlan};

/// Fill-reducing ordering of a sparse factorisation (case-file key `solver.ordering`; without
/// it a case uses [`Ordering::NestedDissection`] on a structured mesh and [`Ordering::Metis`] on
/// a Gmsh mesh, `app::config::SolverConfig::ordering_for`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ordering {
    /// Geometric nested dissection ([`nested_dissection`]).
    #[default]
    NestedDissection,
    /// faer's approximate minimum degree.
    Amd,
    /// METIS multilevel nested dissection of the plan's graph ([`metis_dissect`]).
    Metis,
}

/// Parts with at most this many dofs are not split further (60 × 240 Stokes system: 15.5 M
/// factor entries with 16, 17.0 M with 64, 24.3 M with 256).
const LEAF_SIZE: usize = 16;
/// Cuts tried per split (the gaps between distinct coordinates nearest the median).
const MAX_CANDIDATES: usize = 12;

/// A nested-dissection elimination order and the sizes of its top-level split.
#[derive(Clone, Debug)]
pub struct Dissection {
    /// `order[new] = old`.
    pub order: Vec<usize>,
    /// `[first half, second half, separator]` sizes of the top-level split (the order lists
    /// the first half, then the second, then the separator); `None` if the graph was not split.
    pub top: Option<[usize; 3]>,
}

/// Elimination order `order[new] = old` by geometric nested dissection of the plan's graph;
/// `cell_points[c]` is a point of cell `c` (its centroid).
pub fn nested_dissection<const D: usize>(
    plan: &ScatterPlan,
    cell_points: &[[f64; D]],
) -> Vec<usize> {
    dissect(plan, cell_points).order
}

/// [`nested_dissection`] with the sizes of its top-level split (points of any dimension `D`;
/// a part is split across its longest extent).
pub fn dissect<const D: usize>(plan: &ScatterPlan, cell_points: &[[f64; D]]) -> Dissection {
    let n = plan.num_dofs();
    let nd = plan.local_dim();
    let mut point = vec![[0.0f64; D]; n];
    let mut uses = vec![0u32; n];
    for (c, p) in cell_points.iter().enumerate() {
        for &d in plan.cell_dofs(c) {
            let d = d as usize;
            for a in 0..D {
                point[d][a] += p[a];
            }
            uses[d] += 1;
        }
    }
    assert_eq!(
        cell_points.len() * nd,
        plan.num_cells() * nd,
        "one point per cell"
    );
    for (p, &u) in point.iter_mut().zip(&uses) {
        if u > 0 {
            for pa in p.iter_mut() {
                *pa /= u as f64;
            }
        }
    }
    let (col_ptr, row_idx) = plan.pattern();
    // farthest reach of an edge of the graph along each axis: bounds the band of a cut
    let mut reach = [0.0f64; D];
    for d in 0..n {
        for &r in &row_idx[col_ptr[d]..col_ptr[d + 1]] {
            for (a, ra) in reach.iter_mut().enumerate() {
                *ra = ra.max((point[r][a] - point[d][a]).abs());
            }
        }
    }
    let mut label = vec![0u32; n];
    let mut next_label = 1u32;
    let mut order = Vec::with_capacity(n);
    let mut top = None;
    let mut stack = vec![Task::Split((0..n).collect())];
    // explicit stack: a part is split into [first, second, separator], emitted in that order
    while let Some(task) = stack.pop() {
        let mut ids = match task {
            Task::Emit(ids) => {
                order.extend_from_slice(&ids);
                continue;
            }
            Task::Split(ids) => ids,
        };
        if ids.len() <= LEAF_SIZE {
            order.extend_from_slice(&ids);
            continue;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for &d in &ids {
            for a in 0..D {
                lo[a] = lo[a].min(point[d][a]);
                hi[a] = hi[a].max(point[d][a]);
            }
        }
        // the longest extent (ties: the first axis)
        let mut axis = 0;
        for a in 1..D {
            if hi[a] - lo[a] > hi[axis] - lo[axis] {
                axis = a;
            }
        }
        let eps = 1e-9 * (hi[axis] - lo[axis]).max(f64::MIN_POSITIVE);
        ids.sort_unstable_by(|&a, &b| point[a][axis].total_cmp(&point[b][axis]).then(a.cmp(&b)));
        let tag = next_label;
        next_label += 1;
        for &d in &ids {
            label[d] = tag;
        }
        let coord = |d: usize| point[d][axis];
        // candidate cuts: gaps between distinct coordinates near the median
        let m = ids.len();
        let mut candidates: Vec<usize> = (m * 7 / 20..=m * 13 / 20)
            .filter(|&i| i > 0 && coord(ids[i]) - coord(ids[i - 1]) > eps)
            .collect();
        candidates.sort_by_key(|&i| i.abs_diff(m / 2));
        candidates.truncate(MAX_CANDIDATES);
        // (separator size, cut, separator on the upper side)
        let mut best: Option<(usize, usize, bool)> = None;
        let crosses = |d: usize, cut: f64, upper: bool| {
            row_idx[col_ptr[d]..col_ptr[d + 1]]
                .iter()
                .any(|&r| label[r] == tag && ((coord(r) < cut) == upper))
        };
        for &i in &candidates {
            let cut = 0.5 * (coord(ids[i - 1]) + coord(ids[i]));
            let upper = ids[i..]
                .iter()
                .take_while(|&&d| coord(d) <= cut + reach[axis] + eps)
                .filter(|&&d| crosses(d, cut, true))
                .count();
            let lower = ids[..i]
                .iter()
                .rev()
                .take_while(|&&d| coord(d) >= cut - reach[axis] - eps)
                .filter(|&&d| crosses(d, cut, false))
                .count();
            for (size, up) in [(upper, true), (lower, false)] {
                if best.is_none_or(|b| size < b.0) {
                    best = Some((size, i, up));
                }
            }
        }
        let Some((_, i, upper)) = best else {
            // no gap near the median (all points coincide): keep the part whole
            order.extend_from_slice(&ids);
            continue;
        };
        let cut = 0.5 * (coord(ids[i - 1]) + coord(ids[i]));
        let is_separator: Vec<bool> = ids
            .iter()
            .enumerate()
            .map(|(j, &d)| (j >= i) == upper && crosses(d, cut, upper))
            .collect();
        let mut first = Vec::with_capacity(i);
        let mut second = Vec::with_capacity(m - i);
        let mut separator = Vec::new();
        for (j, &d) in ids.iter().enumerate() {
            if is_separator[j] {
                separator.push(d);
            } else if j < i {
                first.push(d);
            } else {
                second.push(d);
            }
        }
        if order.is_empty() && stack.is_empty() {
            top = Some([first.len(), second.len(), separator.len()]);
        }
        stack.push(Task::Emit(separator));
        stack.push(Task::Split(second));
        stack.push(Task::Split(first));
    }
    debug_assert_eq!(order.len(), n);
    Dissection { order, top }
}

enum Task {
    Split(Vec<usize>),
    Emit(Vec<usize>),
}

/// METIS keeps its random-number state in C globals: one call at a time.
static METIS_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Elimination order by METIS nested dissection of the plan's graph (dofs adjacent when they
/// share a cell), with the sizes of its top-level split.
///
/// `METIS_NodeNDP` with two parts is METIS' nested dissection (`METIS_NodeND`: graph compression
/// of dofs with equal adjacency, multilevel vertex bisection, minimum degree below 200 vertices)
/// that also reports the top separator: the order lists the first part, the second part, then
/// the separator, as [`dissect`]'s does, so the two-domain factorisation can use it. It is
/// deterministic (METIS seeds its generator on every call) and independent of the thread count.
///
/// # Errors
/// A graph too large for METIS' 32-bit indices, or a METIS failure.
pub fn metis_dissect(plan: &ScatterPlan) -> Result<Dissection, LinalgError> {
    use metis_sys as m;
    let n = plan.num_dofs();
    let (col_ptr, row_idx) = plan.pattern();
    let too_large = || LinalgError::Factorization(format!("{n} unknowns are too many for METIS"));
    let idx = |v: usize| m::idx_t::try_from(v).map_err(|_| too_large());
    // the pattern without its diagonal, as METIS' CSR adjacency
    let mut xadj = Vec::with_capacity(n + 1);
    let mut adjncy = Vec::with_capacity(row_idx.len().saturating_sub(n));
    xadj.push(0);
    for d in 0..n {
        for &r in &row_idx[col_ptr[d]..col_ptr[d + 1]] {
            if r != d {
                adjncy.push(idx(r)?);
            }
        }
        xadj.push(idx(adjncy.len())?);
    }
    if adjncy.is_empty() {
        // nothing to order (also keeps METIS away from empty graphs)
        return Ok(Dissection {
            order: (0..n).collect(),
            top: None,
        });
    }
    let nvtxs = idx(n)?;
    let mut options = [0 as m::idx_t; m::METIS_NOPTIONS as usize];
    let mut perm = vec![0 as m::idx_t; n];
    let mut iperm = vec![0 as m::idx_t; n];
    let mut sizes = [0 as m::idx_t; 3];
    let status = {
        let _guard = METIS_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        // SAFETY: `options` has METIS_NOPTIONS entries; `xadj` (n + 1), `adjncy` (xadj[n]),
        // `perm` and `iperm` (n each) and `sizes` (2·2 − 1 = 3) are the sizes METIS_NodeNDP
        // reads and writes; a null `vwgt` means unit vertex weights; METIS keeps no pointer
        // after returning.
        unsafe {
            m::METIS_SetDefaultOptions(options.as_mut_ptr());
            options[m::moptions_et_METIS_OPTION_NUMBERING as usize] = 0;
            // as METIS_NodeND does when compression merges dofs (every condensed system here
            // has several dofs per facet): two separators tried per bisection, the smaller kept
            options[m::moptions_et_METIS_OPTION_NSEPS as usize] = 2;

            m::METIS_NodeNDP(
                nvtxs,
                xadj.as_mut_ptr(),
                adjncy.as_mut_ptr(),
                std::ptr::null_mut(),
                2,
                options.as_mut_ptr(),
                perm.as_mut_ptr(),
                iperm.as_mut_ptr(),
                sizes.as_mut_ptr(),
            )
        }
    };
    if status != m::rstatus_et_METIS_OK {
        return Err(LinalgError::Factorization(format!(
            "METIS nested dissection failed (status {status})"
        )));
    }
    let order: Vec<usize> = perm.iter().map(|&p| p as usize).collect();
    let [n1, n2, ns] = sizes.map(|s| s as usize);
    let top = (n1 + n2 + ns == n).then_some([n1, n2, ns]);
    let blocks = match top {
        Some(_) => vec![0, n1, n1 + n2, n],
        None => vec![0, n],
    };
    Ok(Dissection {
        order: postorder_blocks(plan, order, &blocks),
        top,
    })
}

/// The order with each block `blocks[b]..blocks[b + 1]` of positions renumbered in a postorder
/// of its part of the elimination tree (children before parents, smaller first).
///
/// METIS orders its small leaf parts by multiple minimum degree, which interleaves independent
/// branches of the elimination tree; faer detects supernodes only among consecutive columns, so
/// such an order factors in many small supernodes. A topological reordering of the elimination
/// tree has the same factor structure (and flops), and one within the blocks keeps the top-level
/// split. (Measured: the METIS order factors 1.5–2× faster postordered, e.g. 30 × 120
/// Rayleigh–Taylor Stokes system 0.054 s instead of 0.096 s; docs/design.md#fill-reducing-ordering.)
fn postorder_blocks(plan: &ScatterPlan, order: Vec<usize>, blocks: &[usize]) -> Vec<usize> {
    const NONE: usize = usize::MAX;
    let n = order.len();
    let (col_ptr, row_idx) = plan.pattern();
    let mut position = vec![0usize; n];
    for (new, &old) in order.iter().enumerate() {
        position[old] = new;
    }
    // elimination tree of the ordered matrix (Liu's algorithm with path compression)
    let mut parent = vec![NONE; n];
    let mut ancestor = vec![NONE; n];
    for (j, &old) in order.iter().enumerate() {
        for &r in &row_idx[col_ptr[old]..col_ptr[old + 1]] {
            let mut i = position[r];
            if i >= j {
                continue;
            }
            while ancestor[i] != NONE && ancestor[i] != j {
                let next = ancestor[i];
                ancestor[i] = j;
                i = next;
            }
            if ancestor[i] == NONE {
                ancestor[i] = j;
                parent[i] = j;
            }
        }
    }
    // children lists (ascending) of the tree restricted to each block
    let mut block_end = vec![0usize; n];
    for b in blocks.windows(2) {
        block_end[b[0]..b[1]].fill(b[1]);
    }
    let mut first_child = vec![NONE; n];
    let mut next_sibling = vec![NONE; n];
    for j in (0..n).rev() {
        let p = parent[j];
        if p != NONE && p < block_end[j] {
            next_sibling[j] = first_child[p];
            first_child[p] = j;
        }
    }
    let mut result = Vec::with_capacity(n);
    let mut stack: Vec<usize> = Vec::new();
    for j in 0..n {
        if parent[j] != NONE && parent[j] < block_end[j] {
            continue; // not a root of its block
        }
        // iterative depth-first postorder from root j
        stack.push(j);
        while let Some(&top) = stack.last() {
            let c = first_child[top];
            if c != NONE {
                first_child[top] = next_sibling[c];
                stack.push(c);
            } else {
                stack.pop();
                result.push(order[top]);
            }
        }
    }
    debug_assert_eq!(result.len(), n);
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::{Factorization, SymmetricSolver};

    #[test]
    fn nested_dissection_is_a_permutation_with_less_fill_than_amd() {
        let (plan, pts) = crate::linalg::bilinear_grid(120);
        let order = nested_dissection(&plan, &pts);
        let mut seen = vec![false; plan.num_dofs()];
        for &d in &order {
            assert!(!seen[d]);
            seen[d] = true;
        }
        // exact fill (simplicial structure, no supernode padding): ND 580 143 < AMD 663 567
        let exact = |order: Option<&[usize]>| {
            crate::linalg::sparse::symbolic_cholesky(
                &plan,
                order,
                faer::sparse::linalg::SupernodalThreshold::FORCE_SIMPLICIAL,
            )
            .unwrap()
            .len_val()
        };
        let (nd, amd) = (exact(Some(&order)), exact(None));
        assert!(nd < amd, "exact nnz(L): nested dissection {nd}, AMD {amd}");
        // and the solver accepts the order
        SymmetricSolver::analyse_ordered(&plan, Factorization::Cholesky, Some(&order)).unwrap();
    }

    #[test]
    fn metis_order_is_a_permutation_whose_top_split_separates() {
        let (plan, _) = crate::linalg::bilinear_grid(60);
        let n = plan.num_dofs();
        let dissection = metis_dissect(&plan).unwrap();
        let mut position = vec![usize::MAX; n];
        for (new, &old) in dissection.order.iter().enumerate() {
            assert_eq!(position[old], usize::MAX, "dof {old} twice");
            position[old] = new;
        }
        let [n1, n2, ns] = dissection.top.expect("a top-level split");
        assert_eq!(n1 + n2 + ns, n);
        assert!(
            n1 > n / 4 && n2 > n / 4 && ns > 0 && ns < n / 10,
            "{n1} {n2} {ns}"
        );
        // no edge between the two halves
        let part = |d: usize| match position[d] {
            p if p < n1 => 0,
            p if p < n1 + n2 => 1,
            _ => 2,
        };
        let (col_ptr, row_idx) = plan.pattern();
        for d in 0..n {
            for &r in &row_idx[col_ptr[d]..col_ptr[d + 1]] {
                assert!(
                    part(d) == 2 || part(r) == 2 || part(d) == part(r),
                    "dofs {d} and {r} couple the two halves"
                );
            }
        }
        // the same order again (METIS reseeds on every call)
        assert_eq!(metis_dissect(&plan).unwrap().order, dissection.order);
        // and the solver splits at it
        let solver = SymmetricSolver::analyse_with(
            &plan,
            Factorization::Cholesky,
            Ordering::Metis,
            &[] as &[[f64; 2]],
        )
        .unwrap();
        assert_eq!(solver.split_sizes(), Some([n1, n2, ns]));
    }
}
