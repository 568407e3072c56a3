//! Case files (TOML): typed configuration with `deny_unknown_fields` everywhere, `--set`
//! overrides by dotted path, and validation that names the offending key (docs/design.md#case-file-keys, design.md#errors-and-exit-codes).

use crate::mesh::{rectangle, Diagonal, Mesh};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A configuration error; always names the file or option and, where known, the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The case file cannot be read.
    #[error("{}: cannot read case file: {reason}", path.display())]
    Read {
        /// File.
        path: PathBuf,
        /// Reason.
        reason: String,
    },
    /// The case file is not valid TOML or does not match the schema.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line, if known.
        line: Option<usize>,
        /// What is wrong (names the key).
        message: String,
    },
    /// A `--set KEY=VALUE` option is malformed or does not match the schema.
    #[error("--set {option}: {message}")]
    Override {
        /// The option as given.
        option: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{}: key `{key}`: {message}", path.display())]
    Invalid {
        /// File.
        path: PathBuf,
        /// Dotted key.
        key: String,
        /// What is allowed.
        message: String,
    },
}

/// Which model a case runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// Passive scalar transport with a constant velocity (translating pulse).
    #[default]
    ScalarTransport,
    /// Two-phase incompressible flow (Rayleigh–Taylor).
    TwoPhase,
}

/// The whole case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    /// Case name; default output folder `output/<name>`.
    pub name: String,
    /// Model (default `scalar_transport`).
    #[serde(default)]
    pub model: Model,
    /// Mesh.
    pub mesh: MeshConfig,
    /// Discretisation.
    #[serde(default)]
    pub discretisation: DiscretisationConfig,
    /// PDE-constrained projection parameters.
    #[serde(default)]
    pub projection: ProjectionConfig,
    /// Particles.
    #[serde(default)]
    pub particles: ParticlesConfig,
    /// Time stepping.
    pub time: TimeConfig,
    /// Scalar transport set-up (model `scalar_transport`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transport: Option<TransportConfig>,
    /// Refinement study (`pmflow convergence`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convergence: Option<ConvergenceConfig>,
    /// Fluid properties (model `two_phase`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fluid: Option<FluidConfig>,
    /// Initial interface (model `two_phase`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interface: Option<InterfaceConfig>,
    /// Two-phase splitting options (model `two_phase`).
    #[serde(default)]
    pub two_phase: TwoPhaseConfig,
    /// HDG Stokes options (model `two_phase`).
    #[serde(default)]
    pub stokes: StokesConfig,
    /// Wall conditions on the non-periodic sides (model `two_phase`).
    #[serde(default)]
    pub boundaries: BoundariesConfig,
    /// Global linear solvers.
    #[serde(default)]
    pub solver: SolverConfig,
    /// Output.
    #[serde(default)]
    pub output: OutputConfig,
}

impl CaseConfig {
    /// Number of particles the seeding creates (`lattice[0] · lattice[1]`, or `per_cell` times
    /// the triangles); `None` when a product overflows or exceeds [`MAX_PARTICLES`].
    pub fn num_particles(&self) -> Option<usize> {
        let n = match self.particles.layout {
            Layout::Lattice => self.particles.lattice[0].checked_mul(self.particles.lattice[1]),
            Layout::Random => self
                .mesh
                .num_triangles()
                .and_then(|t| t.checked_mul(self.particles.per_cell)),
        }?;
        (n <= MAX_PARTICLES).then_some(n)
    }

    /// The mesh and particle sizes of refinement level `level` of a `[convergence]` study
    /// (`mesh.cells` and `particles.lattice` times `2^level`); `None` when a product overflows.
    pub fn refined_sizes(&self, level: usize) -> Option<CaseConfig> {
        let s = u32::try_from(level)
            .ok()
            .and_then(|l| 1usize.checked_shl(l))?;
        let mut c = self.clone();
        let cells = self.mesh.cells?;
        c.mesh.cells = Some([cells[0].checked_mul(s)?, cells[1].checked_mul(s)?]);
        for (dst, src) in c.particles.lattice.iter_mut().zip(self.particles.lattice) {
            *dst = src.checked_mul(s)?;
        }
        Some(c)
    }
}

/// `[mesh]`: a structured rectangle (`domain`, `cells`, `diagonal`, `periodic`) or a Gmsh
/// file (`file`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshConfig {
    /// `[[x0, y0], [x1, y1]]` (structured meshes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<[[f64; 2]; 2]>,
    /// Rectangles per direction `[nx, ny]` (structured meshes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cells: Option<[usize; 2]>,
    /// Diagonal pattern (structured meshes; default `right`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagonal: Option<Diagonal>,
    /// Periodic directions, any of `"x"`, `"y"` (structured meshes; a Gmsh mesh takes its
    /// periodic pairs from its `$Periodic` section).
    #[serde(default)]
    pub periodic: Vec<Axis>,
    /// A Gmsh MSH 4.1 file (ASCII or binary), relative to the case file; exclusive with
    /// `domain`, `cells`, `diagonal` and `periodic`. [`load_case`] replaces it by the absolute
    /// path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// The mesh read from `file` by [`load_case`].
    #[serde(skip)]
    pub loaded: Option<Arc<Mesh>>,
}

/// The parameters of a structured rectangle mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StructuredMesh {
    /// `[[x0, y0], [x1, y1]]`.
    pub domain: [[f64; 2]; 2],
    /// Rectangles per direction.
    pub cells: [usize; 2],
    /// Diagonal pattern.
    pub diagonal: Diagonal,
    /// Periodic flags `[x, y]`.
    pub periodic: [bool; 2],
}

impl StructuredMesh {
    /// Builds the mesh.
    pub fn build(&self) -> Result<Mesh, crate::mesh::MeshError> {
        rectangle(self.domain, self.cells, self.diagonal, self.periodic)
    }
    /// Number of triangles; `None` when the product overflows.
    pub fn num_triangles(&self) -> Option<usize> {
        self.cells[0]
            .checked_mul(self.cells[1])?
            .checked_mul(self.diagonal.triangles_per_rectangle())
    }
}

