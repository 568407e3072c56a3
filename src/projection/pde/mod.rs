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
//! facet vector (method.md#conservation). Vector data (`dim = 2`) share one matrix and one factorisation.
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
    CellTables, DgField, FacetTables, LagrangeInterval, LagrangeTriangle, TraceSpace,
};
use crate::linalg::{
    Constraints, Factorization, GatherPlan, ReusePolicy, ScatterPlan, SolveInfo, SymmetricSolver,
};
use crate::mesh::Mesh;
use crate::projection::{ParticleView, ProjectionError};
use assemble::FixedTerms;
use rayon::prelude::*;

/// Parameters of the projection (docs/method.md#pde-constrained-projection).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PdeProjectionParams {
    /// Facet penalty `β` (reference 1e-6).
    pub beta: f64,
    /// `H¹`-seminorm smoothing `ζ` (0 for smooth data, ~20 for density jumps).
    pub zeta: f64,
    /// Fill-reducing ordering of the global facet system.
    #[serde(default)]
    pub ordering: crate::linalg::Ordering,
}

/// The advective field `a` whose normal component `a·n` is the facet flux.
#[derive(Clone, Copy)]
pub enum Advection<'a> {
    /// A constant vector.
    Constant([f64; 2]),
    /// A `[DG P_m]²` cell field (e.g. the Stokes cell velocity; normal-continuous if `H(div)`).
    Cell {
        /// Basis of the field.
        basis: &'a LagrangeTriangle,
        /// The field (2 components).
        field: &'a DgField,
    },
    /// A vector trace field (e.g. the Stokes facet velocity `ū_h`), `values[dof * 2 + comp]`.
    Trace {
        /// Its (scalar) trace space.
        space: &'a TraceSpace,
        /// Values, two per dof.
        values: &'a [f64],
    },
}

/// Inputs of one projection solve.
pub struct PdeProjectionInput<'a> {
    /// Particles at their new positions, grouped by cell, and the projected property.
    pub particles: ParticleView<'a>,
    /// Time step `Δt`.
    pub dt: f64,
    /// `∫_K ψ*` per cell and component (`num_cells × dim`): the old state of the conservation law.
    pub old_integrals: &'a [f64],
    /// Advective field.
    pub advection: Advection<'a>,
    /// Weight `w` of the state equation's cell term (`ρ^{n+1}` for momentum), `None` = 1.
    pub cell_weight: Option<(&'a LagrangeTriangle, &'a DgField)>,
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

/// Result of one projection.
#[derive(Clone, Debug)]
pub struct PdeProjectionOutput {
    /// `ψ_h` in `[DG P_k]^dim`.
    pub field: DgField,
    /// `ψ̄_h`, component-major: `facet_values[comp * num_dofs + dof]`.
    pub facet_values: Vec<f64>,
    /// Multiplier `λ_K` per cell and component (`num_cells × dim`).
    pub multiplier: Vec<f64>,
    /// Local conservation residual, seed eq. (14) (summed over components in quadrature).
    pub local_residual: f64,
    /// `Σ_{F ⊂ ∂Ω} ∫_F (a·n) w̄ ψ̄` per component (non-periodic boundary flux).
    pub boundary_flux: [f64; 2],
    /// `∫_Ω w ψ_h` per component.
    pub weighted_integral: [f64; 2],
    /// Cells holding fewer than `dim P_k` (but at least one) particles: still conservative,
    /// but less accurate there; `(count, first such cell)`.
    pub sparse_cells: (usize, Option<usize>),
    /// Phase timings.
    pub timings: ProjectionTimings,
}

/// A reusable PDE-constrained projection for one mesh and degree: tables, trace space,
/// scatter plan and the symbolic Cholesky analysis are built once.
pub struct PdeProjection {
    /// Parameters.
    pub params: PdeProjectionParams,
    /// Cell basis `P_k`.
    pub basis: LagrangeTriangle,
    /// The facet space `DGT P_k`.
    pub trace: TraceSpace,
    cell_tables: CellTables,
    facet_tables: FacetTables,
    plan: ScatterPlan,
    /// The unconstrained matrix assembly as a parallel gather.
    gather: GatherPlan,
    solver: SymmetricSolver,
    /// Flux `(a·n) w̄` at facet points: `[(c * 3 + j) * nq + q]`.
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
    /// Builds the projection for `DG P_k` on `mesh`.
    pub fn new(
        mesh: &Mesh,
        k: usize,
        params: PdeProjectionParams,
    ) -> Result<Self, ProjectionError> {
        let basis = LagrangeTriangle::new(k);
        let facet_basis = LagrangeInterval { degree: k };
        let cell_tables = CellTables::new(&basis, 3 * k);
        let facet_tables = FacetTables::new(&basis, facet_basis, 3 * k + 1);
        let trace = TraceSpace::discontinuous(mesh, k);
        let nfd = trace.dofs_per_cell;
        let plan = ScatterPlan::build(trace.num_dofs, nfd, trace.all_cell_dofs());
        let solver = SymmetricSolver::analyse_with(
            &plan,
            Factorization::Cholesky,
            params.ordering,
            &mesh.cell_centroids(),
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
            flux: vec![0.0; nc * 3 * facet_tables.num_points()],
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
            plan,
            solver,
        })
    }

    /// Polynomial degree `k`.
    pub fn degree(&self) -> usize {
        self.basis.degree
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
        mesh: &Mesh,
        input: &PdeProjectionInput,
    ) -> Result<PdeProjectionOutput, ProjectionError> {
        let assembled = self.assemble(mesh, input)?;
        self.solve_assembled(mesh, input, assembled)
    }
}
