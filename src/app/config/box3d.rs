//! Case files on a 3D box (docs/design.md#case-file-keys): a `[mesh]` whose `domain` corners
//! or `cells` have three entries is the structured box of `mesh::cuboid` (6 tetrahedra per
//! cube, sides `mesh::BOX_SIDES`). Only the scalar-transport refinement study runs on it, so
//! [`Case3d`] holds the tables of that study; the keys that only make sense in 2D (`diagonal`,
//! `file`, the two-phase tables) are refused by name, never ignored. 2D case files never reach
//! this module: [`mesh_dimension`] sends them to the 2D schema unchanged.

use super::validate::{check_box, check_seeding, fail, Check, KeyError};
use super::{
    parse_with_overrides, ConfigError, ConvergenceConfig, DiscretisationConfig, InitialScalar,
    Integrator, Layout, Model, OutputConfig, ProjectionConfig, SolverConfig, TimeConfig,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Largest accepted number of tetrahedra of a 3D box (6 per cube): the 3D factorisations are
/// direct, so this bounds a run far below [`super::MAX_RECTANGLES`].
pub const MAX_TETRAHEDRA: usize = 3_000_000;

/// The dimension of a case from its `[mesh]` table: 3 when a `domain` corner has three
/// entries, or (`cells_per_direction`: `cells` is `[nx, ny, nz]`, not a list of levels) when
/// `cells` has three entries; 2 otherwise (also when the text is not a table at all).
pub fn mesh_dimension(table: &toml::Table, cells_per_direction: bool) -> usize {
    let Some(mesh) = table.get("mesh").and_then(|m| m.as_table()) else {
        return 2;
    };
    let three = |v: &toml::Value| v.as_array().is_some_and(|a| a.len() == 3);
    let domain = mesh
        .get("domain")
        .and_then(|d| d.as_array())
        .is_some_and(|corners| corners.iter().any(three));
    let cells = cells_per_direction && mesh.get("cells").is_some_and(three);
    if domain || cells {
        3
    } else {
        2
    }
}

/// The case text with its overrides applied, as a TOML table; `None` when the text or an
/// override does not parse (the 2D schema then reports the error exactly as before).
pub fn raw_table(text: &str, overrides: &[String]) -> Option<toml::Table> {
    parse_with_overrides::<toml::Table>(Path::new(""), text, overrides).ok()
}

/// Refuses the `[mesh]` keys a 3D box has no use for, and a `domain` or `cells` of the wrong
/// shape (`cells` only with `cells_per_direction`), naming the key.
pub fn check_box_shape(table: &toml::Table, cells_per_direction: bool) -> Check {
    let Some(mesh) = table.get("mesh").and_then(|m| m.as_table()) else {
        return fail("mesh", "is required");
    };
    if mesh.contains_key("file") {
        return fail(
            "mesh.file",
            "cannot be combined with a 3D mesh.domain (a 3D case is the structured box of \
             mesh.domain and mesh.cells)",
        );
    }
    if mesh.contains_key("diagonal") {
        return fail(
            "mesh.diagonal",
            "does not apply to a 3D box (every cube is split into the same 6 tetrahedra)",
        );
    }
    let corner = |v: &toml::Value| v.as_array().is_some_and(|a| a.len() == 3);
    match mesh.get("domain").and_then(|d| d.as_array()) {
        Some(corners) if corners.len() == 2 && corners.iter().all(corner) => {}
        Some(_) => {
            return fail(
                "mesh.domain",
                format!(
                    "a 3D box is [[x0, y0, z0], [x1, y1, z1]], got {}",
                    mesh["domain"]
                ),
            )
        }
        None => return fail("mesh.domain", "is required: [[x0, y0, z0], [x1, y1, z1]]"),
    }
    if cells_per_direction {
        match mesh.get("cells") {
            Some(c) if corner(c) => {}
            Some(c) => {
                return fail(
                    "mesh.cells",
                    format!("a 3D box has cubes per direction [nx, ny, nz], got {c}"),
                )
            }
            None => return fail("mesh.cells", "is required: [nx, ny, nz]"),
        }
    }
    Ok(())
}

/// A coordinate direction of a 3D box.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoxAxis {
    /// x (sides `left`, `right`)
    X,
    /// y (sides `front`, `back`)
    Y,
    /// z (sides `bottom`, `top`)
    Z,
}

/// `[mesh]` of a 3D case: the box `domain` split into `cells` cubes of 6 tetrahedra.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxMeshConfig {
    /// `[[x0, y0, z0], [x1, y1, z1]]`.
    pub domain: [[f64; 3]; 2],
    /// Cubes per direction `[nx, ny, nz]`.
    pub cells: [usize; 3],
    /// Periodic directions, any of `"x"`, `"y"`, `"z"`.
    #[serde(default)]
    pub periodic: Vec<BoxAxis>,
}

