//! Boundary conditions and the pressure gauge of the Stokes step (docs/method.md#stokes-boundary-conditions).
//!
//! Conditions are given per facet-tag name ([`BoundaryConditions::with`]); facets of a tag
//! without a condition take the default, if one is set.
//! * No-slip / prescribed velocity: strong Dirichlet conditions on every facet-velocity dof of
//!   the boundary facets (both components), eliminated symmetrically from the condensed system.
//! * Free slip, strong (`FreeSlip`): the normal component of `ū_h` is fixed to 0 at every
//!   facet-velocity node of the wall. On an axis-aligned wall that is one Cartesian component.
//!   On an inclined or curved (faceted) wall the node's two components are rotated to the
//!   normal–tangential frame of the wall (the length-weighted mean normal of the node's
//!   free-slip facets) in the condensed cell systems, the normal one is fixed, and the solution
//!   is rotated back. Where the normals of the node's free-slip facets differ by more than
//!   45° (a corner) both components are fixed, i.e. `ū = 0`.
//! * Free slip, penalty (`FreeSlipPenalty`): the term `(P_fs/h_K)(ū·n)(w̄·n)` of the global
//!   momentum equation; `ū_h·n = O(1/P_fs)`, not zero.
//! * Periodic: the identification of the mesh, inherited by both trace spaces.
//! * Traction-free: natural (nothing to do).
//!
//! Pressure gauge. When no traction-free facet exists, `(u, p, ū, p̄) = (0, c, 0, c)` is an exact
//! (strong normal velocity everywhere) or near (penalty free slip) null vector. Exactly **one**
//! facet-pressure dof is then pinned to 0 (its global-mass row is replaced; the null space is
//! one-dimensional, so that row still holds to round-off), and the pressures are shifted to
//! zero mean afterwards. Pinning every node at a point would discard genuine equations and
//! destroy the normal continuity on the facets through that point (method.md#stokes-boundary-conditions), so it is not done.
//! With a nonzero prescribed velocity the discrete data must carry zero net flux for the pinned
//! row to hold exactly (true for no-slip and periodic walls).

use super::spaces::StokesSpaces;
use super::StokesError;
use crate::fem::LagrangeCell;
use crate::linalg::Constraints;
use crate::mesh::{Mesh, ReferenceCell, Side};
use std::collections::HashMap;
use std::sync::Arc;

/// Condition on the facets of one tag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WallCondition {
    /// `ū = 0` strongly.
    NoSlip,
    /// `ū = g(x)` strongly, `g` from [`BoundaryConditions::velocity`].
    Velocity,
    /// `ū·n = 0` strongly (any wall orientation), tangential traction free.
    FreeSlip,
    /// Penalty `(P_fs/h_K)(ū·n)(w̄·n)` (reference lock exchange / dam break).
    FreeSlipPenalty,
    /// `(2μ ε(u) − p I) n = 0`, natural.
    TractionFree,
    /// The tag's facets are periodic (the mesh must identify every one of them).
    Periodic,
}

/// How the constant-pressure mode is fixed (docs/method.md#stokes-boundary-conditions).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PressureGauge {
    /// Pin one facet-pressure dof (and report zero-mean pressures) iff no facet is traction
    /// free, i.e. iff `(0, c, 0, c)` is an exact or near null vector.
    #[default]
    Auto,
    /// Always pin one facet-pressure dof and shift to zero mean.
    PinOne,
    /// Never pin (the pressure level is set by a traction-free boundary).
    Free,
}

/// Prescribed velocity `g(x)` on `Velocity` boundaries (dimension `D`).
pub type VelocityFunction<const D: usize = 2> = Arc<dyn Fn([f64; D]) -> [f64; D] + Send + Sync>;

/// Boundary conditions by facet-tag name, with an optional default for the other boundary
/// facets.
#[derive(Clone)]
pub struct BoundaryConditions<const D: usize = 2> {
    /// `(tag name, condition)` pairs; a later pair for the same name replaces an earlier one.
    pub by_name: Vec<(String, WallCondition)>,
    /// Condition of boundary facets whose tag has no pair (and of untagged facets); `None`:
    /// such facets are an error.
    pub default: Option<WallCondition>,
    /// Velocity on `Velocity` boundaries.
    pub velocity: Option<VelocityFunction<D>>,
    /// Pressure gauge.
    pub pressure_gauge: PressureGauge,
}