/// A coordinate direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
}

/// Largest accepted number of mesh rectangles (`mesh.cells[0] · mesh.cells[1]`).
pub const MAX_RECTANGLES: usize = 50_000_000;
/// Largest accepted number of particles (particle and cell indices are `u32`).
pub const MAX_PARTICLES: usize = u32::MAX as usize;

impl MeshConfig {
    /// The structured mesh, when `domain` and `cells` are given (and no `file`).
    pub fn structured(&self) -> Option<StructuredMesh> {
        if self.file.is_some() {
            return None;
        }
        Some(StructuredMesh {
            domain: self.domain?,
            cells: self.cells?,
            diagonal: self.diagonal.unwrap_or(Diagonal::Right),
            periodic: self.periodic_flags(),
        })
    }

    /// Number of triangles (structured: `cells[0] · cells[1] · triangles per rectangle`; a
    /// file: its cell count once loaded); `None` when unknown or the product overflows.
    pub fn num_triangles(&self) -> Option<usize> {
        match (&self.loaded, self.structured()) {
            (Some(m), _) => Some(m.num_cells()),
            (None, Some(s)) => s.num_triangles(),
            (None, None) => None,
        }
    }

    /// Periodic flags `[x, y]` of a structured mesh.
    pub fn periodic_flags(&self) -> [bool; 2] {
        [
            self.periodic.contains(&Axis::X),
            self.periodic.contains(&Axis::Y),
        ]
    }

    /// The mesh: the one read from `file`, or the structured one built now.
    pub fn build(&self) -> Result<Arc<Mesh>, String> {
        if let Some(m) = &self.loaded {
            return Ok(m.clone());
        }
        match self.structured() {
            Some(s) => s.build().map(Arc::new).map_err(|e| format!("mesh: {e}")),
            None => Err("mesh: no mesh (give mesh.file, or mesh.domain and mesh.cells)".into()),
        }
    }
}

/// `[discretisation]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscretisationConfig {
    /// Polynomial order `k` of the cell fields (1–3).
    #[serde(default = "default_k")]
    pub k: usize,
}

fn default_k() -> usize {
    1
}

impl Default for DiscretisationConfig {
    fn default() -> Self {
        DiscretisationConfig { k: default_k() }
    }
}

/// `[projection]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectionConfig {
    /// Facet penalty `β` (> 0).
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// `H¹` smoothing `ζ` (≥ 0).
    #[serde(default)]
    pub zeta: f64,
}

fn default_beta() -> f64 {
    1e-6
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        ProjectionConfig {
            beta: default_beta(),
            zeta: 0.0,
        }
    }
}

/// How particles are seeded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Cell-centred regular lattice with `lattice = [Nx, Ny]` points.
    Lattice,
    /// `per_cell` uniform random points in every cell.
    Random,
}

/// Particle time integrator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Forward Euler.
    Euler,
    /// Heun.
    Rk2,
    /// Ralston's third-order method.
    Rk3,
}

impl Integrator {
    /// The Butcher tableau.
    pub fn tableau(self) -> crate::particles::ButcherTableau {
        use crate::particles::ButcherTableau as T;
        match self {
            Integrator::Euler => T::EULER,
            Integrator::Rk2 => T::RK2,
            Integrator::Rk3 => T::RK3,
        }
    }
}

/// `[particles]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesConfig {
    /// Seeding layout.
    #[serde(default = "default_layout")]
    pub layout: Layout,
    /// Lattice points per direction (`layout = "lattice"`).
    #[serde(default = "default_lattice")]
    pub lattice: [usize; 2],
    /// Particles per cell (`layout = "random"`).
    #[serde(default = "default_per_cell")]
    pub per_cell: usize,
    /// RNG seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Time integrator.
    #[serde(default = "default_integrator")]
    pub advection: Integrator,
    /// Population control (model `two_phase`): cells with fewer particles receive new ones
    /// at random positions, with density and velocity from the mesh fields (0: off).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub min_per_cell: usize,
    /// Population control (model `two_phase`): cells with more particles lose the most
    /// redundant ones (0: off).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub max_per_cell: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn default_layout() -> Layout {
    Layout::Random
}
fn default_lattice() -> [usize; 2] {
    [60, 60]
}
fn default_per_cell() -> usize {
    20
}
fn default_seed() -> u64 {
    1
}
fn default_integrator() -> Integrator {
    Integrator::Rk3
}

impl Default for ParticlesConfig {
    fn default() -> Self {
        ParticlesConfig {
            layout: default_layout(),
            lattice: default_lattice(),
            per_cell: default_per_cell(),
            seed: default_seed(),
            advection: default_integrator(),
            min_per_cell: 0,
            max_per_cell: 0,
        }
    }
}

/// `[time]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// Time step (> 0).
    pub dt: f64,
    /// End time (≥ 0); the run takes `round(t_end / dt)` steps.
    pub t_end: f64,
}

impl TimeConfig {
    /// Number of steps, `round(t_end / dt)`.
    pub fn steps(&self) -> usize {
        (self.t_end / self.dt).round() as usize
    }
}

/// Initial scalar field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialScalar {
    /// `sin(2π x / L_x) sin(2π y / L_y)` on the domain (relative to its origin).
    SinePulse,
}

/// `[transport]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportConfig {
    /// Constant advective velocity `a`.
    pub velocity: [f64; 2],
    /// Initial field.
    #[serde(default = "default_initial")]
    pub initial: InitialScalar,
}

fn default_initial() -> InitialScalar {
    InitialScalar::SinePulse
}

/// `[convergence]`: level `i = 0..levels` multiplies `mesh.cells` and `particles.lattice` by
/// `2^i` and divides `time.dt` by `2^i`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvergenceConfig {
    /// Number of refinement levels (≥ 2).
    pub levels: usize,
    /// Polynomial orders to study.
    pub k: Vec<usize>,
}

