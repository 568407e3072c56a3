//! Peak-memory estimate of a case, computed from the sizes of its data structures before
//! anything is allocated, and the refusal of cases that cannot fit in the available memory.
//!
//! The estimate adds, in bytes (all in `f64`, so no product of input sizes can overflow):
//! - a fixed **baseline**: the binary, the C and Rust runtimes, the rayon worker stacks and
//!   the allocator arenas (7 MiB measured for a 2 × 4-cell case);
//! - the **particles**: positions, host cells, properties, the cell-grouping index, the sort
//!   scratch and permutation, and the copies a checkpoint makes (`8 + 8` bytes per value);
//! - the **mesh**, its geometry, the particle locator and the DG fields;
//! - per global system (two-phase: density and momentum projection and HDG Stokes; scalar
//!   transport: one projection): the scatter plan (pattern indices, per-cell positions), the
//!   assembled values, the per-cell condensed matrices and back-substitution records (plus a
//!   measured per-cell residual of the k = 2, 3 projections), and the Cholesky / LDLᵀ factor
//!   (with PETSc: the same factor for a MUMPS set, else PETSc's copy of the matrix, 12 bytes
//!   per entry; the memory of an iterative set's preconditioner is not estimated);
//! - the transient **output** arrays of a field snapshot.
//!
//! The factor fill `nnz(L)` was measured from the real symbolic factorisations (nested
//! dissection, split at the top separator) of the 60 × 240 crossed Rayleigh–Taylor family at
//! 5 × 20 … 80 × 320 cells (1 210 … 614 720 unknowns, `PMFLOW_BENCH_VERBOSE=1 pmflow bench`),
//! and fitted as `nnz(L) = n (a + b log₂ n)`, which matches every measured size within 2 %:
//! projections `a = 7.50, b = 1.523`, Stokes `a = −5.77, b = 4.120`. For other degrees the
//! fill is scaled by the unknowns per facet (the separators' dense blocks grow with them).
//!
//! A `[convergence]` study counts its largest levels that run at once; an HDG Stokes study
//! (`cases/stokes_mms.toml`) its largest level.
//!
//! With glibc's heap kept (see [`super::allocator`]), freed arrays stay resident, so the sum of
//! everything allocated at once is what the peak RSS shows. Measured against `peak_rss_bytes`
//! of `pmflow bench` (3 steps) and of runs: see benches/README.md.

use super::config::{Case3d, CaseConfig, FacetVelocity, GlobalSystem, Layout, Model};
use super::AppError;
use crate::mesh::Diagonal;

/// Bytes of the process before any case data (binary, runtimes, thread stacks, arenas, and
/// in a `petsc` build the linked libraries, [`LINKED_LIBRARY_BYTES`]).
/// The rayon threads' own scratch is not itemised: 1 → 16 threads add 0.7 MB to a 4 × 16-cell
/// bench and 3.5 MB to the coarse case's 125 MB (measured with `RAYON_NUM_THREADS`).
pub const BASELINE_BYTES: f64 = 7.0 * 1024.0 * 1024.0 + LINKED_LIBRARY_BYTES;

/// Resident bytes of the shared libraries a `petsc` build links (PETSc, Open MPI, hypre, MUMPS,
/// OpenBLAS, …), whether or not a case uses them: a 4 × 16-cell bench peaks at 39.5 MB with
/// them and 12.9 MB without (an initialised PETSc adds 16 MB more, not itemised). 0 in the
/// default build.
pub const LINKED_LIBRARY_BYTES: f64 = if cfg!(feature = "petsc") {
    27.0 * 1024.0 * 1024.0
} else {
    0.0
};

/// Fitted factor fill of the projection systems: `nnz(L) / n = a + b log₂ n` (k = 1).
const PROJECTION_FILL: [f64; 2] = [7.50, 1.523];
/// Fitted factor fill of the Stokes system (k = 1).
const STOKES_FILL: [f64; 2] = [-5.77, 4.120];

