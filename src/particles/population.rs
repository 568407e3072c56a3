//! Particle population control (docs/method.md#particle-population-control): cells with fewer
//! than a minimum number of particles receive new ones at random positions, cells with more
//! than a maximum lose the most redundant ones (the particle nearest to another one of its
//! cell, repeatedly). The caller gives the new particles their properties.
//!
//! Mass stays conserved whatever the particles carry: the density projection conserves the
//! mesh mass cell by cell through its own constraint, and only reads the particles.

use super::seed::uniform_reference_point;
use super::{Particles, Rng};
use crate::mesh::{Mesh, ReferenceCell};

/// Bounds of the particle count per cell (0: no bound).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PopulationBounds {
    /// Cells with fewer particles are filled up to this count.
    pub min_per_cell: usize,
    /// Cells with more particles are thinned down to this count (0: unbounded).
    pub max_per_cell: usize,
}

impl PopulationBounds {
    /// Whether any bound is set.
    pub fn is_active(&self) -> bool {
        self.min_per_cell > 0 || self.max_per_cell > 0
    }
}

/// What [`control_population`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PopulationReport {
    /// Particles added.
    pub added: usize,
    /// Particles removed.
    pub removed: usize,
}

/// Applies `bounds` to `particles` (grouped by cell on entry; sorted by cell on return when
/// anything changed). New particles are placed uniformly at random in their cell (a generator
/// seeded with `seed`, so that a run and its resumed continuation agree bit for bit), and
/// `init(cell, x, p)` sets the properties of new particle `p`.
pub fn control_population<const D: usize, C: ReferenceCell<D>>(
    mesh: &Mesh<D, C>,
    particles: &mut Particles<D>,
    bounds: PopulationBounds,
    seed: u64,
    mut init: impl FnMut(usize, [f64; D], usize, &mut Particles<D>),
) -> PopulationReport {
    let mut report = PopulationReport::default();
    if !bounds.is_active() {
        return report;
    }
    let offsets = particles.offsets().to_vec();
    let order = particles.order().map(<[u32]>::to_vec);
    let members = |c: usize| -> Vec<usize> {
        let r = offsets[c] as usize..offsets[c + 1] as usize;
        match &order {
            Some(o) => o[r].iter().map(|&p| p as usize).collect(),
            None => r.collect(),
        }
    };
    let mut remove = vec![false; particles.len()];
    let mut rng = Rng::new(seed);
    let mut new: Vec<(usize, [f64; D])> = Vec::new();
    for c in 0..mesh.num_cells() {
        let n = (offsets[c + 1] - offsets[c]) as usize;
        if n < bounds.min_per_cell {
            let g = mesh.cell_geometry(c);
            for _ in n..bounds.min_per_cell {
                new.push((c, g.to_physical(uniform_reference_point(&mut rng))));
            }
        } else if bounds.max_per_cell > 0 && n > bounds.max_per_cell {
            let mut kept = members(c);
            while kept.len() > bounds.max_per_cell {
                // the particle with the nearest neighbour in the cell (ties: the later one)
                let mut best = (f64::INFINITY, 0);
                for (i, &p) in kept.iter().enumerate() {
                    let xp = particles.x[p];
                    for (j, &q) in kept.iter().enumerate() {
                        if i == j {
                            continue;
                        }
                        let xq = particles.x[q];
                        let mut d = (xp[0] - xq[0]).powi(2);
                        for a in 1..D {
                            d += (xp[a] - xq[a]).powi(2);
                        }
                        if d < best.0 || (d == best.0 && i > best.1) {
                            best = (d, i);
                        }
                    }
                }
                remove[kept.remove(best.1)] = true;
                report.removed += 1;
            }
        }
    }
    if report.removed > 0 {
        particles.remove(&remove);
    }
    for (c, x) in new {
        particles.push(x, c);
        let p = particles.len() - 1;
        init(c, x, p, particles);
        report.added += 1;
    }
    if report.added + report.removed > 0 {
        particles.sort_by_cell();
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{rectangle, Diagonal};
    use crate::particles::seed;

    #[test]
    fn fills_and_thins_to_the_bounds() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [3, 3],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let mut p = seed::random_per_cell(&mesh, 5, 7);
        let id = p.add_property(1);
        // empty cell 0, crowd cell 1
        let remove: Vec<bool> = p.cell.iter().map(|&c| c == 0).collect();
        p.remove(&remove);
        let g = *mesh.cell_geometry(1);
        for i in 0..20 {
            let t = (i as f64 + 0.5) / 40.0;
            p.push(g.to_physical([t, t]), 1);
        }
        p.sort_by_cell();
        let bounds = PopulationBounds {
            min_per_cell: 4,
            max_per_cell: 8,
        };
        let r = control_population(&mesh, &mut p, bounds, 1, |_, _, q, ps| {
            ps.property_mut(id)[q] = 1.0
        });
        assert_eq!(r.added, 4);
        assert_eq!(r.removed, 25 - 8);
        let (lo, hi) = p.per_cell_range();
        assert!(lo >= 4 && hi <= 8, "{lo} {hi}");
        // new particles are inside their cell and carry the initialised property
        for q in p.in_cell(0) {
            let l = crate::mesh::barycentric(mesh.cell_geometry(0).to_reference(p.x[q]));
            assert!(l.iter().all(|v| *v >= -1e-12));
            assert_eq!(p.property(id)[q], 1.0);
        }
        // inactive bounds change nothing
        let before = p.x.clone();
        let r = control_population(
            &mesh,
            &mut p,
            PopulationBounds::default(),
            1,
            |_, _, _, _| {},
        );
        assert_eq!(r, PopulationReport::default());
        assert_eq!(p.x, before);
    }
}