/// `[fluid]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidConfig {
    /// Density of the light fluid (> 0).
    pub rho_light: f64,
    /// Density of the heavy fluid (> 0).
    pub rho_heavy: f64,
    /// Kinematic viscosity `ν` (≥ 0); the dynamic viscosity is `μ = ρ ν` (equal `ν` in both
    /// fluids).
    pub nu: f64,
    /// Gravity vector.
    pub gravity: [f64; 2],
}

/// `[interface]`: `y = y0 + amplitude · cos(2π x / wavelength)`, heavy fluid above.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InterfaceConfig {
    /// Mean height.
    pub y0: f64,
    /// Amplitude of the cosine perturbation.
    pub amplitude: f64,
    /// Wavelength (> 0).
    pub wavelength: f64,
}

pub use crate::flow::two_phase::{ProjectionFlux, StokesDensity};

/// How the initial mesh density is built from the particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialDensity {
    /// Box-bounded ℓ² projection with bounds `[ρ_light, ρ_heavy]` (default).
    BoundedL2,
    /// Plain ℓ² projection.
    L2,
}

/// `[two_phase]`: the options of the splitting step (docs/method.md#two-phase-time-step, validation.md#rayleigh-taylor-instability).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwoPhaseConfig {
    /// Temporal blending `θ_p` of the FLIP particle update (0 < θ_p ≤ 1; 1 = plain FLIP).
    #[serde(default = "default_theta_p")]
    pub theta_p: f64,
    /// `θ_L` of the old momentum `(ρu)*` (0 ≤ θ_L ≤ 1; reference two-phase value 1).
    #[serde(default = "default_theta_l")]
    pub theta_l: f64,
    /// `ζ` of the density projection (momentum has none).
    #[serde(default = "default_zeta_density")]
    pub zeta_density: f64,
    /// Facet flux field of both projections.
    #[serde(default = "default_projection_flux")]
    pub projection_flux: ProjectionFlux,
    /// Density used in the Stokes step.
    #[serde(default = "default_stokes_density")]
    pub stokes_density: StokesDensity,
    /// Initial density reconstruction.
    #[serde(default = "default_initial_density")]
    pub initial_density: InitialDensity,
    /// Fall back to the plain ℓ² projection of the particle velocities when the momentum
    /// projection fails (logged), instead of stopping.
    #[serde(default = "default_true")]
    pub momentum_fallback_l2: bool,
}

fn default_theta_p() -> f64 {
    0.5
}
fn default_theta_l() -> f64 {
    1.0
}
fn default_zeta_density() -> f64 {
    20.0
}
fn default_projection_flux() -> ProjectionFlux {
    ProjectionFlux::FacetVelocity
}
fn default_stokes_density() -> StokesDensity {
    StokesDensity::New
}
fn default_initial_density() -> InitialDensity {
    InitialDensity::BoundedL2
}
fn default_true() -> bool {
    true
}

impl Default for TwoPhaseConfig {
    fn default() -> Self {
        TwoPhaseConfig {
            theta_p: default_theta_p(),
            theta_l: default_theta_l(),
            zeta_density: default_zeta_density(),
            projection_flux: default_projection_flux(),
            stokes_density: default_stokes_density(),
            initial_density: default_initial_density(),
            momentum_fallback_l2: true,
        }
    }
}

/// Facet velocity space of the Stokes step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FacetVelocity {
    /// CG P_k on the skeleton (the applications).
    Continuous,
    /// DGT P_k.
    Discontinuous,
}

/// `[stokes]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StokesConfig {
    /// Interior penalty `α` (default `6k²`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Facet velocity space.
    #[serde(default = "default_facet_velocity")]
    pub facet_velocity: FacetVelocity,
    /// `P_fs` of the penalty free-slip walls.
    #[serde(default = "default_free_slip_penalty")]
    pub free_slip_penalty: f64,
}

fn default_facet_velocity() -> FacetVelocity {
    FacetVelocity::Continuous
}
fn default_free_slip_penalty() -> f64 {
    1e12
}

impl Default for StokesConfig {
    fn default() -> Self {
        StokesConfig {
            alpha: None,
            facet_velocity: default_facet_velocity(),
            free_slip_penalty: default_free_slip_penalty(),
        }
    }
}

/// Wall condition of a boundary (particles reflect at every wall).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wall {
    /// `ū = 0`.
    NoSlip,
    /// `ū·n = 0` strongly (walls of any orientation).
    FreeSlip,
    /// Penalty free slip `(P_fs/h)(ū·n)(w̄·n)` (reference lock exchange).
    FreeSlipPenalty,
}

/// `[boundaries]`: the wall condition of each facet tag, by name (`left`, `right`, `bottom`,
/// `top` for a structured mesh, the physical curve names of a Gmsh mesh). The non-periodic
/// sides of a structured mesh default to `no_slip`; every non-periodic boundary tag of a Gmsh
/// mesh needs a condition.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct BoundariesConfig(pub BTreeMap<String, Wall>);

/// `[solver]`: ordering of the global sparse systems and reuse of their factorisations across
/// time steps.
///
/// With reuse, the previous step's factorisation preconditions a stationary iteration
/// `x += M⁻¹(b − A x)`; when it does not halve the residual per step or has not reached
/// `rel_tol` after `max_iterations`, the matrix is refactorised (and every `max_age` solves in
/// any case). Conservation is unaffected; `rel_tol` sets the accuracy of the facet solve.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Reuse for the two projections (false: measured slower, their matrices change too much
    /// from step to step for the stale factor to contract).
    #[serde(default)]
    pub reuse_projection_factorisation: bool,
    /// Reuse for the Stokes system (false: measured slower at 30 × 120, 0.099 vs 0.077 s per
    /// solve; the stale factor often fails to halve the residual).
    #[serde(default)]
    pub reuse_stokes_factorisation: bool,
    /// Relative residual the iteration must reach.
    #[serde(default = "default_rel_tol")]
    pub rel_tol: f64,
    /// Iterations with a stale factor before refactorising.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// Refactorise at least every this many solves.
    #[serde(default = "default_max_age")]
    pub max_age: usize,
    /// Fill-reducing ordering of every global system: `"nested-dissection"` (geometric),
    /// `"metis"` (METIS nested dissection) or `"amd"`; without the key
    /// ([`SolverConfig::ordering_for`]) `"nested-dissection"` on a structured mesh (60 × 240
    /// Rayleigh–Taylor Stokes system: 15.8 M factor entries, METIS 19.3 M, AMD 20.6 M) and
    /// `"metis"` on a Gmsh mesh (`[mesh] file`; obstacle case at 31 k cells: 13.4 M, geometric
    /// 17.4 M); measurements in docs/design.md#fill-reducing-ordering.
    /// (Not written when absent, so that case hashes, and with them `--resume`, of runs made
    /// before this key existed still match.)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ordering: Option<crate::linalg::Ordering>,
}

