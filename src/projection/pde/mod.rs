//! PDE-constrained particle → mesh projection (docs/method.md#pde-constrained-projection, method.md#momentum-projection).
//!
//! Per cell `K` the optimality system has local unknowns `(ψ_K, λ_K)` (`ψ ∈ DG P_k`, `λ ∈ P_0`)
//! and facet unknowns `ψ̄ ∈ DGT P_k`:
//!
//! ```text
//! [ N+N_p  G  L ] [ψ]   [Q_p]      N = β∮φφ + ζ∫∇φ·∇φ,  G = ∫ w φ / Δt,  L = −β∮φ φ̄
//! [ Gᵀ     0  H ] [λ] = [ R ]      H = ∮ (a·n) w̄ φ̄,     B = β∮φ̄ φ̄,       R = ∫ψ*/Δt
//! [ Lᵀ     Hᵀ B ] [ψ̄]   [ 0 ]
//! ```
//!
//! (`w = 1, w̄ = 1` for density; `w = ρ^{n+1}`, `w̄ = ρ̄^{n+1}` for momentum, method.md#momentum-projection.) The local
//! block `K_K = [[N+N_p, G],[Gᵀ, 0]]` is eliminated (method.md#static-condensation): the condensed facet matrix
//! `Σ_K B_K − C_Kᵀ K_K⁻¹ C_K` (`C_K = [L_K; H_K]`) is SPD and factorised by sparse Cholesky
//! whose symbolic analysis is reused; back-substitution solves the local block, whose second
//! row is the cell's conservation law, so conservation (eq. 14) holds to round-off for any
//! facet vector (method.md#conservation). Vector data (`dim = D`) share one matrix and one factorisation.
//!
//! Generic over the dimension `D` and the cell `C` (defaults: triangles), like the Stokes
//! kernels: [`PdeProjection::new`] builds it on triangles, [`PdeProjection::new_tetrahedron`]
//! on tetrahedra; everything after the constructor is the same code.
//!
//! Files: `kernel.rs` (the per-cell kernels, pure functions like the Stokes kernels of
//! `stokes::element`: the particle-independent blocks, and the local system of one cell with
//! its static condensation), `assemble.rs` (the loops over cells: fixed terms, facet flux,
//! kernel, and the global scatter), `solve.rs` (global factorisation and solve, back
//! substitution), `conservation.rs` (cell integrals with the constraint row's arithmetic, the
//! eq. (14) check, compensated sums).

mod assemble;
mod conservation;
mod kernel;
mod solve;

pub use conservation::{cell_integrals, compensated_sum};

use crate::fem::{
    CellBasis, CellTables, DgField, FacetRule, FacetTables, LagrangeCell, LagrangeInterval,
    LagrangeTetrahedron, LagrangeTriangle, TraceSpace,
};
use crate::linalg::{
    Backend, Constraints, Factorization, GatherPlan, LinearSolver, ReusePolicy, ScatterPlan,
    SolveInfo,
};
use crate::mesh::{Mesh, Tetrahedron, Triangle};
use crate::projection::{ParticleView, ProjectionError};
use assemble::FixedTerms;
use rayon::prelude::*;

/// Parameters of the projection (docs/method.md#pde-constrained-projection).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PdeProjectionParams {
    /// Facet penalty `β` (reference 1e-6).
    pub beta: f64,
    /// `H¹`-seminorm smoothing `ζ` (0 for smooth data, ~20 for density jumps).
    pub zeta: f64,
    /// Fill-reducing ordering of the global facet system.
    #[serde(default)]
    pub ordering: crate::linalg::Ordering,
    /// Back-end of the global facet solve (faer unless a case chooses PETSc).
    #[serde(skip)]
    pub backend: Backend,
}

/// The Lagrange basis of the cell `C` (`LagrangeTriangle`, `LagrangeTetrahedron`).
pub(crate) type Basis<const D: usize, C> = <C as LagrangeCell<D>>::Basis;