/// The estimate by part, in bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MemoryEstimate {
    /// Binary, runtimes, thread stacks.
    pub baseline: f64,
    /// Particle arrays, sort scratch and checkpoint copies.
    pub particles: f64,
    /// Mesh, geometry, locator and DG fields.
    pub mesh: f64,
    /// Patterns, assembled values, per-cell condensed matrices of the global systems.
    pub systems: f64,
    /// Sparse factors of the global systems.
    pub factors: f64,
    /// Transient arrays of a snapshot.
    pub output: f64,
}

impl MemoryEstimate {
    /// Sum of the parts in bytes.
    pub fn total(&self) -> f64 {
        self.baseline + self.particles + self.mesh + self.systems + self.factors + self.output
    }

    /// Sum of the parts in bytes, saturated to `u64`.
    pub fn total_bytes(&self) -> u64 {
        to_bytes(self.total())
    }
}

fn to_bytes(v: f64) -> u64 {
    // `as` saturates (and maps NaN to 0, which cannot arise from these sums of products)
    v.max(0.0).ceil() as u64
}

/// Counts of a structured mesh, as `f64`.
struct MeshCounts {
    triangles: f64,
    facets: f64,
    vertices: f64,
}

fn mesh_counts(config: &CaseConfig) -> MeshCounts {
    if let Some(m) = &config.mesh.loaded {
        return MeshCounts {
            triangles: m.num_cells() as f64,
            facets: m.num_facet_indices() as f64,
            vertices: m.num_vertex_indices() as f64,
        };
    }
    match config.mesh.structured() {
        Some(st) => structured_counts(st.cells, st.diagonal, st.periodic),
        None => MeshCounts {
            triangles: 0.0,
            facets: 0.0,
            vertices: 0.0,
        },
    }
}

fn structured_counts(cells: [usize; 2], diagonal: Diagonal, periodic: [bool; 2]) -> MeshCounts {
    let [nx, ny] = cells.map(|n| n as f64);
    let [px, py] = periodic;
    let rectangles = nx * ny;
    let (tri_per_rect, diagonals, centres) = match diagonal {
        Diagonal::Crossed => (4.0, 4.0, 1.0),
        _ => (2.0, 1.0, 0.0),
    };
    let horizontal = nx * if py { ny } else { ny + 1.0 };
    let vertical = ny * if px { nx } else { nx + 1.0 };
    let grid_vertices = (if px { nx } else { nx + 1.0 }) * (if py { ny } else { ny + 1.0 });
    MeshCounts {
        triangles: tri_per_rect * rectangles,
        facets: horizontal + vertical + diagonals * rectangles,
        vertices: grid_vertices + centres * rectangles,
    }
}

/// One condensed global system: `n` unknowns, `d` local (per-cell) unknowns, `m` unknowns per
/// facet, `components` right-hand sides.
struct System {
    n: f64,
    local: f64,
    per_facet: f64,
    fill: [f64; 2],
    /// Per-cell records kept besides the condensed matrix (back substitution etc.), in f64s.
    record: f64,
    /// Further bytes per cell measured but not itemised (see [`PROJECTION_EXTRA_CELL_BYTES`]).
    extra_cell_bytes: f64,
}

/// Bytes per cell of a projection beyond the itemised records, by degree `k = 1, 2, 3`:
/// the residual of the peak RSS of single translating-pulse runs (32² and 64² right cells,
/// 28 lattice particles per cell) over the itemised estimate. The higher-degree local systems
/// (and their factor fill, which grows faster than the facet unknowns) cost more than the
/// per-cell records and the `(k + 1)/2` fill scaling account for.
pub const PROJECTION_EXTRA_CELL_BYTES: [f64; 3] = [0.0, 4000.0, 10000.0];

impl System {
    /// Pattern entries: pairs of local unknowns of one cell; the pairs within one facet are
    /// shared by its two cells.
    fn pattern_nnz(&self, m: &MeshCounts) -> f64 {
        (m.triangles * (self.local * self.local - 3.0 * self.per_facet * self.per_facet)
            + m.facets * self.per_facet * self.per_facet)
            .max(self.n)
    }

    fn factor_nnz(&self, k: usize) -> f64 {
        let n = self.n.max(1.0);
        let scale = (k as f64 + 1.0) / 2.0;
        (n * (self.fill[0] + self.fill[1] * n.log2())).max(n) * scale
    }