impl<const D: usize> std::fmt::Debug for BoundaryConditions<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundaryConditions")
            .field("by_name", &self.by_name)
            .field("default", &self.default)
            .field("velocity", &self.velocity.as_ref().map(|_| "fn"))
            .field("pressure_gauge", &self.pressure_gauge)
            .finish()
    }
}

impl<const D: usize> BoundaryConditions<D> {
    /// No-slip on every boundary facet (the default), automatic gauge.
    pub fn no_slip() -> Self {
        BoundaryConditions {
            by_name: Vec::new(),
            default: Some(WallCondition::NoSlip),
            velocity: None,
            pressure_gauge: PressureGauge::Auto,
        }
    }
    /// No default: every boundary facet needs a condition by name.
    pub fn none() -> Self {
        BoundaryConditions {
            default: None,
            ..BoundaryConditions::no_slip()
        }
    }
    /// Sets the condition of the facets tagged `name`.
    pub fn with(mut self, name: &str, condition: WallCondition) -> Self {
        self.by_name.retain(|(n, _)| n != name);
        self.by_name.push((name.to_string(), condition));
        self
    }
    /// Sets the condition of a side of a structured mesh (its tag `left`, `right`, …).
    pub fn with_side(self, side: Side, condition: WallCondition) -> Self {
        self.with(side.name(), condition)
    }
    /// Sets the prescribed velocity function.
    pub fn with_velocity(mut self, g: VelocityFunction<D>) -> Self {
        self.velocity = Some(g);
        self
    }
    /// The condition given for `name`, else the default.
    pub fn condition(&self, name: &str) -> Option<WallCondition> {
        self.by_name
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, c)| *c)
            .or(self.default)
    }
}

/// A facet-velocity node whose two components are solved in the wall's normal–tangential
/// frame: condensed dofs `(normal, tangential)` = `(velocity_dof(d, 0), velocity_dof(d, 1))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotatedNode {
    /// Condensed dof of the x component (the normal one after rotation).
    pub x_dof: u32,
    /// Condensed dof of the y component (the tangential one after rotation).
    pub y_dof: u32,
    /// Unit wall normal `n`; the tangent is `(−n_y, n_x)`.
    pub normal: [f64; 2],
}

/// Boundary data resolved on one mesh and space: constrained condensed dofs, penalty
/// free-slip facets, rotated free-slip nodes and the pinned pressure dof.
#[derive(Clone, Debug)]
pub struct BoundaryData<const D: usize = 2> {
    /// Constrained condensed dofs (velocity components and the pinned pressure dof).
    pub constraints: Constraints,
    /// Per mesh facet: whether it carries the free-slip penalty.
    pub free_slip_facets: Vec<bool>,
    /// The pinned facet-pressure dof (condensed index), if any.
    pub pinned_pressure: Option<usize>,
    /// Free-slip nodes on walls that are not axis-aligned (2D only).
    pub rotated: Vec<RotatedNode>,
    /// Per cell touching a rotated node: `(local x slot, local y slot, normal)` in the cell's
    /// condensed dof order.
    cell_rotations: HashMap<u32, Vec<(u16, u16, [f64; 2])>>,
    /// `(facet-velocity dof, node position)` of every `Velocity` dof, for re-evaluating `g`.
    prescribed: Vec<(usize, [f64; D])>,
}

/// Largest angle between the free-slip facet normals at one node that is still one wall
/// (a faceted curve); larger angles make a corner, where `ū = 0`.
const CORNER_COS: f64 = std::f64::consts::FRAC_1_SQRT_2;