/// The advective field `a` (`D` components) whose normal component `a·n` is the facet flux.
pub enum Advection<'a, const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// A constant vector.
    Constant([f64; D]),
    /// A `[DG P_m]^D` cell field (e.g. the Stokes cell velocity; normal-continuous if `H(div)`).
    Cell {
        /// Basis of the field.
        basis: &'a Basis<D, C>,
        /// The field (`D` components).
        field: &'a DgField,
    },
    /// A vector trace field (e.g. the Stokes facet velocity `ū_h`), `values[dof * D + comp]`.
    Trace {
        /// Its (scalar, discontinuous or continuous) trace space.
        space: &'a TraceSpace,
        /// Values, `D` per dof.
        values: &'a [f64],
    },
}

// by hand: a derive would ask `C: Clone` (and `C::Basis: Clone`) of the type parameters
impl<const D: usize, C: LagrangeCell<D>> Clone for Advection<'_, D, C> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<const D: usize, C: LagrangeCell<D>> Copy for Advection<'_, D, C> {}

/// Inputs of one projection solve.
pub struct PdeProjectionInput<'a, const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// Particles at their new positions, grouped by cell, and the projected property.
    pub particles: ParticleView<'a, D>,
    /// Time step `Δt`.
    pub dt: f64,
    /// `∫_K ψ*` per cell and component (`num_cells × dim`): the old state of the conservation law.
    pub old_integrals: &'a [f64],
    /// Advective field.
    pub advection: Advection<'a, D, C>,
    /// Weight `w` of the state equation's cell term (`ρ^{n+1}` for momentum), `None` = 1.
    pub cell_weight: Option<(&'a Basis<D, C>, &'a DgField)>,
    /// Weight `w̄` of the facet flux on this projection's trace space (`ρ̄^{n+1}`), `None` = 1.
    pub facet_weight: Option<&'a [f64]>,
    /// Dirichlet values of `ψ̄` (scalar projections only).
    pub dirichlet: Option<&'a Constraints>,
}

/// Wall-clock seconds of the phases of one projection.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ProjectionTimings {
    /// Local blocks and condensation.
    pub assemble: f64,
    /// Numeric factorisation.
    pub factor: f64,
    /// Triangular solves.
    pub solve: f64,
    /// Back-substitution and diagnostics.
    pub back_substitute: f64,
}

/// Result of one projection (`dim ≤ D` components).
#[derive(Clone, Debug)]
pub struct PdeProjectionOutput<const D: usize = 2> {
    /// `ψ_h` in `[DG P_k]^dim`.
    pub field: DgField,
    /// `ψ̄_h`, component-major: `facet_values[comp * num_dofs + dof]`.
    pub facet_values: Vec<f64>,
    /// Multiplier `λ_K` per cell and component (`num_cells × dim`).
    pub multiplier: Vec<f64>,
    /// Local conservation residual, seed eq. (14) (summed over components in quadrature).
    pub local_residual: f64,
    /// `Σ_{F ⊂ ∂Ω} ∫_F (a·n) w̄ ψ̄` per component (non-periodic boundary flux).
    pub boundary_flux: [f64; D],
    /// `∫_Ω w ψ_h` per component.
    pub weighted_integral: [f64; D],
    /// Cells holding fewer than `dim P_k` (but at least one) particles: still conservative,
    /// but less accurate there; `(count, first such cell)`.
    pub sparse_cells: (usize, Option<usize>),
    /// Phase timings.
    pub timings: ProjectionTimings,
}

