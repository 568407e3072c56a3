//! Reference cells: the dimension, the vertices and the facet numbering of a cell type, and
//! barycentric coordinates on it (docs/design.md#dimension-generic-core).
//!
//! A cell type is a zero-sized type implementing [`ReferenceCell<D>`], `D` being the spatial
//! (= topological) dimension. Arrays indexed by the local vertices or facets of a cell are the
//! associated types [`ReferenceCell::VertexArray`] and [`ReferenceCell::FacetArray`] (plain
//! arrays `[T; N]`), because array lengths computed from a generic parameter (`[T; D + 1]`)
//! are not stable Rust.
//!
//! # Numbering convention (all simplices)
//!
//! Reference vertex `0` is the origin and vertex `i ≥ 1` the unit vector `e_{i−1}`. Local facet
//! `j` is the facet **opposite local vertex `j`**; its local vertices are, in this order,
//! `(j+1) % N, (j+2) % N, …, (j+D) % N` with `N = D + 1`:
//!
//! * triangle ([`Triangle`], `D = 2`): facet `j` = `((j+1)%3, (j+2)%3)`, i.e. facets
//!   `(1,2), (2,0), (0,1)`; on a counter-clockwise triangle each runs counter-clockwise.
//! * tetrahedron (`Simplex<3, 4>`; its numbering and barycentrics come with the generic
//!   [`Simplex`] implementation, its geometry and kernels are the 3D issue's job): facet `j` =
//!   `((j+1)%4, (j+2)%4, (j+3)%4)`, i.e. facets `(1,2,3), (2,3,0), (3,0,1), (0,1,2)`. On a
//!   positively oriented tetrahedron the right-hand normal of this vertex order points
//!   **outward for even `j` and inward for odd `j`** (facet 0: `(1,1,1)`, facet 1: `+e_x`,
//!   facet 2: `−e_y`, facet 3: `+e_z`); code that needs an outward orientation must flip
//!   odd facets.
//!
//! Barycentric coordinates of a reference point `ξ` are `λ_0 = 1 − ξ_0 − … − ξ_{D−1}` (summed
//! left to right) and `λ_i = ξ_{i−1}`.

use std::fmt::Debug;
use std::ops::{Index, IndexMut};

/// The reference simplex of dimension `D` with `N = D + 1` vertices (a marker type).
///
/// The second parameter exists only because `D + 1` cannot be written as an array length in
/// generic code on stable Rust; `N == D + 1` is checked at compile time by every method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Simplex<const D: usize, const N: usize>;

/// The reference triangle `(0,0), (1,0), (0,1)`.
pub type Triangle = Simplex<2, 3>;

/// A reference cell of dimension `D`: vertices, facets and their numbering, barycentric
/// coordinates. Implemented for every [`Simplex`] (the code uses [`Triangle`] only); the
/// numbering follows the convention in the module documentation.
pub trait ReferenceCell<const D: usize>: Copy + Debug + Default + Send + Sync + 'static {
    /// Spatial (= topological) dimension.
    const DIM: usize = D;
    /// Number of vertices.
    const NUM_VERTICES: usize;
    /// Number of facets.
    const NUM_FACETS: usize;
    /// Number of vertices of each facet.
    const NUM_FACET_VERTICES: usize;
    /// `[T; NUM_VERTICES]`: one value per local vertex (cell connectivity, barycentrics).
    type VertexArray<T: Copy + Debug + Send + Sync>: Copy
        + Debug
        + Send
        + Sync
        + AsRef<[T]>
        + AsMut<[T]>
        + Index<usize, Output = T>
        + IndexMut<usize>;
    /// `[T; NUM_FACETS]`: one value per local facet (cell → facet connectivity, facet
    /// geometry).
    type FacetArray<T: Copy + Debug + Send + Sync>: Copy
        + Debug
        + Send
        + Sync
        + AsRef<[T]>
        + AsMut<[T]>
        + Index<usize, Output = T>
        + IndexMut<usize>;
    /// `[T; NUM_FACET_VERTICES]`: one value per vertex of a facet.
    type FacetVertexArray<T: Copy + Debug + Send + Sync>: Copy
        + Debug
        + Send
        + Sync
        + AsRef<[T]>
        + AsMut<[T]>
        + Index<usize, Output = T>
        + IndexMut<usize>;

    /// Reference coordinates of the vertices.
    fn vertices() -> Self::VertexArray<[f64; D]>;
    /// The local vertices of local facet `j`, in the order of the module convention.
    fn facet_vertices(j: usize) -> Self::FacetVertexArray<usize>;
    /// Barycentric coordinates `λ_0..λ_D` of the reference point `xi`.
    fn barycentric(xi: [f64; D]) -> Self::VertexArray<f64>;
    /// A vertex array from a function of the local vertex index.
    fn vertex_array<T: Copy + Debug + Send + Sync>(
        f: impl FnMut(usize) -> T,
    ) -> Self::VertexArray<T>;
    /// A facet array from a function of the local facet index.
    fn facet_array<T: Copy + Debug + Send + Sync>(f: impl FnMut(usize) -> T)
        -> Self::FacetArray<T>;
}