impl<const D: usize> BoundaryData<D> {
    /// Resolves `bcs` on `mesh` for `spaces`.
    ///
    /// # Errors
    /// A name that matches no facet tag (or only interior facets), `Periodic` on a tag whose
    /// facets are not all periodic (or another condition on a fully periodic tag), boundary
    /// facets without a condition, a `Velocity` boundary without a velocity function, or (3D)
    /// strong free slip on a wall that is not normal to an axis.
    pub fn new<C: LagrangeCell<D>>(
        mesh: &Mesh<D, C>,
        spaces: &StokesSpaces<D, C>,
        bcs: &BoundaryConditions<D>,
    ) -> Result<Self, StokesError> {
        let ntags = mesh.facet_tags.len();
        // per tag: boundary facets that are exterior / periodic
        let mut exterior = vec![0usize; ntags];
        let mut periodic = vec![0usize; ntags];
        for (f, facet) in mesh.facets.iter().enumerate() {
            if let Some(t) = facet.tag {
                if mesh.is_exterior(f) {
                    exterior[t as usize] += 1;
                } else if facet.partner.is_some() {
                    periodic[t as usize] += 1;
                }
            }
        }
        let mut explicit: Vec<Option<WallCondition>> = vec![None; ntags];
        for (name, cond) in &bcs.by_name {
            let Some(t) = mesh.facet_tag_index(name) else {
                return Err(StokesError::UnknownBoundary {
                    name: name.clone(),
                    known: known_boundaries(mesh),
                });
            };
            let mismatch = |reason: &str| StokesError::BoundaryMismatch {
                boundary: name.clone(),
                reason: reason.to_string(),
            };
            match (*cond, exterior[t], periodic[t]) {
                (_, 0, 0) => return Err(mismatch("its facets are all inside the domain")),
                (WallCondition::Periodic, e, _) if e > 0 => {
                    return Err(mismatch("the mesh is not periodic there"))
                }
                (c, 0, _) if c != WallCondition::Periodic => {
                    return Err(mismatch("the mesh is periodic there"))
                }
                _ => {}
            }
            if *cond == WallCondition::Velocity && bcs.velocity.is_none() {
                return Err(StokesError::MissingBoundaryVelocity {
                    boundary: name.clone(),
                });
            }
            explicit[t] = Some(*cond);
        }
        if bcs.default == Some(WallCondition::Velocity) && bcs.velocity.is_none() {
            return Err(StokesError::MissingBoundaryVelocity {
                boundary: "(default)".into(),
            });
        }
        let condition_of = |f: usize| -> Option<WallCondition> {
            match mesh.facets[f].tag {
                Some(t) => explicit[t as usize].or(bcs.default),
                None => bcs.default,
            }
        };
        let mut missing: Vec<String> = Vec::new();
        for f in 0..mesh.facets.len() {
            if mesh.is_exterior(f) && condition_of(f).is_none() {
                let name = mesh
                    .facet_tag(f)
                    .map(|t| format!("`{}`", t.name))
                    .unwrap_or_else(|| "untagged facets".to_string());
                if !missing.contains(&name) {
                    missing.push(name);
                }
            }
        }
        if !missing.is_empty() {
            return Err(StokesError::MissingCondition {
                boundaries: missing.join(", "),
            });
        }
        let trace = &spaces.facet_velocity;
        let nd = trace.num_dofs;
        // per scalar trace dof: full condition (value), and the free-slip facet normals
        let mut full: Vec<Option<(bool, [f64; D])>> = vec![None; nd];
        let mut slip: HashMap<usize, SlipNormals<D>> = HashMap::new();
        let mut free_slip_facets = vec![false; mesh.facets.len()];
        let mut natural = false;
        for f in 0..mesh.facets.len() {
            if !mesh.is_exterior(f) {
                continue;
            }
            let cond = condition_of(f).expect("checked above");
            let facet = &mesh.facets[f];
            let (c, j) = (facet.cells[0] as usize, facet.local[0] as usize);
            let fg = mesh.facet_geometry(c)[j];
            for (r, &d) in trace.facet_dofs(f).iter().enumerate() {
                let x = trace.facet_node_position(mesh, f, r);
                let d = d as usize;
                match cond {
                    WallCondition::NoSlip => full[d] = Some((false, x)),
                    WallCondition::Velocity => full[d] = Some((true, x)),
                    WallCondition::FreeSlip => slip.entry(d).or_default().add(fg.normal, fg.length),
                    WallCondition::FreeSlipPenalty => free_slip_facets[f] = true,
                    WallCondition::TractionFree => natural = true,
                    WallCondition::Periodic => {
                        unreachable!("periodic facets are not exterior")
                    }
                }
            }
        }
        let mut constraints = Constraints::none(spaces.num_condensed_dofs());
        let mut prescribed = Vec::new();
        let mut rotated = Vec::new();
        let mut slip_dofs: Vec<(&usize, &SlipNormals<D>)> = slip.iter().collect();
        slip_dofs.sort_unstable_by_key(|(d, _)| **d);
        for d in 0..nd {
            if let Some((is_velocity, x)) = full[d] {
                let g = match (is_velocity, &bcs.velocity) {
                    (true, Some(g)) => g(x),
                    _ => [0.0; D],
                };
                if is_velocity {
                    prescribed.push((d, x));
                }
                for (comp, value) in g.iter().enumerate() {
                    constraints.fix(spaces.velocity_dof(d, comp), *value);
                }
            }
        }
        for (&d, normals) in slip_dofs {
            if full[d].is_some() {
                continue;
            }
            match normals.resolve() {
                SlipFrame::Corner => {
                    for comp in 0..D {
                        constraints.fix(spaces.velocity_dof(d, comp), 0.0);
                    }
                }
                SlipFrame::Axis(axis) => constraints.fix(spaces.velocity_dof(d, axis), 0.0),
                SlipFrame::Rotated(normal) if D == 2 => {
                    constraints.fix(spaces.velocity_dof(d, 0), 0.0);
                    rotated.push(RotatedNode {
                        x_dof: spaces.velocity_dof(d, 0) as u32,
                        y_dof: spaces.velocity_dof(d, 1) as u32,
                        normal: [normal[0], normal[1]],
                    });
                }
                SlipFrame::Rotated(_) => {
                    return Err(StokesError::BoundaryMismatch {
                        boundary: "(a free-slip wall)".into(),
                        reason: "strong free slip on a wall that is not normal to an axis is \
                                 implemented in 2D only; use free_slip_penalty"
                            .into(),
                    })
                }
            }
        }
        let mut cell_rotations = HashMap::new();
        if !rotated.is_empty() {
            let by_x: HashMap<u32, usize> = rotated
                .iter()
                .enumerate()
                .map(|(i, r)| (r.x_dof, i))
                .collect();
            let nf = spaces.condensed_local_dim();
            let dofs = spaces.condensed_cell_dofs(mesh);
            for (c, cd) in dofs.chunks_exact(nf).enumerate() {
                let mut list = Vec::new();
                // a node's components are adjacent, x then y (StokesSpaces::condensed_cell_dofs);
                // a vertex node appears once per facet of the cell through it
                for (ix, d) in cd.iter().enumerate() {
                    if let Some(&i) = by_x.get(d) {
                        let r = rotated[i];
                        debug_assert_eq!(cd[ix + 1], r.y_dof);
                        list.push((ix as u16, (ix + 1) as u16, r.normal));
                    }
                }
                if !list.is_empty() {
                    cell_rotations.insert(c as u32, list);
                }
            }
        }
        let pin = match bcs.pressure_gauge {
            PressureGauge::Auto => !natural,
            PressureGauge::PinOne => true,
            PressureGauge::Free => false,
        };
        let pinned_pressure = pin.then(|| spaces.pressure_dof(0));
        if let Some(p) = pinned_pressure {
            constraints.fix(p, 0.0);
        }
        Ok(BoundaryData {
            constraints,
            free_slip_facets,
            pinned_pressure,
            rotated,
            cell_rotations,
            prescribed,
        })
    }