/// A reusable PDE-constrained projection for one mesh (dimension `D`, cells `C`) and degree:
/// tables, trace space, scatter plan and the symbolic Cholesky analysis are built once.
pub struct PdeProjection<const D: usize = 2, C: LagrangeCell<D> = Triangle> {
    /// Parameters.
    pub params: PdeProjectionParams,
    /// Cell basis `P_k`.
    pub basis: Basis<D, C>,
    /// The facet space `DGT P_k`.
    pub trace: TraceSpace,
    cell_tables: CellTables<D>,
    facet_tables: FacetTables<D>,
    /// The facet Lagrange basis of a given degree at the facet rule's points, in the facet's
    /// canonical vertex order (`[q * m + r]`): how [`Advection::Trace`] is evaluated.
    facet_basis: fn(usize, &FacetRule<D>) -> Vec<f64>,
    /// `(degree, facet_basis(degree, rule))` of the last [`Advection::Trace`] field.
    trace_phi: Option<(usize, Vec<f64>)>,
    plan: ScatterPlan,
    /// The unconstrained matrix assembly as a parallel gather.
    gather: GatherPlan,
    solver: LinearSolver,
    /// Flux `(a·n) w̄` at facet points: `[(c * C::NUM_FACETS + j) * nq + q]`.
    flux: Vec<f64>,
    condensed: Vec<f64>,
    condensed_rhs: Vec<f64>,
    back_y: Vec<f64>,
    back_z: Vec<f64>,
    /// `∫_K φ_i` per cell (`num_cells × n`): the unweighted constraint weights, also used for
    /// every cell integral of a field in this space, so that the old state `R`, the constraint
    /// row `G` and the reported mass are computed by the same arithmetic.
    unit_weights: Vec<f64>,
    /// The particle- and step-independent parts of every local system.
    fixed: FixedTerms,
    last_timings: ProjectionTimings,
    /// Values of the condensed matrix (kept between calls: no page faults per step).
    values: Vec<f64>,
    reuse: Option<ReusePolicy>,
    last_solve: SolveInfo,
}