impl BoxMeshConfig {
    /// Periodic flags `[x, y, z]`.
    pub fn periodic_flags(&self) -> [bool; 3] {
        [BoxAxis::X, BoxAxis::Y, BoxAxis::Z].map(|a| self.periodic.contains(&a))
    }

    /// Number of tetrahedra; `None` when the product overflows.
    pub fn num_tetrahedra(&self) -> Option<usize> {
        self.cells.iter().try_fold(6usize, |n, &c| n.checked_mul(c))
    }

    /// A valid box whose cells the coordinates resolve, at most [`MAX_TETRAHEDRA`].
    pub fn validate(&self) -> Check {
        check_box(self.domain, self.cells, MAX_TETRAHEDRA / 6, "cubes")
    }

    /// Builds the mesh (`mesh::cuboid`).
    pub fn build(
        &self,
    ) -> Result<crate::mesh::Mesh<3, crate::mesh::Tetrahedron>, crate::mesh::MeshError> {
        crate::mesh::cuboid(self.domain, self.cells, self.periodic_flags())
    }
}

/// `[particles]` of a 3D case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxParticlesConfig {
    /// Seeding layout (default `random`, as in 2D).
    #[serde(default = "super::default_layout")]
    pub layout: Layout,
    /// Lattice points per direction (`layout = "lattice"`; default `[20, 20, 20]`).
    #[serde(default = "default_lattice")]
    pub lattice: [usize; 3],
    /// Particles per cell (`layout = "random"`; default 20).
    #[serde(default = "super::default_per_cell")]
    pub per_cell: usize,
    /// RNG seed.
    #[serde(default = "super::default_seed")]
    pub seed: u64,
    /// Time integrator (default `rk3`).
    #[serde(default = "super::default_integrator")]
    pub advection: Integrator,
}

fn default_lattice() -> [usize; 3] {
    [20; 3]
}

impl Default for BoxParticlesConfig {
    fn default() -> Self {
        BoxParticlesConfig {
            layout: super::default_layout(),
            lattice: default_lattice(),
            per_cell: super::default_per_cell(),
            seed: super::default_seed(),
            advection: super::default_integrator(),
        }
    }
}

/// `[transport]` of a 3D case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxTransportConfig {
    /// Constant advective velocity `a = [ax, ay, az]`.
    pub velocity: [f64; 3],
    /// Initial field: `sine_pulse` is `sin(2πx/L_x) sin(2πy/L_y) sin(2πz/L_z)`.
    #[serde(default = "super::default_initial")]
    pub initial: InitialScalar,
}

/// A scalar-transport case on a 3D box (`cases/pulse_3d.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case3d {
    /// Case name; default output folder `output/<name>`.
    pub name: String,
    /// Model: `scalar_transport` (3D two-phase runs are not available yet).
    #[serde(default)]
    pub model: Model,
    /// Mesh.
    pub mesh: BoxMeshConfig,
    /// Discretisation.
    #[serde(default)]
    pub discretisation: DiscretisationConfig,
    /// PDE-constrained projection parameters.
    #[serde(default)]
    pub projection: ProjectionConfig,
    /// Particles.
    #[serde(default)]
    pub particles: BoxParticlesConfig,
    /// Time stepping.
    pub time: TimeConfig,
    /// Scalar transport set-up.
    pub transport: BoxTransportConfig,
    /// Refinement study (`pmflow convergence`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convergence: Option<ConvergenceConfig>,
    /// Global linear solvers.
    #[serde(default)]
    pub solver: SolverConfig,
    /// Output.
    #[serde(default)]
    pub output: OutputConfig,
}

/// The tables and keys of 2D cases a 3D case refuses, with the reason.
const TWO_D_ONLY: [(&str, &str); 8] = [
    ("fluid", "3D two-phase runs are not available yet"),
    ("interface", "3D two-phase runs are not available yet"),
    ("initial", "3D two-phase runs are not available yet"),
    ("two_phase", "3D two-phase runs are not available yet"),
    ("stokes", "3D two-phase runs are not available yet"),
    ("boundaries", "3D two-phase runs are not available yet"),
    (
        "particles.min_per_cell",
        "population control is for 2D model = \"two_phase\"",
    ),
    (
        "particles.max_per_cell",
        "population control is for 2D model = \"two_phase\"",
    ),
];