    /// Re-evaluates the prescribed velocity `g` at the `Velocity` dofs (time-dependent data).
    pub fn set_velocity<C: LagrangeCell<D>>(
        &mut self,
        spaces: &StokesSpaces<D, C>,
        g: &dyn Fn([f64; D]) -> [f64; D],
    ) {
        for &(d, x) in &self.prescribed {
            let v = g(x);
            for (comp, value) in v.iter().enumerate() {
                self.constraints.value[spaces.velocity_dof(d, comp)] = *value;
            }
        }
    }

    /// Turns the condensed matrix `s` (`nf × nf`, row-major) of cell `c` to the wall frames of
    /// its rotated nodes: `Qᵀ S Q`.
    pub fn rotate_cell_matrix(&self, c: usize, nf: usize, s: &mut [f64]) {
        let Some(list) = self.cell_rotations.get(&(c as u32)) else {
            return;
        };
        for &(ix, iy, n) in list {
            let (ix, iy) = (ix as usize, iy as usize);
            for r in 0..nf {
                let (a, b) = (s[r * nf + ix], s[r * nf + iy]);
                s[r * nf + ix] = n[0] * a + n[1] * b;
                s[r * nf + iy] = -n[1] * a + n[0] * b;
            }
            for col in 0..nf {
                let (a, b) = (s[ix * nf + col], s[iy * nf + col]);
                s[ix * nf + col] = n[0] * a + n[1] * b;
                s[iy * nf + col] = -n[1] * a + n[0] * b;
            }
        }
    }