impl PdeProjection {
    /// Builds the projection for `DG P_k` on the triangle mesh `mesh`.
    ///
    /// # Errors
    /// A failed symbolic analysis of the condensed matrix.
    pub fn new(
        mesh: &Mesh,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<Self, ProjectionError> {
        let basis = LagrangeTriangle::new(k);
        let facet_tables = FacetTables::new(&basis, LagrangeInterval { degree: k }, 3 * k + 1);
        let trace = TraceSpace::discontinuous(mesh, k);
        Self::from_parts(mesh, basis, facet_tables, trace, interval_basis, params)
    }
}

impl PdeProjection<3, Tetrahedron> {
    /// Builds the projection for `DG P_k` on the tetrahedral mesh `mesh` (facet basis: `P_k`
    /// on the triangle facets, in their canonical vertex order).
    ///
    /// # Errors
    /// A failed symbolic analysis of the condensed matrix.
    pub fn new_tetrahedron(
        mesh: &Mesh<3, Tetrahedron>,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<Self, ProjectionError> {
        let basis = LagrangeTetrahedron::new(k);
        let facet_tables =
            FacetTables::<3>::new_tetrahedron(&basis, &LagrangeTriangle::new(k), 3 * k + 1);
        let trace = TraceSpace::discontinuous(mesh, k);
        Self::from_parts(mesh, basis, facet_tables, trace, triangle_basis, params)
    }
}

/// [`LagrangeInterval`] of `degree` at the points of `rule` (`[q * m + r]`).
fn interval_basis(degree: usize, rule: &FacetRule<2>) -> Vec<f64> {
    let basis = LagrangeInterval { degree };
    let m = basis.dim();
    let mut out = vec![0.0; rule.num_points() * m];
    for (q, phi) in out.chunks_exact_mut(m).enumerate() {
        basis.eval_into(rule.point(q), phi);
    }
    out
}

/// [`LagrangeTriangle`] of `degree` at the points `(s, t)` of `rule` (`[q * m + r]`).
fn triangle_basis(degree: usize, rule: &FacetRule<3>) -> Vec<f64> {
    let basis = LagrangeTriangle::new(degree);
    let m = basis.dim();
    let mut out = vec![0.0; rule.num_points() * m];
    for (q, phi) in out.chunks_exact_mut(m).enumerate() {
        basis.eval_into(rule.point(q), phi);
    }
    out
}

/// A reference cell the PDE-constrained projection runs on: how to build it
/// ([`PdeProjection::new`] on triangles, [`PdeProjection::new_tetrahedron`]), so that code
/// generic over the cell can ask for one ([`PdeProjection::on`]).
pub trait ProjectionCell<const D: usize>: LagrangeCell<D> {
    /// The projection for `DG P_k` on `mesh`.
    ///
    /// # Errors
    /// A failed symbolic analysis of the condensed matrix.
    fn pde_projection(
        mesh: &Mesh<D, Self>,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<PdeProjection<D, Self>, ProjectionError>;
}

impl ProjectionCell<2> for crate::mesh::Triangle {
    fn pde_projection(
        mesh: &Mesh,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<PdeProjection, ProjectionError> {
        PdeProjection::new(mesh, k, params)
    }
}

impl ProjectionCell<3> for Tetrahedron {
    fn pde_projection(
        mesh: &Mesh<3, Tetrahedron>,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<PdeProjection<3, Tetrahedron>, ProjectionError> {
        PdeProjection::new_tetrahedron(mesh, k, params)
    }
}

impl<const D: usize, C: ProjectionCell<D>> PdeProjection<D, C> {
    /// The projection for `DG P_k` on a mesh of any supported cell ([`ProjectionCell`]).
    ///
    /// # Errors
    /// A failed symbolic analysis of the condensed matrix.
    pub fn on(
        mesh: &Mesh<D, C>,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<Self, ProjectionError> {
        C::pde_projection(mesh, k, params)
    }
}

impl<const D: usize, C: LagrangeCell<D>> PdeProjection<D, C> {
    /// The projection from its cell basis, facet tables (degree `3k + 1`, facet basis `P_k`),
    /// trace space `DGT P_k` and facet-basis evaluation: the cell tables (degree `3k`), the
    /// scatter plan, the symbolic analysis and `∫_K φ_i`.
    fn from_parts(
        mesh: &Mesh<D, C>,
        basis: Basis<D, C>,
        facet_tables: FacetTables<D>,
        trace: TraceSpace,
        facet_basis: fn(usize, &FacetRule<D>) -> Vec<f64>,
        params: PdeProjectionParams,
    ) -> Result<Self, ProjectionError> {
        let k = basis.degree();
        let cell_tables = CellTables::new(&basis, 3 * k);
        let nfd = trace.dofs_per_cell;
        let m = facet_tables.num_facet_basis;
        // the kernels address the facet dofs of a cell as `j m + r` (node `r` of local facet
        // `j` in the facet's canonical order, that of the facet tables)
        assert_eq!(nfd, C::NUM_FACETS * m, "trace space of another degree");
        assert_eq!(trace.nodes_per_facet(), m, "trace space of another degree");
        for c in 0..mesh.num_cells() {
            for (at, &node) in trace.cell_facet_nodes(c).iter().enumerate() {
                assert_eq!(
                    node as usize, at,
                    "DGT facet nodes out of the canonical order"
                );
            }
        }
        let plan = ScatterPlan::build(trace.num_dofs, nfd, trace.all_cell_dofs());
        let solver = LinearSolver::new(
            &plan,
            Factorization::Cholesky,
            params.ordering,
            &mesh.cell_centroids(),
            &params.backend,
        )
        .map_err(|e| ProjectionError::Solver(e.to_string()))?;
        let nc = mesh.num_cells();
        let n = basis.dim();
        let mut unit_weights = vec![0.0; nc * n];
        unit_weights
            .par_chunks_mut(n)
            .enumerate()
            .for_each(|(c, gw)| {
                let geo = mesh.cell_geometry(c);
                for q in 0..cell_tables.num_points() {
                    let w = cell_tables.weight(q, geo);
                    let phi = cell_tables.phi_at(q);
                    for i in 0..n {
                        gw[i] += w * phi[i];
                    }
                }
            });
        Ok(PdeProjection {
            unit_weights,
            fixed: FixedTerms::default(),
            gather: plan.gather_plan(None),
            params,
            flux: vec![0.0; nc * C::NUM_FACETS * facet_tables.num_points()],
            condensed: vec![0.0; nc * nfd * nfd],
            condensed_rhs: Vec::new(),
            back_y: vec![0.0; nc * (n + 1) * nfd],
            back_z: Vec::new(),
            last_timings: ProjectionTimings::default(),
            values: Vec::new(),
            reuse: None,
            last_solve: SolveInfo::default(),
            basis,
            trace,
            cell_tables,
            facet_tables,
            facet_basis,
            trace_phi: None,
            plan,
            solver,
        })
    }