impl Case3d {
    /// The mesh and particle sizes of refinement level `level` (`mesh.cells` and
    /// `particles.lattice` times `2^level`, `time.dt` over `2^level`); `None` on overflow.
    pub fn refined(&self, k: usize, level: usize) -> Option<Case3d> {
        let s = u32::try_from(level)
            .ok()
            .and_then(|l| 1usize.checked_shl(l))?;
        let mut c = self.clone();
        c.discretisation.k = k;
        for (dst, src) in c.mesh.cells.iter_mut().zip(self.mesh.cells) {
            *dst = src.checked_mul(s)?;
        }
        for (dst, src) in c.particles.lattice.iter_mut().zip(self.particles.lattice) {
            *dst = src.checked_mul(s)?;
        }
        c.time.dt = self.time.dt / s as f64;
        Some(c)
    }

    /// Number of particles the seeding creates; `None` on overflow or beyond
    /// [`super::MAX_PARTICLES`].
    pub fn num_particles(&self) -> Option<usize> {
        let n = match self.particles.layout {
            Layout::Lattice => self
                .particles
                .lattice
                .iter()
                .try_fold(1usize, |n, &c| n.checked_mul(c)),
            Layout::Random => self
                .mesh
                .num_tetrahedra()
                .and_then(|t| t.checked_mul(self.particles.per_cell)),
        }?;
        (n <= super::MAX_PARTICLES).then_some(n)
    }

    /// Every table's checks; the error names the key.
    pub fn validate(&self) -> Check {
        super::check_name(&self.name).map_err(|message| KeyError::new("name", message))?;
        if self.model == Model::TwoPhase {
            return fail(
                "model",
                "3D two-phase runs are not available yet (a 3D mesh runs model = \
                 \"scalar_transport\")",
            );
        }
        self.mesh.validate()?;
        self.discretisation.validate()?;
        self.projection.validate()?;
        let p = &self.particles;
        let lattice = (p.lattice.contains(&0), format!("{:?}", p.lattice));
        check_seeding(
            p.layout,
            lattice,
            p.per_cell,
            self.num_particles().is_some(),
        )?;
        self.time.validate()?;
        if !self.transport.velocity.iter().all(|v| v.is_finite()) {
            return fail(
                "transport.velocity",
                format!("must be finite, got {:?}", self.transport.velocity),
            );
        }
        if let Some(conv) = &self.convergence {
            conv.validate_levels()?;
            let finest = self.refined(1, conv.levels - 1);
            let fits = finest
                .as_ref()
                .is_some_and(|f| f.mesh.num_tetrahedra().is_some_and(|t| t <= MAX_TETRAHEDRA));
            if !fits {
                return fail(
                    "convergence.levels",
                    format!(
                        "{} levels refine mesh.cells = {:?} beyond {MAX_TETRAHEDRA} tetrahedra",
                        conv.levels, self.mesh.cells
                    ),
                );
            }
            if finest.as_ref().and_then(Case3d::num_particles).is_none() {
                return fail(
                    "convergence.levels",
                    format!("{} levels refine the particles too far", conv.levels),
                );
            }
        }
        self.solver.validate()
    }
}

/// Refuses the keys of 2D cases present in the table of a 3D case.
fn refuse_two_d_keys(table: &toml::Table) -> Check {
    for (key, why) in TWO_D_ONLY {
        let present = match key.split_once('.') {
            Some((t, k)) => table
                .get(t)
                .and_then(|v| v.as_table())
                .is_some_and(|t| t.contains_key(k)),
            None => table.contains_key(key),
        };
        if present {
            return fail(key, format!("does not apply to a 3D case: {why}"));
        }
    }
    if table.get("model").and_then(|m| m.as_str()) == Some("two_phase") {
        return fail(
            "model",
            "3D two-phase runs are not available yet (a 3D mesh runs model = \
             \"scalar_transport\")",
        );
    }
    Ok(())
}

/// Reads a case as a 3D case: `None` when its `[mesh]` is 2D (then [`super::load_case`]
/// applies, unchanged); otherwise the parsed, overridden and validated case.
pub fn load_case_3d(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<Option<Case3d>, ConfigError> {
    let Some(table) = raw_table(text, overrides) else {
        return Ok(None);
    };
    if mesh_dimension(&table, true) != 3 {
        return Ok(None);
    }
    refuse_two_d_keys(&table)
        .and_then(|()| check_box_shape(&table, true))
        .map_err(|e| e.in_file(path))?;
    let c: Case3d = parse_with_overrides(path, text, overrides)?;
    c.validate().map_err(|e| e.in_file(path))?;
    Ok(Some(c))
}