impl SolverConfig {
    /// The ordering of the global systems on `mesh`: the `ordering` key, else the one measured
    /// best for that kind of mesh (geometric nested dissection on a structured mesh, METIS on a
    /// Gmsh mesh).
    pub fn ordering_for(&self, mesh: &MeshConfig) -> crate::linalg::Ordering {
        use crate::linalg::Ordering;
        self.ordering.unwrap_or(if mesh.file.is_some() {
            Ordering::Metis
        } else {
            Ordering::NestedDissection
        })
    }
}

fn default_rel_tol() -> f64 {
    1e-12
}
fn default_max_iterations() -> usize {
    6
}
fn default_max_age() -> usize {
    50
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            reuse_projection_factorisation: false,
            reuse_stokes_factorisation: false,
            rel_tol: default_rel_tol(),
            max_iterations: default_max_iterations(),
            max_age: default_max_age(),
            ordering: Default::default(),
        }
    }
}

impl SolverConfig {
    fn policy(&self, on: bool) -> Option<crate::linalg::ReusePolicy> {
        on.then_some(crate::linalg::ReusePolicy {
            rel_tol: self.rel_tol,
            max_iterations: self.max_iterations,
            max_age: self.max_age,
        })
    }
    /// Reuse policy of the projections, `None` when they factorise every step.
    pub fn projection_reuse_policy(&self) -> Option<crate::linalg::ReusePolicy> {
        self.policy(self.reuse_projection_factorisation)
    }
    /// Reuse policy of the Stokes solve.
    pub fn stokes_reuse_policy(&self) -> Option<crate::linalg::ReusePolicy> {
        self.policy(self.reuse_stokes_factorisation)
    }
}

/// `[output]`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Steps between VTK snapshots (0 = none; the initial and final states are always written
    /// when > 0).
    #[serde(default)]
    pub every: usize,
    /// Steps between checkpoints (0 = only at the end).
    #[serde(default)]
    pub checkpoint_every: usize,
}

/// A case file with its overrides applied and validated.
#[derive(Clone, Debug)]
pub struct LoadedCase {
    /// The resolved configuration.
    pub config: CaseConfig,
    /// The file it came from.
    pub path: PathBuf,
}

/// Reads, overrides (`--set KEY=VALUE`) and validates a case file.
pub fn load_case(path: &Path, overrides: &[String]) -> Result<LoadedCase, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut config = parse_case(path, &text, overrides)?;
    // the file's cell count enters the validation (particle counts, memory)
    load_mesh_file(path, &mut config)?;
    validate(path, &config)?;
    check_boundaries(path, &config)?;
    Ok(LoadedCase {
        config,
        path: path.to_path_buf(),
    })
}