    /// Turns the condensed load `r` of cell `c` to the wall frames of its rotated nodes: `Qᵀ r`.
    pub fn rotate_cell_load(&self, c: usize, r: &mut [f64]) {
        let Some(list) = self.cell_rotations.get(&(c as u32)) else {
            return;
        };
        for &(ix, iy, n) in list {
            let (ix, iy) = (ix as usize, iy as usize);
            let (a, b) = (r[ix], r[iy]);
            r[ix] = n[0] * a + n[1] * b;
            r[iy] = -n[1] * a + n[0] * b;
        }
    }

    /// Turns the rotated nodes of a condensed solution back to Cartesian components: `Q x`.
    pub fn rotate_back(&self, x: &mut [f64]) {
        for r in &self.rotated {
            let (a, b) = (x[r.x_dof as usize], x[r.y_dof as usize]);
            let n = r.normal;
            x[r.x_dof as usize] = n[0] * a - n[1] * b;
            x[r.y_dof as usize] = n[1] * a + n[0] * b;
        }
    }
}

/// The tag names of `mesh`'s boundary facets, for messages.
fn known_boundaries<const D: usize, C: ReferenceCell<D>>(mesh: &Mesh<D, C>) -> String {
    let mut names: Vec<&str> = Vec::new();
    for (f, facet) in mesh.facets.iter().enumerate() {
        if let Some(t) = facet.tag {
            let name = mesh.facet_tags[t as usize].name.as_str();
            if mesh.is_exterior(f) && !names.contains(&name) {
                names.push(name);
            }
        }
    }
    if names.is_empty() {
        "none".into()
    } else {
        names
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The free-slip facet normals met at one facet-velocity node.
struct SlipNormals<const D: usize> {
    sum: [f64; D],
    first: Option<[f64; D]>,
    min_cos: f64,
    count: usize,
}

impl<const D: usize> Default for SlipNormals<D> {
    fn default() -> Self {
        SlipNormals {
            sum: [0.0; D],
            first: None,
            min_cos: 0.0,
            count: 0,
        }
    }
}

enum SlipFrame<const D: usize> {
    /// Fix every component (a corner).
    Corner,
    /// Fix this Cartesian component (a wall normal to an axis).
    Axis(usize),
    /// Fix the normal component in this wall frame.
    Rotated([f64; D]),
}

impl<const D: usize> SlipNormals<D> {
    fn add(&mut self, n: [f64; D], length: f64) {
        if self.count == 0 {
            self.min_cos = 1.0;
        }
        match self.first {
            None => self.first = Some(n),
            Some(m) => {
                let mut cos = n[0] * m[0];
                for a in 1..D {
                    cos += n[a] * m[a];
                }
                self.min_cos = self.min_cos.min(cos)
            }
        }
        self.sum = std::array::from_fn(|a| self.sum[a] + length * n[a]);
        self.count += 1;
    }

    fn resolve(&self) -> SlipFrame<D> {
        if self.min_cos < CORNER_COS {
            return SlipFrame::Corner;
        }
        let len = if D == 2 {
            self.sum[0].hypot(self.sum[1])
        } else {
            self.sum.iter().map(|v| v * v).sum::<f64>().sqrt()
        };
        let n: [f64; D] = std::array::from_fn(|a| self.sum[a] / len);
        // a wall normal to axis a: every other component vanishes
        for a in 0..D {
            if (0..D).all(|b| b == a || n[b].abs() <= 1e-12) {
                return SlipFrame::Axis(a);
            }
        }
        SlipFrame::Rotated(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::TraceKind;
    use crate::mesh::{rectangle, Diagonal};

    #[test]
    fn counts_of_constrained_dofs() {
        let mesh = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [3, 3],
            Diagonal::Right,
            [false; 2],
        )
        .unwrap();
        let spaces = StokesSpaces::new(&mesh, 2, TraceKind::Continuous).unwrap();
        // no slip: 12 boundary vertices + 12 edge midpoints, 2 components; one pressure pin
        let bd = BoundaryData::new(&mesh, &spaces, &BoundaryConditions::no_slip()).unwrap();
        assert_eq!(bd.constraints.count(), 2 * 24 + 1);
        assert_eq!(bd.pinned_pressure, Some(spaces.pressure_dof(0)));
        // free slip everywhere: one component per boundary node, both at the 4 corners
        let fs = BoundaryConditions {
            default: Some(WallCondition::FreeSlip),
            ..BoundaryConditions::no_slip()
        };
        let bd = BoundaryData::new(&mesh, &spaces, &fs).unwrap();
        assert_eq!(bd.constraints.count(), 24 + 4 + 1);
        // a traction-free top: no pin
        let tf = BoundaryConditions::no_slip().with_side(Side::Top, WallCondition::TractionFree);
        let bd = BoundaryData::new(&mesh, &spaces, &tf).unwrap();
        assert_eq!(bd.pinned_pressure, None);
        // periodic mismatch is an error
        let per = rectangle(
            [[0.0, 0.0], [1.0, 1.0]],
            [3, 3],
            Diagonal::Right,
            [true, false],
        )
        .unwrap();
        let sp = StokesSpaces::new(&per, 1, TraceKind::Continuous).unwrap();
        // the default applies to the exterior facets only; an explicit condition on a periodic
        // side is a mismatch, and so is a name that is no tag
        assert!(BoundaryData::new(&per, &sp, &BoundaryConditions::no_slip()).is_ok());
        let explicit = BoundaryConditions::no_slip().with_side(Side::Left, WallCondition::NoSlip);
        assert!(matches!(
            BoundaryData::new(&per, &sp, &explicit),
            Err(StokesError::BoundaryMismatch { .. })
        ));
        let unknown = BoundaryConditions::no_slip().with("wall", WallCondition::NoSlip);
        assert!(matches!(
            BoundaryData::new(&per, &sp, &unknown),
            Err(StokesError::UnknownBoundary { .. })
        ));
        let missing = BoundaryConditions::none().with_side(Side::Top, WallCondition::NoSlip);
        assert!(matches!(
            BoundaryData::new(&per, &sp, &missing),
            Err(StokesError::MissingCondition { .. })
        ));
        let ok = BoundaryConditions::no_slip()
            .with_side(Side::Left, WallCondition::Periodic)
            .with_side(Side::Right, WallCondition::Periodic);
        assert!(BoundaryData::new(&per, &sp, &ok).is_ok());
        let missing = BoundaryConditions::no_slip().with_side(Side::Left, WallCondition::Velocity);
        assert!(matches!(
            BoundaryData::new(&mesh, &spaces, &missing),
            Err(StokesError::MissingBoundaryVelocity { boundary }) if boundary == "left"
        ));
    }
}