    /// Polynomial degree `k`.
    pub fn degree(&self) -> usize {
        self.basis.degree()
    }

    /// Reuse earlier factorisations of the condensed matrix as preconditioner (`Some`), or
    /// factorise every call (`None`, the default). Conservation (eq. 14) is unaffected either
    /// way (docs/method.md#conservation); `policy.rel_tol` sets the accuracy of the facet solve.
    pub fn set_reuse(&mut self, policy: Option<ReusePolicy>) {
        self.reuse = policy;
    }

    /// Forces a fresh factorisation at the next call (e.g. after a checkpoint, so a resumed
    /// run repeats the same arithmetic).
    pub fn invalidate_factorisation(&mut self) {
        self.solver.invalidate();
    }

    /// What the global solve of the last call did.
    pub fn last_solve(&self) -> SolveInfo {
        self.last_solve
    }

    /// Phase timings of the last [`PdeProjection::project`] call.
    pub fn last_timings(&self) -> ProjectionTimings {
        self.last_timings
    }

    /// Stored entries of the Cholesky factor of the condensed matrix.
    pub fn factor_nnz(&self) -> usize {
        self.solver.factor_nnz()
    }

    /// The global solver: its method in a few words and the Krylov iterations of its last
    /// solve (`None` for a direct faer solve).
    pub fn solver_summary(&self) -> (String, Option<usize>) {
        (self.solver.description(), self.solver.krylov_iterations())
    }

    /// Number of global (facet) unknowns.
    pub fn num_unknowns(&self) -> usize {
        self.trace.num_dofs
    }

    /// Solves one projection (docs/method.md#static-condensation) and returns the new fields:
    /// the local systems and the global assembly, then the global solve and back substitution.
    ///
    /// # Errors
    /// A cell with too few or degenerate particles, or a failed global factorisation.
    pub fn project(
        &mut self,
        mesh: &Mesh<D, C>,
        input: &PdeProjectionInput<D, C>,
    ) -> Result<PdeProjectionOutput<D>, ProjectionError> {
        let assembled = self.assemble(mesh, input)?;
        self.solve_assembled(mesh, input, assembled)
    }
}

#[cfg(test)]
mod tests_3d {
    //! The projection on tetrahedra: the advection variants agree, vector data are the scalar
    //! projections of their components.
    use super::*;
    use crate::mesh::{cuboid, with_permuted_cells};
    use crate::particles::seed;

    /// A linear advective field.
    fn velocity(x: [f64; 3]) -> [f64; 3] {
        [1.0 + 0.3 * x[1], -0.5 + 0.2 * x[2], 0.4 * x[0]]
    }