impl<const D: usize, const N: usize> Simplex<D, N> {
    /// Compile-time check `N == D + 1` (evaluated when a method is instantiated).
    const CHECK: () = assert!(N == D + 1, "Simplex<D, N> needs N = D + 1");

    /// Local vertex `i` (`0 ≤ i < D`) of local facet `j`: `(j + 1 + i) % N`.
    #[inline(always)]
    pub const fn facet_vertex(j: usize, i: usize) -> usize {
        let () = Self::CHECK;
        (j + 1 + i) % N
    }
}

impl<const D: usize, const N: usize> ReferenceCell<D> for Simplex<D, N> {
    const NUM_VERTICES: usize = N;
    const NUM_FACETS: usize = N;
    const NUM_FACET_VERTICES: usize = D;
    type VertexArray<T: Copy + Debug + Send + Sync> = [T; N];
    type FacetArray<T: Copy + Debug + Send + Sync> = [T; N];
    type FacetVertexArray<T: Copy + Debug + Send + Sync> = [T; D];

    #[inline]
    fn vertices() -> [[f64; D]; N] {
        let () = Self::CHECK;
        std::array::from_fn(|i| std::array::from_fn(|d| if d + 1 == i { 1.0 } else { 0.0 }))
    }

    #[inline(always)]
    fn facet_vertices(j: usize) -> [usize; D] {
        std::array::from_fn(|i| Self::facet_vertex(j, i))
    }

    #[inline(always)]
    fn barycentric(xi: [f64; D]) -> [f64; N] {
        let () = Self::CHECK;
        let mut l = [0.0; N];
        let mut l0 = 1.0;
        for d in 0..D {
            l0 -= xi[d];
            l[d + 1] = xi[d];
        }
        l[0] = l0;
        l
    }

    #[inline(always)]
    fn vertex_array<T: Copy + Debug + Send + Sync>(f: impl FnMut(usize) -> T) -> [T; N] {
        std::array::from_fn(f)
    }

    #[inline(always)]
    fn facet_array<T: Copy + Debug + Send + Sync>(f: impl FnMut(usize) -> T) -> [T; N] {
        std::array::from_fn(f)
    }
}

/// `n!`, the number of orderings of `n` items (a triangle facet of a tetrahedron has `3! = 6`
/// orientations, an edge of a triangle `2! = 2`).
pub const fn factorial(n: usize) -> usize {
    let mut f = 1;
    let mut k = 2;
    while k <= n {
        f *= k;
        k += 1;
    }
    f
}

/// Rank of the permutation `p` of `0..D` in lexicographic order (its Lehmer code read as a
/// factorial-base number), in `0..D!`: the identity has rank 0, and for `D = 2` the swap has
/// rank 1, so the rank of a facet's vertex permutation is its `flipped` bit in 2D.
#[inline]
pub fn permutation_rank<const D: usize>(p: &[usize; D]) -> usize {
    let mut rank = 0;
    for k in 0..D {
        let smaller_after = (k + 1..D).filter(|&m| p[m] < p[k]).count();
        rank = rank * (D - k) + smaller_after;
    }
    rank
}

