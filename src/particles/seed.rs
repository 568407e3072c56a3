//! Particle seeding: the cell-centred regular lattice and uniform random points per cell
//! (docs/method.md#seeding), in any dimension.

use super::locate::CellLocator;
use super::rng::Rng;
use super::store::Particles;
use crate::mesh::{Mesh, ReferenceCell};

/// Cell-centred lattice `x_i = a + (i + ½)(b − a)/N` with `counts = [N_x, N_y, …]` points per
/// direction over the mesh's bounding box. Points on facets go to the first cell the locator
/// finds (a consistent choice). Returns particles sorted by cell.
pub fn regular_lattice<const D: usize, C: ReferenceCell<D>>(
    mesh: &Mesh<D, C>,
    locator: &CellLocator<D>,
    counts: [usize; D],
) -> Particles<D> {
    let [lo, hi] = mesh.domain;
    let mut p = Particles::new(mesh.num_cells());
    if counts.contains(&0) {
        return p;
    }
    // lattice indices with axis 0 fastest (in 2D: rows of x for each y)
    let mut i = [0usize; D];
    loop {
        let x: [f64; D] = std::array::from_fn(|a| {
            lo[a] + (i[a] as f64 + 0.5) * (hi[a] - lo[a]) / counts[a] as f64
        });
        if let Some(c) = locator.find(mesh, x) {
            p.push(x, c);
        }
        let mut a = 0;
        while a < D && i[a] + 1 == counts[a] {
            i[a] = 0;
            a += 1;
        }
        if a == D {
            break;
        }
        i[a] += 1;
    }
    p.sort_by_cell();
    p
}

/// A uniformly distributed point of the reference simplex `{ξ ≥ 0, Σ ξ ≤ 1}` from `D` draws
/// of `rng`: in 2D by folding the unit square across its diagonal, otherwise as the spacings
/// of the sorted draws (docs/method.md#seeding).
pub fn uniform_reference_point<const D: usize>(rng: &mut Rng) -> [f64; D] {
    let mut r: [f64; D] = std::array::from_fn(|_| rng.uniform());
    if D == 2 {
        if r[0] + r[1] > 1.0 {
            r[0] = 1.0 - r[0];
            r[1] = 1.0 - r[1];
        }
        return r;
    }
    r.sort_by(f64::total_cmp);
    let mut xi = r;
    for a in 1..D {
        xi[a] = r[a] - r[a - 1];
    }
    xi
}

/// `per_cell` uniformly distributed random points in every cell
/// ([`uniform_reference_point`]), from a seeded generator. Returns particles sorted by cell.
pub fn random_per_cell<const D: usize, C: ReferenceCell<D>>(
    mesh: &Mesh<D, C>,
    per_cell: usize,
    seed: u64,
) -> Particles<D> {
    let mut rng = Rng::new(seed);
    let mut p = Particles::new(mesh.num_cells());
    for c in 0..mesh.num_cells() {
        let g = mesh.cell_geometry(c);
        for _ in 0..per_cell {
            p.push(g.to_physical(uniform_reference_point(&mut rng)), c);
        }
    }
    p.sort_by_cell();
    p
}