    /// On a closed box whose cells are renumbered so that the facets are seen in all six
    /// orientations: the flux of a linear field given as a `DGT P_2` trace (evaluated with the
    /// facet's `LagrangeTriangle` in its canonical vertex order) or as a `DG P_1` cell field is
    /// the same, and so is the projection; with `dim = 3` every component is the scalar
    /// projection of that component; eq. (14) holds to round-off.
    #[test]
    fn trace_and_cell_advection_agree_on_tetrahedra() {
        let mesh = with_permuted_cells(
            &cuboid([[0.0; 3], [1.0, 0.8, 1.2]], [2, 2, 3], [false; 3]).expect("mesh"),
        );
        let k = 1;
        let params = PdeProjectionParams {
            beta: 1e-6,
            zeta: 0.0,
            ordering: crate::linalg::Ordering::default(),
            backend: Backend::Faer,
        };
        let mut proj = PdeProjection::new_tetrahedron(&mesh, k, params).expect("projection");
        let mut particles = seed::random_per_cell(&mesh, 30, 9);
        let id = particles.add_property(3);
        let (x, _, v) = particles.split_property_mut(id);
        for p in 0..x.len() {
            let [a, b, c] = x[p];
            v[3 * p] = (3.0 * a).sin() * b + c;
            v[3 * p + 1] = 1.0 - a * c;
            v[3 * p + 2] = b * b;
        }
        let scalar: Vec<Vec<f64>> = (0..3)
            .map(|comp| {
                particles
                    .property(id)
                    .iter()
                    .skip(comp)
                    .step_by(3)
                    .copied()
                    .collect()
            })
            .collect();
        let old: Vec<f64> = (0..mesh.num_cells() * 3)
            .map(|i| 0.01 * (i as f64).cos())
            .collect();
        // the cell field and the trace field of the same linear velocity
        let cell_basis = LagrangeTetrahedron::new(1);
        let field = DgField::interpolate(&mesh, &cell_basis, 3, |x, o| {
            o.copy_from_slice(&velocity(x))
        });
        let space = TraceSpace::discontinuous(&mesh, 2);
        let nodes = LagrangeTriangle::new(2).nodes;
        let mut values = vec![0.0; 3 * space.num_dofs];
        for (f, facet) in mesh.facets.iter().enumerate() {
            let v = facet.vertices.map(|w| mesh.vertices[w as usize]);
            for (r, &d) in space.facet_dofs(f).iter().enumerate() {
                let [s, t] = nodes[r];
                let x = std::array::from_fn(|a| {
                    v[0][a] + s * (v[1][a] - v[0][a]) + t * (v[2][a] - v[0][a])
                });
                values[3 * d as usize..3 * d as usize + 3].copy_from_slice(&velocity(x));
            }
        }
        let advections = [
            Advection::Cell {
                basis: &cell_basis,
                field: &field,
            },
            Advection::Trace {
                space: &space,
                values: &values,
            },
        ];
        let mut project = |values: &[f64], old: &[f64], advection: Advection<3, Tetrahedron>| {
            let dim = old.len() / mesh.num_cells();
            let out = proj
                .project(
                    &mesh,
                    &PdeProjectionInput {
                        particles: ParticleView {
                            x: &particles.x,
                            offsets: particles.offsets(),
                            order: particles.order(),
                            values,
                            dim,
                        },
                        dt: 0.05,
                        old_integrals: old,
                        advection,
                        cell_weight: None,
                        facet_weight: None,
                        dirichlet: None,
                    },
                )
                .expect("projection");
            assert!(
                out.local_residual <= 1e-12,
                "residual {:e}",
                out.local_residual
            );
            (out, proj.flux.clone())
        };
        let (cell_out, cell_flux) = project(particles.property(id), &old, advections[0]);
        let (trace_out, trace_flux) = project(particles.property(id), &old, advections[1]);
        let max_diff = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        };
        assert!(max_diff(&cell_flux, &trace_flux) <= 1e-14);
        assert!(cell_flux.iter().any(|v| v.abs() > 0.1));
        assert!(max_diff(&cell_out.field.values, &trace_out.field.values) <= 1e-10);
        for (comp, values) in scalar.iter().enumerate() {
            let old_comp: Vec<f64> = old.iter().skip(comp).step_by(3).copied().collect();
            let (one, _) = project(values, &old_comp, advections[1]);
            let of_vector: Vec<f64> = trace_out
                .field
                .values
                .iter()
                .skip(comp)
                .step_by(3)
                .copied()
                .collect();
            assert!(
                max_diff(&one.field.values, &of_vector) <= 1e-12,
                "component {comp}"
            );
            let d = (one.weighted_integral[0] - trace_out.weighted_integral[comp]).abs();
            assert!(d <= 1e-14, "component {comp}: {d:e}");
        }
    }
}