/// The permutation of `0..D` of lexicographic rank `rank < D!` (inverse of
/// [`permutation_rank`]). Allocates nothing.
#[inline]
pub fn permutation_of_rank<const D: usize>(rank: usize) -> [usize; D] {
    assert!(
        rank < factorial(D),
        "rank {rank} of a permutation of {D} items"
    );
    // the Lehmer code: digit k < D − k counts the unused values below entry k
    let mut digits = [0; D];
    let mut r = rank;
    for k in (0..D).rev() {
        let base = D - k;
        digits[k] = r % base;
        r /= base;
    }
    let mut used = [false; D];
    std::array::from_fn(|k| {
        let mut skip = digits[k];
        let mut v = 0;
        while used[v] || skip > 0 {
            if !used[v] {
                skip -= 1;
            }
            v += 1;
        }
        used[v] = true;
        v
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_numbering() {
        assert_eq!(Triangle::DIM, 2);
        assert_eq!(Triangle::NUM_VERTICES, 3);
        assert_eq!(Triangle::NUM_FACETS, 3);
        assert_eq!(Triangle::NUM_FACET_VERTICES, 2);
        assert_eq!(Triangle::vertices(), [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        for j in 0..3 {
            assert_eq!(Triangle::facet_vertices(j), [(j + 1) % 3, (j + 2) % 3]);
            // facet j is opposite vertex j
            assert!(!Triangle::facet_vertices(j).contains(&j));
        }
    }

    #[test]
    fn barycentric_matches_the_two_dimensional_formula() {
        for xi in [[0.1, 0.2], [0.7, 0.05], [1.0 / 3.0, 1.0 / 3.0], [-0.3, 1.2]] {
            let l = Triangle::barycentric(xi);
            let expected: [f64; 3] = [1.0 - xi[0] - xi[1], xi[0], xi[1]];
            for i in 0..3 {
                assert_eq!(l[i].to_bits(), expected[i].to_bits());
            }
        }
        // vertices have unit barycentrics
        for (i, v) in Triangle::vertices().into_iter().enumerate() {
            let l = Triangle::barycentric(v);
            for k in 0..3 {
                assert_eq!(l[k], if k == i { 1.0 } else { 0.0 });
            }
        }
    }

    #[test]
    fn tetrahedron_convention_of_the_doc_comment() {
        // only the numbering (the 3D issue implements the cell's kernels)
        type Tet = Simplex<3, 4>;
        assert_eq!(Tet::NUM_FACETS, 4);
        let faces: Vec<[usize; 3]> = (0..4).map(Tet::facet_vertices).collect();
        assert_eq!(faces, [[1, 2, 3], [2, 3, 0], [3, 0, 1], [0, 1, 2]]);
        // right-hand normals: outward for even j, inward for odd j
        let v = Tet::vertices();
        for (j, f) in faces.iter().enumerate() {
            let (a, b, c) = (v[f[0]], v[f[1]], v[f[2]]);
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            // outward: pointing away from the opposite vertex j
            let w = v[j];
            let to_vertex = [w[0] - a[0], w[1] - a[1], w[2] - a[2]];
            let s = n[0] * to_vertex[0] + n[1] * to_vertex[1] + n[2] * to_vertex[2];
            assert_eq!(s < 0.0, j % 2 == 0, "facet {j}");
        }
        let l = Tet::barycentric([0.1, 0.2, 0.3]);
        assert_eq!(l, [1.0 - 0.1 - 0.2 - 0.3, 0.1, 0.2, 0.3]);
    }

    #[test]
    fn permutation_ranks_are_lexicographic_and_invertible() {
        assert_eq!((factorial(0), factorial(2), factorial(3)), (1, 2, 6));
        assert_eq!(permutation_of_rank::<2>(0), [0, 1]);
        assert_eq!(permutation_of_rank::<2>(1), [1, 0]);
        let all: Vec<[usize; 3]> = (0..6).map(permutation_of_rank::<3>).collect();
        assert_eq!(
            all,
            [
                [0, 1, 2],
                [0, 2, 1],
                [1, 0, 2],
                [1, 2, 0],
                [2, 0, 1],
                [2, 1, 0]
            ]
        );
        for (r, p) in all.iter().enumerate() {
            assert_eq!(permutation_rank(p), r);
        }
        for r in 0..2 {
            assert_eq!(permutation_rank(&permutation_of_rank::<2>(r)), r);
        }
        // D = 4: the 24 ranks give 24 distinct permutations, in lexicographic order
        let all: Vec<[usize; 4]> = (0..24).map(permutation_of_rank::<4>).collect();
        assert!(all.windows(2).all(|w| w[0] < w[1]));
        assert_eq!((all[0], all[23]), ([0, 1, 2, 3], [3, 2, 1, 0]));
        for (r, p) in all.iter().enumerate() {
            assert_eq!(permutation_rank(p), r);
        }
    }
}