    /// (pattern and per-cell bytes, factor bytes) with `backend`: the factor, or PETSc's
    /// AIJ copy of the matrix (values and column indices) for an iterative set.
    fn bytes_with(&self, m: &MeshCounts, k: usize, backend: &crate::linalg::Backend) -> (f64, f64) {
        let (a, f) = self.bytes(m, k);
        if backend.factorises() {
            (a, f)
        } else {
            (a, PETSC_BYTES_PER_ENTRY * self.pattern_nnz(m))
        }
    }

    /// (pattern and per-cell bytes, factor bytes).
    fn bytes(&self, m: &MeshCounts, k: usize) -> (f64, f64) {
        let nnz = self.pattern_nnz(m);
        let d2 = self.local * self.local;
        // col_ptr, diagonal, row_idx (usize), values
        let pattern = 8.0 * self.n * 2.0 + 8.0 * nnz + 8.0 * nnz;
        // per cell: positions (u32), cell dofs (u32), condensed matrix, its right side, record
        let cells = m.triangles * (4.0 * d2 + 4.0 * self.local + 8.0 * d2 + 16.0 * self.local)
            + m.triangles * (8.0 * self.record + self.extra_cell_bytes);
        // factor values and row indices of the supernodes (about one per column and entry
        // of the leading blocks), the split's per-half matrix values, solve vectors
        let l = self.factor_nnz(k);
        let factor = 8.0 * l + 8.0 * 0.25 * l + 8.0 * (0.5 * nnz + self.n) + 8.0 * 8.0 * self.n;
        (pattern + cells, factor)
    }
}

/// The condensed HDG Stokes system of degree `k` (facet velocity CG or DGT, facet pressure).
fn stokes_system(m: &MeshCounts, k: usize, continuous: bool) -> System {
    let kk = k as f64;
    let facet_dofs = kk + 1.0;
    let velocity_n = if continuous {
        2.0 * (m.vertices + (kk - 1.0) * m.facets)
    } else {
        2.0 * facet_dofs * m.facets
    };
    let nf = 3.0 * 3.0 * facet_dofs; // 2 velocity components + pressure per facet node
    let nu = 2.0 * dim_pk(k);
    let nl = nu + dim_pk(k.saturating_sub(1));
    System {
        n: velocity_n + facet_dofs * m.facets,
        local: nf,
        per_facet: 3.0 * facet_dofs,
        fill: STOKES_FILL,
        // back substitution record, element blocks being condensed
        record: nl * nf + nl * nu + nl + nl * nl,
        extra_cell_bytes: 0.0,
    }
}

/// Refuses (exit 2) an HDG Stokes study (`cases/stokes_mms.toml`) whose largest level cannot
/// fit: the levels run one after another, each an `n × n` mesh of the unit square with the
/// Stokes system of degree `k`, its DG fields and the mesh. Returns the estimate.
pub fn ensure_stokes_study_fits(
    sizes: &[usize],
    ks: &[usize],
    diagonal: Diagonal,
    continuous: bool,
) -> Result<u64, AppError> {
    let estimate = estimate_stokes_study_bytes(sizes, ks, diagonal, continuous);
    refuse_beyond_available(estimate, "mesh.cells")?;
    Ok(estimate)
}

/// Estimated peak of an HDG Stokes study, in bytes (see [`ensure_stokes_study_fits`]).
pub fn estimate_stokes_study_bytes(
    sizes: &[usize],
    ks: &[usize],
    diagonal: Diagonal,
    continuous: bool,
) -> u64 {
    let mut peak: f64 = 0.0;
    for &n in sizes {
        let m = structured_counts([n, n], diagonal, [false; 2]);
        for &k in ks {
            let (a, f) = stokes_system(&m, k.clamp(1, 3), continuous).bytes(&m, k.clamp(1, 3));
            let mesh = 16.0 * m.vertices
                + m.triangles * (224.0 + 8.0 * 8.0 * dim_pk(k.clamp(1, 3)))
                + m.facets * 48.0;
            peak = peak.max(a + f + mesh);
        }
    }
    to_bytes(BASELINE_BYTES + peak)
}