/// Parses case text (with overrides) without validating values; the default diagonal of a
/// structured mesh is made explicit.
pub fn parse_case(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<CaseConfig, ConfigError> {
    let mut c: CaseConfig = parse_with_overrides(path, text, overrides)?;
    if c.mesh.file.is_none() && c.mesh.diagonal.is_none() {
        c.mesh.diagonal = Some(Diagonal::Right);
    }
    Ok(c)
}

/// Reads `mesh.file` (relative to the case file `path`), replaces it by its absolute path and
/// keeps the mesh in `mesh.loaded`.
fn load_mesh_file(path: &Path, c: &mut CaseConfig) -> Result<(), ConfigError> {
    let Some(file) = c.mesh.file.clone() else {
        return Ok(());
    };
    let invalid = |message: String| ConfigError::Invalid {
        path: path.to_path_buf(),
        key: "mesh.file".into(),
        message,
    };
    let base = path.parent().unwrap_or(Path::new("."));
    let joined = base.join(&file);
    let absolute = joined
        .canonicalize()
        .map_err(|e| invalid(format!("cannot read {}: {e}", joined.display())))?;
    if !absolute.is_file() {
        return Err(invalid(format!("{} is not a file", absolute.display())));
    }
    let gmsh =
        crate::mesh::gmsh::read_msh(&absolute).map_err(|e| invalid(one_line(&e.to_string())))?;
    let mesh = gmsh.to_mesh().map_err(|e| {
        invalid(format!(
            "{}: {}",
            absolute.display(),
            one_line(&e.to_string())
        ))
    })?;
    c.mesh.file = Some(absolute.display().to_string());
    c.mesh.loaded = Some(Arc::new(mesh));
    Ok(())
}

/// Checks `[boundaries]` against the mesh's facet tags: every name must be a boundary tag
/// that is not periodic, and (for a Gmsh mesh) every non-periodic boundary tag needs a
/// condition and no boundary facet may be untagged (model `two_phase`).
fn check_boundaries(path: &Path, c: &CaseConfig) -> Result<(), ConfigError> {
    let invalid = |key: String, message: String| ConfigError::Invalid {
        path: path.to_path_buf(),
        key,
        message,
    };
    let names = &c.boundaries.0;
    if c.model != Model::TwoPhase {
        if let Some(name) = names.keys().next() {
            return Err(invalid(
                format!("boundaries.{name}"),
                "only model = \"two_phase\" has wall conditions".into(),
            ));
        }
        return Ok(());
    }
    match (&c.mesh.loaded, c.mesh.structured()) {
        (Some(mesh), _) => {
            let summary = boundary_tags(mesh);
            for name in names.keys() {
                match summary.iter().find(|t| t.name == *name) {
                    None => {
                        return Err(invalid(
                            format!("boundaries.{name}"),
                            format!(
                                "is not a boundary tag of the mesh (its boundary tags: {})",
                                tag_list(&summary)
                            ),
                        ))
                    }
                    Some(t) if t.exterior == 0 => {
                        return Err(invalid(
                            format!("boundaries.{name}"),
                            "is periodic in the mesh; periodic boundaries take no condition".into(),
                        ))
                    }
                    Some(_) => {}
                }
            }
            let missing: Vec<&str> = summary
                .iter()
                .filter(|t| t.exterior > 0 && !names.contains_key(&t.name))
                .map(|t| t.name.as_str())
                .collect();
            if let Some(first) = missing.first() {
                let list: Vec<String> = missing.iter().map(|n| format!("`{n}`")).collect();
                return Err(invalid(
                    "boundaries".into(),
                    format!(
                        "no condition for the boundary tag(s) {} (e.g. {} = \"no_slip\")",
                        list.join(", "),
                        toml_key(first)
                    ),
                ));
            }
            let untagged = (0..mesh.facets.len())
                .filter(|&f| mesh.is_exterior(f) && mesh.facets[f].tag.is_none())
                .count();
            if untagged > 0 {
                return Err(invalid(
                    "mesh.file".into(),
                    format!(
                        "{untagged} boundary facets belong to no physical curve; put every \
                         non-periodic boundary curve in a named Physical Curve"
                    ),
                ));
            }
        }
        (None, Some(st)) => {
            for name in names.keys() {
                let Some(side) = crate::mesh::Side::ALL.iter().find(|s| s.name() == name) else {
                    return Err(invalid(
                        format!("boundaries.{name}"),
                        "is not a side of the structured mesh (left, right, bottom, top)".into(),
                    ));
                };
                if st.periodic[side.axis()] {
                    return Err(invalid(
                        format!("boundaries.{name}"),
                        format!(
                            "the mesh is periodic in {}; periodic sides take no condition",
                            ["x", "y"][side.axis()]
                        ),
                    ));
                }
            }
        }
        (None, None) => {}
    }
    Ok(())
}

/// A boundary tag of a mesh with its count of exterior (non-periodic) facets.
struct BoundaryTag {
    name: String,
    exterior: usize,
}

fn boundary_tags(mesh: &Mesh) -> Vec<BoundaryTag> {
    let mut tags: Vec<BoundaryTag> = Vec::new();
    for (f, facet) in mesh.facets.iter().enumerate() {
        let Some(t) = facet.tag else { continue };
        if facet.cells[1] != u32::MAX {
            continue;
        }
        let name = &mesh.facet_tags[t as usize].name;
        let i = match tags.iter().position(|b| b.name == *name) {
            Some(i) => i,
            None => {
                tags.push(BoundaryTag {
                    name: name.clone(),
                    exterior: 0,
                });
                tags.len() - 1
            }
        };
        if mesh.is_exterior(f) {
            tags[i].exterior += 1;
        }
    }
    tags
}

fn tag_list(tags: &[BoundaryTag]) -> String {
    if tags.is_empty() {
        return "none".into();
    }
    tags.iter()
        .map(|t| {
            if t.exterior == 0 {
                format!("`{}` (periodic)", t.name)
            } else {
                format!("`{}`", t.name)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// `name` as a TOML key (quoted unless bare).
fn toml_key(name: &str) -> String {
    if !name.is_empty()
        && name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
    {
        name.to_string()
    } else {
        format!("{name:?}")
    }
}

/// Parses TOML text into any configuration type with `--set` overrides: schema errors of the
/// file name its line and key, errors of an override name the option.
pub fn parse_with_overrides<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<T, ConfigError> {
    if text.trim().is_empty() {
        return Err(ConfigError::Parse {
            path: path.to_path_buf(),
            line: None,
            message: "the case file is empty".into(),
        });
    }
    // First the file alone, so schema errors point at a line of the file.
    let parsed: Result<T, toml::de::Error> = toml::from_str(text);
    if let Err(e) = parsed {
        return Err(parse_error(path, text, &e));
    }
    if overrides.is_empty() {
        return Ok(parsed.expect("checked above"));
    }
    let mut table: toml::Table = toml::from_str(text).map_err(|e| parse_error(path, text, &e))?;
    for option in overrides {
        apply_override(&mut table, option)?;
    }
    T::deserialize(toml::Value::Table(table)).map_err(|e| {
        // name the first override after which the case no longer deserialises
        let mut partial: toml::Table = toml::from_str(text).unwrap_or_default();
        let culprit = overrides
            .iter()
            .find(|option| {
                apply_override(&mut partial, option).is_ok()
                    && T::deserialize(toml::Value::Table(partial.clone())).is_err()
            })
            .unwrap_or(&overrides[overrides.len() - 1]);
        ConfigError::Override {
            option: culprit.clone(),
            message: one_line(e.message()),
        }
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn parse_error(path: &Path, text: &str, e: &toml::de::Error) -> ConfigError {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let mut message = one_line(e.message());
    if let Some(l) = line {
        // name the table the offending line belongs to
        let section = text
            .lines()
            .take(l)
            .filter_map(|t| {
                let t = t.trim();
                (t.starts_with('[') && t.ends_with(']')).then(|| t.to_string())
            })
            .last();
        // the key on the offending line (a missing field has none: its span is the table)
        let key = text
            .lines()
            .nth(l - 1)
            .filter(|t| t.contains('=') && !t.trim_start().starts_with('#'))
            .filter(|_| !e.message().starts_with("missing field"))
            .and_then(|t| t.split('=').next())
            .map(|k| k.trim().to_string())
            .filter(|k| !k.is_empty() && !k.starts_with('['));
        match (section, key) {
            (Some(s), Some(k)) => message = format!("{message} (key `{k}` in {s})"),
            (None, Some(k)) => message = format!("{message} (key `{k}`)"),
            _ => {}
        }
    }
    ConfigError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    }
}

/// Applies `KEY=VALUE` (dotted key; VALUE is a TOML value, or a bare string).
fn apply_override(table: &mut toml::Table, option: &str) -> Result<(), ConfigError> {
    let err = |message: String| ConfigError::Override {
        option: option.to_string(),
        message,
    };
    let (key, value) = option
        .split_once('=')
        .ok_or_else(|| err("expected KEY=VALUE".into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(err("empty key".into()));
    }
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").expect("parsed key"),
        Err(_) => {
            let v = value.trim();
            if v.is_empty() || v.contains(['[', ']', '{', '}', '"', '=']) {
                return Err(err(format!("`{value}` is not a TOML value")));
            }
            toml::Value::String(v.to_string())
        }
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| err(format!("`{p}` is not a table")))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// Range and consistency checks; the error names the key.
pub fn validate(path: &Path, c: &CaseConfig) -> Result<(), ConfigError> {
    let bad = |key: &str, message: String| {
        Err(ConfigError::Invalid {
            path: path.to_path_buf(),
            key: key.to_string(),
            message,
        })
    };
    if let Err(message) = check_name(&c.name) {
        return bad("name", message);
    }
    let m = &c.mesh;
    if m.file.is_some() {
        for (key, given) in [
            ("mesh.domain", m.domain.is_some()),
            ("mesh.cells", m.cells.is_some()),
            ("mesh.diagonal", m.diagonal.is_some()),
            ("mesh.periodic", !m.periodic.is_empty()),
        ] {
            if given {
                return bad(
                    key,
                    "cannot be combined with mesh.file (a Gmsh mesh has its own geometry, and \
                     its periodic pairs come from its $Periodic section)"
                        .into(),
                );
            }
        }
        if m.file.as_deref().is_some_and(|f| f.trim().is_empty()) {
            return bad("mesh.file", "is empty".into());
        }
    } else {
        let Some(domain) = m.domain else {
            return bad(
                "mesh.domain",
                "is required (or give mesh.file = \"a Gmsh .msh file\")".into(),
            );
        };
        let Some(cells) = m.cells else {
            return bad(
                "mesh.cells",
                "is required (or give mesh.file = \"a Gmsh .msh file\")".into(),
            );
        };
        let [[x0, y0], [x1, y1]] = domain;
        if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) || !(x1 > x0 && y1 > y0) {
            return bad(
                "mesh.domain",
                format!("must be [[x0, y0], [x1, y1]] with x0 < x1 and y0 < y1, got {domain:?}"),
            );
        }
        if cells[0] == 0 || cells[1] == 0 {
            return bad(
                "mesh.cells",
                format!("needs at least one cell per direction, got {cells:?}"),
            );
        }
        let rectangles = cells[0].checked_mul(cells[1]);
        if m.num_triangles().is_none() || !rectangles.is_some_and(|r| r <= MAX_RECTANGLES) {
            return bad(
                "mesh.cells",
                format!("{cells:?} is too large (at most {MAX_RECTANGLES} rectangles)"),
            );
        }
    }
    if !(1..=3).contains(&c.discretisation.k) {
        return bad(
            "discretisation.k",
            format!("must be 1, 2 or 3, got {}", c.discretisation.k),
        );
    }
    if !(c.projection.beta > 0.0 && c.projection.beta.is_finite()) {
        return bad(
            "projection.beta",
            format!("must be > 0, got {}", c.projection.beta),
        );
    }
    if !(c.projection.zeta >= 0.0 && c.projection.zeta.is_finite()) {
        return bad(
            "projection.zeta",
            format!("must be ≥ 0, got {}", c.projection.zeta),
        );
    }
    match c.particles.layout {
        Layout::Lattice if c.particles.lattice[0] == 0 || c.particles.lattice[1] == 0 => {
            return bad(
                "particles.lattice",
                format!(
                    "needs at least one point per direction, got {:?}",
                    c.particles.lattice
                ),
            );
        }
        Layout::Random if c.particles.per_cell == 0 => {
            return bad("particles.per_cell", "must be ≥ 1, got 0".into());
        }
        _ => {}
    }
    if c.num_particles().is_none() {
        let (key, value) = match c.particles.layout {
            Layout::Lattice => ("particles.lattice", format!("{:?}", c.particles.lattice)),
            Layout::Random => ("particles.per_cell", c.particles.per_cell.to_string()),
        };
        return bad(
            key,
            format!("{value} gives more than {MAX_PARTICLES} particles"),
        );
    }
    let (min, max) = (c.particles.min_per_cell, c.particles.max_per_cell);
    if (min > 0 || max > 0) && c.model != Model::TwoPhase {
        let key = if min > 0 {
            "particles.min_per_cell"
        } else {
            "particles.max_per_cell"
        };
        return bad(
            key,
            "population control is for model = \"two_phase\"".into(),
        );
    }
    if max > 0 && max < min {
        return bad(
            "particles.max_per_cell",
            format!("must be 0 (off) or ≥ particles.min_per_cell = {min}, got {max}"),
        );
    }
    if min > 0 {
        let fits = c
            .mesh
            .num_triangles()
            .and_then(|t| t.checked_mul(min))
            .is_some_and(|n| n <= MAX_PARTICLES);
        if !fits {
            return bad(
                "particles.min_per_cell",
                format!("{min} gives more than {MAX_PARTICLES} particles"),
            );
        }
    }
    if !(c.time.dt > 0.0 && c.time.dt.is_finite()) {
        return bad("time.dt", format!("must be > 0, got {}", c.time.dt));
    }
    if !(c.time.t_end >= 0.0 && c.time.t_end.is_finite()) {
        return bad("time.t_end", format!("must be ≥ 0, got {}", c.time.t_end));
    }
    if c.time.steps() > 100_000_000 {
        return bad(
            "time.t_end",
            format!(
                "t_end / dt = {:.3e} steps is too many",
                c.time.t_end / c.time.dt
            ),
        );
    }
    match c.model {
        Model::ScalarTransport => {
            let Some(t) = &c.transport else {
                return bad(
                    "transport",
                    "model `scalar_transport` needs a [transport] table with `velocity`".into(),
                );
            };
            if !t.velocity.iter().all(|v| v.is_finite()) {
                return bad(
                    "transport.velocity",
                    format!("must be finite, got {:?}", t.velocity),
                );
            }
        }
        Model::TwoPhase => {
            let Some(fl) = &c.fluid else {
                return bad(
                    "fluid",
                    "model `two_phase` needs a [fluid] table (rho_light, rho_heavy, nu, gravity)"
                        .into(),
                );
            };
            if !(fl.rho_light > 0.0 && fl.rho_light.is_finite()) {
                return bad(
                    "fluid.rho_light",
                    format!("must be > 0, got {}", fl.rho_light),
                );
            }
            if !(fl.rho_heavy > 0.0 && fl.rho_heavy.is_finite()) {
                return bad(
                    "fluid.rho_heavy",
                    format!("must be > 0, got {}", fl.rho_heavy),
                );
            }
            if !(fl.nu >= 0.0 && fl.nu.is_finite()) {
                return bad("fluid.nu", format!("must be ≥ 0, got {}", fl.nu));
            }
            if !fl.gravity.iter().all(|g| g.is_finite()) {
                return bad(
                    "fluid.gravity",
                    format!("must be finite, got {:?}", fl.gravity),
                );
            }
            let Some(it) = &c.interface else {
                return bad(
                    "interface",
                    "model `two_phase` needs an [interface] table (y0, amplitude, wavelength)"
                        .into(),
                );
            };
            if !(it.wavelength > 0.0 && it.wavelength.is_finite()) {
                return bad(
                    "interface.wavelength",
                    format!("must be > 0, got {}", it.wavelength),
                );
            }
            if !(it.y0.is_finite() && it.amplitude.is_finite()) {
                return bad("interface.y0", "y0 and amplitude must be finite".into());
            }
            let tp = &c.two_phase;
            if !(tp.theta_p > 0.0 && tp.theta_p <= 1.0) {
                return bad(
                    "two_phase.theta_p",
                    format!("must be in (0, 1], got {}", tp.theta_p),
                );
            }
            if !(0.0..=1.0).contains(&tp.theta_l) {
                return bad(
                    "two_phase.theta_l",
                    format!("must be in [0, 1], got {}", tp.theta_l),
                );
            }
            if !(tp.zeta_density >= 0.0 && tp.zeta_density.is_finite()) {
                return bad(
                    "two_phase.zeta_density",
                    format!("must be ≥ 0, got {}", tp.zeta_density),
                );
            }
            if let Some(a) = c.stokes.alpha {
                if !(a > 0.0 && a.is_finite()) {
                    return bad("stokes.alpha", format!("must be > 0, got {a}"));
                }
            }
            if !(c.stokes.free_slip_penalty > 0.0 && c.stokes.free_slip_penalty.is_finite()) {
                return bad(
                    "stokes.free_slip_penalty",
                    format!("must be > 0, got {}", c.stokes.free_slip_penalty),
                );
            }
            if c.particles.layout == Layout::Random
                && c.particles.per_cell < crate::fem::dim_pk(c.discretisation.k)
            {
                return bad(
                    "particles.per_cell",
                    format!(
                        "{} particles per cell cannot determine a P{} fit; need at least {}",
                        c.particles.per_cell,
                        c.discretisation.k,
                        crate::fem::dim_pk(c.discretisation.k)
                    ),
                );
            }
        }
    }
    if let Some(conv) = &c.convergence {
        if conv.levels < 2 || conv.levels > 8 {
            return bad(
                "convergence.levels",
                format!("must be 2–8, got {}", conv.levels),
            );
        }
        if conv.k.is_empty() || conv.k.iter().any(|k| !(1..=3).contains(k)) {
            return bad(
                "convergence.k",
                format!("must be a non-empty list of 1, 2, 3, got {:?}", conv.k),
            );
        }
        if c.mesh.file.is_some() {
            return bad(
                "convergence",
                "refines a structured mesh (mesh.domain and mesh.cells), not mesh.file".into(),
            );
        }
        // the finest level multiplies mesh.cells and particles.lattice by 2^(levels − 1)
        let finest = c.refined_sizes(conv.levels - 1);
        let fits = finest.as_ref().is_some_and(|f| {
            f.mesh
                .cells
                .is_some_and(|[nx, ny]| nx.checked_mul(ny).is_some_and(|r| r <= MAX_RECTANGLES))
                && f.mesh.num_triangles().is_some()
        });
        if !fits {
            return bad(
                "convergence.levels",
                format!(
                    "{} levels refine mesh.cells = {:?} beyond {MAX_RECTANGLES} rectangles",
                    conv.levels,
                    c.mesh.cells.unwrap_or_default()
                ),
            );
        }
        if finest
            .as_ref()
            .and_then(CaseConfig::num_particles)
            .is_none()
        {
            return bad(
                "convergence.levels",
                format!(
                    "{} levels refine the particles beyond {MAX_PARTICLES}",
                    conv.levels
                ),
            );
        }
    }
    // a domain whose cells the coordinates cannot resolve (or whose size overflows)
    let (domain, cells) = match c.mesh.structured() {
        Some(st) => (st.domain, st.cells),
        None => ([[0.0, 0.0], [1.0, 1.0]], [1, 1]),
    };
    let [[x0, y0], [x1, y1]] = domain;
    for (axis, (lo, hi, n)) in [("x", (x0, x1, cells[0])), ("y", (y0, y1, cells[1]))] {
        let h = (hi - lo) / n as f64;
        if !(h.is_normal() && h > 1e-12 * lo.abs().max(hi.abs())) {
            return bad(
                "mesh.domain",
                format!(
                    "the {axis} extent [{lo:e}, {hi:e}] over {n} cells gives cells of width {h:e}, which floating point cannot resolve"
                ),
            );
        }
    }
    let s = &c.solver;
    if !(s.rel_tol > 0.0 && s.rel_tol < 1.0) {
        return bad(
            "solver.rel_tol",
            format!("must be in (0, 1), got {}", s.rel_tol),
        );
    }
    if s.max_iterations == 0 {
        return bad("solver.max_iterations", "must be ≥ 1, got 0".into());
    }
    if s.max_age == 0 {
        return bad("solver.max_age", "must be ≥ 1, got 0".into());
    }
    Ok(())
}

/// A case name is used as a folder name (`output/<name>`): non-empty, not `.` or `..`, no
/// path separators or NUL, at most 255 bytes.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.trim().is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || name.len() > 255
    {
        return Err(format!(
            "must be a folder name (not empty, `.` or `..`, no `/`, `\\` or NUL, at most 255 bytes), got {name:?}"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const PULSE: &str = r#"
name = "pulse"
[mesh]
domain = [[0.0, 0.0], [1.0, 1.0]]
cells = [8, 8]
periodic = ["x", "y"]
[time]
dt = 0.1
t_end = 1.0
[transport]
velocity = [1.0, 1.0]
"#;

    #[test]
    fn size_products_are_checked_and_name_the_key() {
        let p = Path::new("x.toml");
        let lattice = "particles.layout=lattice";
        let study = "convergence={levels = 8, k = [1]}";
        for (sets, key) in [
            // 2^32 · 2^32 wraps to 0 in 64-bit arithmetic
            (&["mesh.cells=[4294967296,4294967296]"][..], "mesh.cells"),
            (&["mesh.cells=[9223372036854775807,2]"], "mesh.cells"),
            // the rectangles fit, the four triangles of each do not
            (
                &[
                    "mesh.cells=[4611686018427387904,1]",
                    "mesh.diagonal=crossed",
                ],
                "mesh.cells",
            ),
            (
                &["particles.per_cell=9223372036854775807"],
                "particles.per_cell",
            ),
            (&["particles.per_cell=70000000"], "particles.per_cell"),
            (
                &[lattice, "particles.lattice=[4294967296,4294967296]"],
                "particles.lattice",
            ),
            (
                &[lattice, "particles.lattice=[70000,70000]"],
                "particles.lattice",
            ),
            // 2^7 · [1e6, 40] rectangles, 2^7 · 2^7 · 60² lattice points
            (&[study, "mesh.cells=[1000000,40]"], "convergence.levels"),
            (
                &[study, lattice, "particles.lattice=[4000,4000]"],
                "convergence.levels",
            ),
        ] {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let c = parse_case(p, PULSE, &sets).unwrap();
            let e = validate(p, &c).unwrap_err().to_string();
            assert!(e.contains(&format!("`{key}`")), "{sets:?}: {e}");
        }
        // the same keys at sizes that fit pass
        let sets = [study.to_string(), lattice.to_string()];
        validate(p, &parse_case(p, PULSE, &sets).unwrap()).unwrap();
    }

    #[test]
    fn ordering_defaults_by_mesh_kind_and_hashes_as_before() {
        use crate::app::run::case_hash;
        use crate::linalg::Ordering;
        let p = Path::new("x.toml");
        let gmsh = PULSE.replace(
            "domain = [[0.0, 0.0], [1.0, 1.0]]\ncells = [8, 8]\nperiodic = [\"x\", \"y\"]",
            "file = \"square.msh\"",
        );
        let case = |text: &str, ordering: Option<&str>| {
            let sets: Vec<String> = ordering
                .map(|o| format!("solver.ordering=\"{o}\""))
                .into_iter()
                .collect();
            parse_case(p, text, &sets).unwrap()
        };
        let structured = case(PULSE, None);
        let unstructured = case(&gmsh, None);
        assert!(unstructured.mesh.file.is_some());
        assert_eq!(
            structured.solver.ordering_for(&structured.mesh),
            Ordering::NestedDissection
        );
        assert_eq!(
            unstructured.solver.ordering_for(&unstructured.mesh),
            Ordering::Metis
        );
        for text in [PULSE, gmsh.as_str()] {
            for (o, want) in [
                ("nested-dissection", Ordering::NestedDissection),
                ("metis", Ordering::Metis),
                ("amd", Ordering::Amd),
            ] {
                let c = case(text, Some(o));
                assert_eq!(c.solver.ordering_for(&c.mesh), want);
            }
        }
        // the hash is that of the ordering in effect, absent when geometric: a structured
        // case hashes as before the key existed, with or without it
        assert_eq!(
            case_hash(&case(PULSE, Some("nested-dissection"))),
            case_hash(&structured)
        );
        assert_ne!(
            case_hash(&case(PULSE, Some("metis"))),
            case_hash(&structured)
        );
        // a Gmsh case without the key runs METIS: not the trajectory of one that runs the
        // geometric order (as Gmsh cases did before this default)
        assert_eq!(
            case_hash(&case(&gmsh, Some("metis"))),
            case_hash(&unstructured)
        );
        assert_ne!(
            case_hash(&case(&gmsh, Some("nested-dissection"))),
            case_hash(&unstructured)
        );
    }

    #[test]
    fn parses_and_overrides() {
        let p = Path::new("x.toml");
        let c = parse_case(
            p,
            PULSE,
            &["mesh.cells=[16,16]".into(), "mesh.diagonal=crossed".into()],
        )
        .unwrap();
        assert_eq!(c.mesh.cells, Some([16, 16]));
        assert_eq!(c.mesh.diagonal, Some(Diagonal::Crossed));
        validate(p, &c).unwrap();
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        let text = PULSE.replace("cells = [8, 8]", "cels = [8, 8]");
        let e = parse_case(Path::new("x.toml"), &text, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.toml:5") && e.contains("cels") && e.contains("[mesh]"),
            "{e}"
        );
        assert!(!e.contains('\n'));
    }

    #[test]
    fn bad_values_name_the_key() {
        let p = Path::new("x.toml");
        for (set, key) in [
            ("time.dt=-1.0", "time.dt"),
            ("discretisation.k=4", "discretisation.k"),
            ("mesh.cells=[0,4]", "mesh.cells"),
        ] {
            let c = parse_case(p, PULSE, &[set.into()]).unwrap();
            let e = validate(p, &c).unwrap_err().to_string();
            assert!(e.contains(key), "{e}");
        }
        let e = parse_case(p, PULSE, &["mesh.foo=1".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("foo"), "{e}");
    }
}