fn refuse_beyond_available(estimate: u64, key: &str) -> Result<(), AppError> {
    match available_bytes() {
        Some(available) if estimate > available => Err(AppError::Input(format!(
            "the case needs an estimated {} of memory but {} is available; reduce `{key}`",
            format_bytes(estimate),
            format_bytes(available)
        ))),
        _ => Ok(()),
    }
}

fn dim_pk(k: usize) -> f64 {
    crate::fem::dim_pk(k) as f64
}

/// The estimate by part for one run of `config` (one level of a study).
pub fn estimate(config: &CaseConfig) -> MemoryEstimate {
    let m = mesh_counts(config);
    let k = config.discretisation.k;
    let kk = k as f64;
    let cell_dofs = dim_pk(k);
    let facet_dofs = kk + 1.0;
    let two_phase = config.model == Model::TwoPhase;

    let particles = match config.particles.layout {
        Layout::Lattice => config.particles.lattice.map(|n| n as f64).iter().product(),
        Layout::Random => config.particles.per_cell as f64 * m.triangles,
    };
    // property values per particle and the largest column
    let (values, widest) = if two_phase { (5.0, 2.0) } else { (1.0, 1.0) };
    let columns = 2.0 + values; // x, y and the properties
    let per_particle = 16.0 + 4.0                 // position, host cell
        + 8.0 * values                            // properties
        + 4.0                                     // cell-grouping index
        + 16.0 + 8.0 * widest + 4.0 + 4.0         // sort scratch, permutation, new cells
        + 1.0                                     // escape flags of the advection
        + 16.0 * columns; // checkpoint blocks and their byte buffer
    let particle_bytes = per_particle * particles;

    // mesh: vertices, cells, facets with their cells, geometry and locator per cell; fields
    let fields = if two_phase { 11.0 } else { 3.0 };
    let mesh_bytes = 16.0 * m.vertices
        + m.triangles * (12.0 + 12.0 + 200.0 + 8.0 * fields * cell_dofs)
        + m.facets * 48.0;

    // the projection(s): facet unknowns (k + 1) per facet, 3 (k + 1) per cell
    let projection = System {
        n: facet_dofs * m.facets,
        local: 3.0 * facet_dofs,
        per_facet: facet_dofs,
        fill: PROJECTION_FILL,
        // unit weights, flux samples, back-substitution Y, Z, multiplier
        record: cell_dofs
            + 3.0 * (kk + 2.0)
            + (cell_dofs + 1.0) * 3.0 * facet_dofs
            + 2.0 * (cell_dofs + 1.0),
        extra_cell_bytes: PROJECTION_EXTRA_CELL_BYTES[k.clamp(1, 3) - 1],
    };
    let mut systems = 0.0;
    let mut factors = 0.0;
    let mut add = |s: &System, system: GlobalSystem| {
        let (a, f) = s.bytes_with(&m, k, &config.solver.backend_for(system, 2));
        systems += a;
        factors += f;
    };
    if two_phase {
        add(&projection, GlobalSystem::Density);
        add(&projection, GlobalSystem::Momentum);
        let continuous = config.stokes.facet_velocity == FacetVelocity::Continuous;
        add(&stokes_system(&m, k, continuous), GlobalSystem::Stokes);
    } else {
        add(&projection, GlobalSystem::Density);
    }

    // a field snapshot: discontinuous points, triangles and vertex values, 1 MiB buffer
    let output = m.triangles * (3.0 * 16.0 + 12.0 + 3.0 * 8.0 * 4.0) + 1048576.0;

    MemoryEstimate {
        baseline: BASELINE_BYTES,
        particles: particle_bytes,
        mesh: mesh_bytes,
        systems,
        factors,
        output,
    }
}

/// Estimated peak resident memory of a run of `config`, in bytes (saturating).
pub fn estimate_peak_bytes(config: &CaseConfig) -> u64 {
    estimate(config).total_bytes()
}

/// Estimated peak of the `[convergence]` study of `config`: the runs of a study go to
/// `threads` workers at once, so the `threads` largest levels are counted together (one
/// baseline). Falls back to [`estimate_peak_bytes`] without a `[convergence]` table.
pub fn estimate_study_peak_bytes(config: &CaseConfig, threads: usize) -> u64 {
    let Some(conv) = &config.convergence else {
        return estimate_peak_bytes(config);
    };
    let mut runs: Vec<f64> = Vec::new();
    for (k, level) in conv.runs() {
        let mut c = config.clone();
        c.discretisation.k = k;
        // sizes in f64 (a refined usize could overflow); the estimate only reads them
        let e = match config.refined_sizes(level) {
            Some(r) => {
                c.mesh.cells = r.mesh.cells;
                c.particles.lattice = r.particles.lattice;
                estimate(&c).total() - BASELINE_BYTES
            }
            None => f64::INFINITY,
        };
        runs.push(e);
    }
    runs.sort_by(|a, b| b.total_cmp(a));
    to_bytes(BASELINE_BYTES + runs.iter().take(threads.max(1)).sum::<f64>())
}

/// Memory the process may still use, in bytes: `MemAvailable` of `/proc/meminfo`, lowered to
/// what a cgroup limit leaves (v2 `/sys/fs/cgroup/memory.max` minus `memory.current`, or v1
/// `memory/memory.limit_in_bytes` minus `memory.usage_in_bytes`). `None` when none of them can
/// be read (then nothing is refused).
pub fn available_bytes() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let v2 = (
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    );
    let v1 = (
        read("/sys/fs/cgroup/memory/memory.limit_in_bytes"),
        read("/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    );
    let (limit, usage) = if v2.0.is_some() { v2 } else { v1 };
    available_from(
        read("/proc/meminfo").as_deref(),
        limit.as_deref(),
        usage.as_deref(),
    )
}

/// [`available_bytes`] from the texts of `/proc/meminfo` and of a cgroup's limit and usage
/// files (`"max"` or an absurdly large v1 limit means no limit).
pub fn available_from(
    meminfo: Option<&str>,
    cgroup_limit: Option<&str>,
    cgroup_usage: Option<&str>,
) -> Option<u64> {
    let mem_available = meminfo.and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("MemAvailable:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
            .map(|kb| kb.saturating_mul(1024))
    });
    let number = |s: Option<&str>| s.and_then(|s| s.trim().parse::<u64>().ok());
    let cgroup = number(cgroup_limit)
        .filter(|&limit| limit < 1 << 62)
        .map(|limit| limit.saturating_sub(number(cgroup_usage).unwrap_or(0)));
    match (mem_available, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// `bytes` in GB (10⁹; two decimals, three below 1 GB).
pub fn format_bytes(bytes: u64) -> String {
    let gb = bytes as f64 / 1e9;
    if gb >= 1.0 {
        format!("{gb:.2} GB")
    } else {
        format!("{gb:.3} GB")
    }
}

/// The one-line report of `check`: `estimated peak memory: 1.21 GB (available 22.9 GB)`.
pub fn describe(estimate: u64, available: Option<u64>) -> String {
    match available {
        Some(a) => format!(
            "estimated peak memory: {} (available {})",
            format_bytes(estimate),
            format_bytes(a)
        ),
        None => format!(
            "estimated peak memory: {} (available memory unknown)",
            format_bytes(estimate)
        ),
    }
}

/// Refuses (exit 2) a case whose estimated peak exceeds the available memory; returns the
/// estimate. `study` estimates the `[convergence]` study instead of one run.
pub fn ensure_fits(config: &CaseConfig, study: bool) -> Result<u64, AppError> {
    let estimate = if study {
        estimate_study_peak_bytes(config, rayon::current_num_threads())
    } else {
        estimate_peak_bytes(config)
    };
    let e = self::estimate(config);
    let key = if e.particles > e.systems + e.factors + e.mesh {
        match config.particles.layout {
            Layout::Lattice => "particles.lattice",
            Layout::Random => "particles.per_cell",
        }
    } else if study {
        "convergence.levels` or `mesh.cells"
    } else {
        "mesh.cells"
    };
    refuse_beyond_available(estimate, key)?;
    Ok(estimate)
}

/// What `pmflow check` reports: refuses (exit 2) a case whose run, or whose `[convergence]`
/// study, cannot fit, and otherwise returns the line
/// `estimated peak memory: … (available …)` of the run (and of the study, if any).
pub fn check_report(config: &CaseConfig) -> Result<String, AppError> {
    let run = ensure_fits(config, false)?;
    let mut line = describe(run, available_bytes());
    if config.convergence.is_some() {
        let study = ensure_fits(config, true)?;
        line.push_str(&format!("; convergence study: {}", format_bytes(study)));
    }
    Ok(line)
}

/// Fitted factor fill of the 3D systems (k = 1, tetrahedral boxes, geometric nested
/// dissection): `nnz(L) = c n^{4/3}`, `c` of the projections and of Stokes. Measured with
/// `pmflow bench cases/rayleigh_taylor_3d.toml` (`factor_nonzeros`) on 4 × 4 × 16, 6 × 6 × 24
/// and 8 × 8 × 32 cubes: projections `c` = 6.3, 6.2, 6.4; Stokes 10.1, 10.3, 11.1 (rising
/// slowly, taken above the last). At 12 × 12 × 48 cubes the fit gives 101 M and 201 M
/// entries for the measured 95.7 M and 189.6 M.
const FILL_3D: [f64; 2] = [6.4, 11.5];
/// Bytes per tetrahedron of everything but the particles and the factors (mesh, fields, the
/// three systems' patterns and per-cell condensed matrices and records): the peak RSS of the
/// same benches less the itemised particles, factors and baseline, 37, 35 and 32 kB.
const BYTES_PER_TETRAHEDRON_3D: f64 = 36_000.0;
/// Bytes per stored entry of a PETSc AIJ matrix (value and column index).
const PETSC_BYTES_PER_ENTRY: f64 = 12.0;
/// Entries per row of the 3D systems (k = 1), for PETSc's copy of a matrix: a projection's
/// facet unknown couples to the 7 facets of its two tetrahedra (3 unknowns each); Stokes is
/// a mix of facet-pressure rows (facets and vertices of two tetrahedra) and vertex-velocity
/// rows (the tetrahedra around a vertex), about 45 on average.
const ENTRIES_PER_ROW_3D: [f64; 2] = [21.0, 45.0];

/// The estimate by part for a run of a 3D two-phase case (k = 1 fits; higher degrees scale
/// the per-cell bytes by `dim P_k` squared and the fill by the facet unknowns).
pub fn estimate_3d(case: &Case3d) -> MemoryEstimate {
    let c = case.mesh.cells.map(|n| n as f64);
    let tets = 6.0 * c[0] * c[1] * c[2];
    let k = case.discretisation.k as f64;
    let cell_scale = ((k + 1.0) * (k + 2.0) * (k + 3.0) / 24.0).powi(2);
    let facet_scale = (k + 1.0) * (k + 2.0) / 6.0;
    let particles = match case.particles.layout {
        Layout::Lattice => case.particles.lattice.map(|n| n as f64).iter().product(),
        Layout::Random => case.particles.per_cell as f64 * tets,
    };
    // position, cell, ρ, u, δu, index, sort scratch, permutation, checkpoint blocks
    let values = 7.0;
    let per_particle =
        24.0 + 4.0 + 8.0 * values + 4.0 + 24.0 + 24.0 + 8.0 + 1.0 + 16.0 * (3.0 + values);
    // facets ≈ 2 per tetrahedron, vertices ≈ 1 per cube; the projections have 3 unknowns
    // per facet (k = 1), Stokes as many facet pressures and 3 velocity components per vertex
    let facets = 2.0 * tets;
    let n_projection = 3.0 * facet_scale * facets;
    let n_stokes = 3.0 * facet_scale * facets + 3.0 * tets / 6.0;
    let fill = |c: f64, n: f64| c * n.powf(4.0 / 3.0) * facet_scale;
    // values, row indices of the supernodes, solve workspace; or PETSc's copy of the matrix
    let system_bytes = |system: GlobalSystem, c: f64, n: f64, per_row: f64| {
        if case.solver.backend_for(system, 3).factorises() {
            8.0 * 1.25 * fill(c, n)
        } else {
            PETSC_BYTES_PER_ENTRY * per_row * facet_scale * n
        }
    };
    let [per_projection_row, per_stokes_row] = ENTRIES_PER_ROW_3D;
    let factors = system_bytes(
        GlobalSystem::Density,
        FILL_3D[0],
        n_projection,
        per_projection_row,
    ) + system_bytes(
        GlobalSystem::Momentum,
        FILL_3D[0],
        n_projection,
        per_projection_row,
    ) + system_bytes(GlobalSystem::Stokes, FILL_3D[1], n_stokes, per_stokes_row);
    MemoryEstimate {
        baseline: BASELINE_BYTES,
        particles: per_particle * particles,
        // the mesh and the fields are in the per-tetrahedron bytes of `systems`
        mesh: 0.0,
        systems: BYTES_PER_TETRAHEDRON_3D * cell_scale * tets,
        factors,
        output: tets * (4.0 * 24.0 + 16.0 + 4.0 * 8.0 * 5.0) + 1048576.0,
    }
}

/// Refuses (exit 2) a 3D two-phase case whose estimated peak exceeds the available memory;
/// returns the estimate.
pub fn ensure_fits_3d(case: &Case3d) -> Result<u64, AppError> {
    let e = estimate_3d(case);
    let key = if e.particles > e.systems + e.factors {
        match case.particles.layout {
            Layout::Lattice => "particles.lattice",
            Layout::Random => "particles.per_cell",
        }
    } else {
        "mesh.cells"
    };
    let estimate = e.total_bytes();
    refuse_beyond_available(estimate, key)?;
    Ok(estimate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::config::parse_case;
    use std::path::Path;

    fn case(file: &str, sets: &[&str]) -> CaseConfig {
        let text =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(file)).unwrap();
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        parse_case(Path::new(file), &text, &sets).unwrap()
    }

    #[test]
    fn unknown_counts_match_the_solver() {
        // 60 × 240 crossed, periodic in x: the unknowns pmflow bench reports
        let c = case("cases/rayleigh_taylor.toml", &[]);
        let m = mesh_counts(&c);
        assert_eq!(m.triangles, 57600.0);
        assert_eq!(2.0 * m.facets, 172920.0);
        assert_eq!(2.0 * m.vertices + 2.0 * m.facets, 230640.0);
    }

    #[test]
    fn huge_sizes_saturate_instead_of_wrapping() {
        let c = case(
            "cases/rayleigh_taylor.toml",
            &["mesh.cells=[4294967296,4294967296]"],
        );
        assert_eq!(estimate_peak_bytes(&c), u64::MAX);
        let c = case("cases/pulse.toml", &["mesh.cells=[5000,5000]"]);
        assert!(estimate_study_peak_bytes(&c, 2) > 1 << 40);
    }

    #[test]
    fn stokes_study_estimate_matches_the_measured_peaks() {
        // pmflow convergence cases/stokes_mms.toml --set mesh.cells=[128] --set
        // discretisation.k=K: peak RSS 0.396 / 1.193 / 2.473 GB for K = 1 / 2 / 3
        for (k, measured) in [(1, 0.396e9), (2, 1.193e9), (3, 2.473e9)] {
            let e = estimate_stokes_study_bytes(&[128], &[k], Diagonal::Right, true) as f64;
            assert!((1.0..1.5).contains(&(e / measured)), "k = {k}: {e:.3e}");
        }
        let huge = estimate_stokes_study_bytes(&[4, 1 << 40], &[1], Diagonal::Right, true);
        assert!(huge > 1 << 50);
    }

    #[test]
    fn estimate_3d_covers_the_measured_peaks() {
        // pmflow bench cases/rayleigh_taylor_3d.toml --set mesh.cells=[…]: peak RSS
        // 0.126 / 0.477 / 1.302 / 5.335 GB on 4×4×16 / 6×6×24 / 8×8×32 / 12×12×48 cubes
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/rayleigh_taylor_3d.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, measured) in [(4, 0.126e9), (6, 0.477e9), (8, 1.302e9), (12, 5.335e9)] {
            let sets = vec![format!("mesh.cells=[{n},{n},{}]", 4 * n)];
            let case = crate::app::config::load_case_3d(&path, &text, &sets)
                .unwrap()
                .unwrap();
            let e = estimate_3d(&case).total();
            assert!((0.95..1.25).contains(&(e / measured)), "{n}: {e:.3e}");
        }
    }

    /// With PETSc the MUMPS sets count the factors as faer's do; an iterative set counts
    /// PETSc's matrix copy instead. The measured run: 16 × 16 × 64 cubes with GAMG density,
    /// MUMPS momentum and the field-split Stokes peaked at 8 595 MiB (docs/design.md); the
    /// estimate leaves out the preconditioners, so it may lie below by their share.
    #[test]
    fn petsc_iterative_sets_count_no_factor() {
        use crate::app::config::BackendName;
        use crate::linalg::{PETSC_DIRECT_OPTIONS, PETSC_FIELDSPLIT_OPTIONS};
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/rayleigh_taylor_3d.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let sets = vec!["mesh.cells=[16,16,64]".to_string()];
        let faer = crate::app::config::load_case_3d(&path, &text, &sets)
            .unwrap()
            .unwrap();
        let mut mumps = faer.clone();
        mumps.solver.backend = BackendName::Petsc;
        assert_eq!(estimate_3d(&mumps).total(), estimate_3d(&faer).total());
        mumps.solver.petsc_options.momentum = Some(PETSC_DIRECT_OPTIONS.into());
        assert_eq!(estimate_3d(&mumps).total(), estimate_3d(&faer).total());
        let mut mixed = mumps.clone();
        mixed.solver.petsc_options.density = Some("-ksp_type cg -pc_type gamg".into());
        mixed.solver.petsc_options.stokes = Some(PETSC_FIELDSPLIT_OPTIONS.into());
        let e = estimate_3d(&mixed).total();
        println!("faer {:.3e} mixed {e:.3e}", estimate_3d(&faer).total());
        let measured = 8595.0 * 1048576.0;
        assert!((0.8..1.1).contains(&(e / measured)), "{e:.3e}");
        // the 2D seed case: the same rule
        let c = case("cases/rayleigh_taylor.toml", &[]);
        let mut iterative = c.clone();
        iterative.solver.backend = BackendName::Petsc;
        assert_eq!(estimate_peak_bytes(&iterative), estimate_peak_bytes(&c));
        iterative.solver.petsc_options.density = Some("-ksp_type cg -pc_type hypre".into());
        assert!(estimate(&iterative).factors < estimate(&c).factors);
    }

    #[test]
    fn available_memory_respects_a_cgroup_limit() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n";
        let host = 20_000_000 * 1024;
        assert_eq!(available_from(Some(meminfo), None, None), Some(host));
        // v2 without a limit, v1's "unlimited"
        assert_eq!(
            available_from(Some(meminfo), Some("max\n"), Some("5")),
            Some(host)
        );
        let v1_unlimited = "9223372036854771712\n";
        assert_eq!(
            available_from(Some(meminfo), Some(v1_unlimited), None),
            Some(host)
        );
        // a 4 GiB limit with 1 GiB in use leaves 3 GiB
        let (limit, usage) = ((4u64 << 30).to_string(), (1u64 << 30).to_string());
        assert_eq!(
            available_from(Some(meminfo), Some(&limit), Some(&usage)),
            Some(3 << 30)
        );
        assert_eq!(available_from(None, Some(&limit), None), Some(4 << 30));
        assert_eq!(available_from(None, None, None), None);
        assert_eq!(available_from(Some("garbage"), None, None), None);
    }

    #[test]
    fn the_estimate_grows_with_the_case() {
        let small = estimate_peak_bytes(&case("cases/rayleigh_taylor_coarse.toml", &[]));
        let seed = estimate_peak_bytes(&case("cases/rayleigh_taylor.toml", &[]));
        let more = estimate_peak_bytes(&case(
            "cases/rayleigh_taylor.toml",
            &["particles.per_cell=40"],
        ));
        assert!(small < seed && seed < more, "{small} {seed} {more}");
    }
}
