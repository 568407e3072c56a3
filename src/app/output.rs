//! The output folder of a run (docs/design.md#output-folder): resolved `case.toml`, `diagnostics.csv` (one
//! flushed row per step), `fields.pvd` + `fields/*.vtu`, `particles.pvd` + `particles/*.vtu`,
//! `summary.json`.

use super::lock::{DirLock, LOCK_FILE};
use super::AppError;
use crate::fem::DgField;
use crate::io::{self, CellBlock, CsvLog, CsvValue, DataArray, PvdWriter, VtuPiece};
use crate::mesh::{Mesh, ReferenceCell};
use crate::particles::Particles;
use std::path::{Path, PathBuf};

/// What pmflow itself writes into an output folder: `--force` removes exactly these (and
/// their `.tmp` siblings of an interrupted atomic write) before a fresh run.
pub const PMFLOW_OUTPUTS: [&str; 11] = [
    "case.toml",
    "diagnostics.csv",
    "summary.json",
    "fields.pvd",
    "fields",
    "particles.pvd",
    "particles",
    "checkpoint",
    "png",
    "convergence.csv",
    "bench.json",
];

/// An output folder held by this process (see [`DirLock`]) for the life of the value.
#[derive(Debug)]
pub struct OutputDir {
    /// The folder.
    pub path: PathBuf,
    _lock: DirLock,
}

fn input(msg: String) -> AppError {
    AppError::Input(msg)
}

/// Creates `dir` (and parents) unless it exists; refuses a path that is not a folder.
fn create_folder(dir: &Path) -> Result<(), AppError> {
    if dir.exists() && !dir.is_dir() {
        return Err(input(format!(
            "output path {} exists and is not a folder",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| {
        input(format!(
            "cannot create output folder {}: {e}",
            dir.display()
        ))
    })
}

/// Probes that files can be created in `dir` now, before any computing.
fn probe_writable(dir: &Path) -> Result<(), AppError> {
    let probe = dir.join(".pmflow-write-test");
    std::fs::write(&probe, b"").map_err(|e| {
        input(format!(
            "output folder {} is not writable: {e}",
            dir.display()
        ))
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The entries of `dir` other than the lock file, sorted by name.
fn entries(dir: &Path) -> Result<Vec<String>, AppError> {
    let read = std::fs::read_dir(dir)
        .map_err(|e| input(format!("cannot read output folder {}: {e}", dir.display())))?;
    let mut names: Vec<String> = read
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != LOCK_FILE)
        .collect();
    names.sort();
    Ok(names)
}

fn is_pmflow_output(name: &str) -> bool {
    let base = name.strip_suffix(".tmp").unwrap_or(name);
    PMFLOW_OUTPUTS.contains(&base)
}

impl OutputDir {
    /// The folder of a fresh run: creates and locks it; it must be empty unless `force`.
    /// Nothing is deleted here (see [`OutputDir::clear_previous_outputs`]).
    ///
    /// # Errors
    /// [`AppError::Input`]: a path that is not a folder, a folder that cannot be created or
    /// written, one in use by another process, or a non-empty one without `force`.
    pub fn for_run(dir: &Path, force: bool) -> Result<OutputDir, AppError> {
        create_folder(dir)?;
        let lock = DirLock::acquire(dir)?;
        if !force && !entries(dir)?.is_empty() {
            return Err(input(format!(
                "output folder {} is not empty (use --force to replace pmflow's files in it, or --resume to continue it)",
                dir.display()
            )));
        }
        probe_writable(dir)?;
        Ok(OutputDir {
            path: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// The folder of a run to continue: it must exist; locks it.
    ///
    /// # Errors
    /// [`AppError::Input`]: missing, not a folder, in use, or not writable.
    pub fn for_resume(dir: &Path) -> Result<OutputDir, AppError> {
        if !dir.is_dir() {
            return Err(input(format!(
                "cannot resume from {}: no such folder",
                dir.display()
            )));
        }
        let lock = DirLock::acquire(dir)?;
        probe_writable(dir)?;
        Ok(OutputDir {
            path: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// The folder of a report (`convergence.csv`, `bench.json`): created if absent, locked,
    /// may hold other files.
    ///
    /// # Errors
    /// As [`OutputDir::for_run`], without the emptiness test.
    pub fn for_report(dir: &Path) -> Result<OutputDir, AppError> {
        create_folder(dir)?;
        let lock = DirLock::acquire(dir)?;
        probe_writable(dir)?;
        Ok(OutputDir {
            path: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// Removes the files and folders pmflow writes ([`PMFLOW_OUTPUTS`]) from the folder and
    /// returns the names of the other entries, which are left alone.
    ///
    /// # Errors
    /// [`AppError::Input`] naming the entry that cannot be removed.
    pub fn clear_previous_outputs(&self) -> Result<Vec<String>, AppError> {
        let mut others = Vec::new();
        for name in entries(&self.path)? {
            if !is_pmflow_output(&name) {
                others.push(name);
                continue;
            }
            let p = self.path.join(&name);
            let removed = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            removed.map_err(|e| input(format!("--force: cannot remove {}: {e}", p.display())))?;
        }
        Ok(others)
    }
}

/// Snapshot writers of one run.
pub struct Snapshots {
    dir: PathBuf,
    fields: PvdWriter,
    particles: PvdWriter,
    count: usize,
}

impl Snapshots {
    /// Creates `fields/`, `particles/` and empty collections in `dir`, or reopens existing
    /// collections when `resume` (dropping entries after `time`).
    pub fn open(dir: &Path, resume_from: Option<f64>) -> Result<Self, AppError> {
        for sub in ["fields", "particles"] {
            io::create_dir_all(&dir.join(sub))?;
        }
        let (fields, particles) = match resume_from {
            None => (
                PvdWriter::create(&dir.join("fields.pvd"))?,
                PvdWriter::create(&dir.join("particles.pvd"))?,
            ),
            Some(t) => {
                let open = |name: &str| -> Result<PvdWriter, AppError> {
                    let p = dir.join(name);
                    let mut w = if p.exists() {
                        PvdWriter::open_existing(&p)?
                    } else {
                        PvdWriter::create(&p)?
                    };
                    w.truncate_after(t)?;
                    Ok(w)
                };
                (open("fields.pvd")?, open("particles.pvd")?)
            }
        };
        let count = fields.entries().len();
        Ok(Snapshots {
            dir: dir.to_path_buf(),
            fields,
            particles,
            count,
        })
    }

    /// Writes the mesh fields (`fields/fields_<step>.vtu`, discontinuous: each cell has its own
    /// vertices (three per triangle, four per tetrahedron) and the vertex values of every
    /// field) and the particles with their properties.
    #[allow(clippy::too_many_arguments)]
    pub fn write<const D: usize, C: ReferenceCell<D>>(
        &mut self,
        step: usize,
        time: f64,
        mesh: &Mesh<D, C>,
        cell_fields: &[(&str, &DgField)],
        cell_scalars: &[(&str, &[f64])],
        particles: &Particles<D>,
        particle_props: &[(&str, crate::particles::PropertyId)],
    ) -> Result<(), AppError> {
        let nc = mesh.num_cells();
        let nv = C::NUM_VERTICES;
        let mut points = Vec::with_capacity(nv * nc);
        for cell in &mesh.cells {
            for &v in cell.as_ref() {
                points.push(mesh.vertices[v as usize]);
            }
        }
        let corners = |c: usize| (nv * c) as u32;
        let tris: Vec<[u32; 3]>;
        let tets: Vec<[u32; 4]>;
        let cells = if nv == 3 {
            tris = (0..nc)
                .map(|c| std::array::from_fn(|i| corners(c) + i as u32))
                .collect();
            CellBlock::Triangles(&tris)
        } else {
            tets = (0..nc)
                .map(|c| std::array::from_fn(|i| corners(c) + i as u32))
                .collect();
            CellBlock::Tetrahedra(&tets)
        };
        // vertex values: the first Lagrange nodes are the vertices
        let vertex_values: Vec<(String, usize, Vec<f64>)> = cell_fields
            .iter()
            .map(|(name, f)| {
                let d = f.components;
                let mut v = Vec::with_capacity(nv * nc * d);
                for c in 0..nc {
                    let vals = f.cell(c);
                    if f.degree == 0 {
                        for _ in 0..nv {
                            v.extend_from_slice(&vals[..d]);
                        }
                    } else {
                        v.extend_from_slice(&vals[..nv * d]);
                    }
                }
                (name.to_string(), d, v)
            })
            .collect();
        let name = format!("fields_{step:06}.vtu");
        io::write_vtu(
            &self.dir.join("fields").join(&name),
            &VtuPiece {
                points: &points,
                cells,
                point_data: vertex_values
                    .iter()
                    .map(|(n, d, v)| DataArray::vectors(n, *d, v))
                    .collect(),
                cell_data: cell_scalars
                    .iter()
                    .map(|(n, v)| DataArray::scalars(n, v))
                    .collect(),
            },
        )?;
        self.fields.add(time, &format!("fields/{name}"))?;
        let pname = format!("particles_{step:06}.vtu");
        io::write_vtu(
            &self.dir.join("particles").join(&pname),
            &VtuPiece {
                points: &particles.x,
                cells: CellBlock::Vertices,
                point_data: particle_props
                    .iter()
                    .map(|(n, id)| {
                        DataArray::vectors(n, particles.property_dim(*id), particles.property(*id))
                    })
                    .collect(),
                cell_data: vec![],
            },
        )?;
        self.particles.add(time, &format!("particles/{pname}"))?;
        self.count += 1;
        Ok(())
    }
}

/// Opens `diagnostics.csv` with `header` (fresh, or appending after `resume_step`).
pub fn open_diagnostics(
    dir: &Path,
    header: &[&str],
    resume_step: Option<usize>,
) -> Result<CsvLog, AppError> {
    let path = dir.join("diagnostics.csv");
    Ok(match resume_step {
        None => CsvLog::create(&path, header)?,
        Some(step) => CsvLog::append_existing(&path, header, Some(step as i64))?,
    })
}

/// Shorthand for a float CSV cell.
pub fn f(v: f64) -> CsvValue {
    CsvValue::Float(v)
}
/// Shorthand for an integer CSV cell.
pub fn i(v: usize) -> CsvValue {
    CsvValue::Int(v as i64)
}

/// Checks the log of a run to be resumed at `through_step`: the header is `header`, and rows
/// 1 … `through_step` are there, complete, contiguous and of the right width. Later rows (steps
/// done after the checkpoint) may exist and must at least start with a step number; they are
/// dropped on resume. Returns the reason on failure.
pub fn check_diagnostics(path: &Path, header: &[&str], through_step: usize) -> Result<(), String> {
    let name = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {name} ({e})"))?;
    let mut lines = text.split_inclusive('\n');
    let found = lines.next().unwrap_or("").trim_end();
    if found != header.join(",") {
        return Err(format!("{name} does not have the header of this model"));
    }
    let mut expected = 1usize;
    for (index, line) in lines.enumerate() {
        let lineno = index + 2;
        let complete = line.ends_with('\n');
        let fields: Vec<&str> = line.trim_end().split(',').collect();
        let step: Option<usize> = fields[0].trim().parse().ok();
        if expected <= through_step {
            if !complete || fields.len() != header.len() || step != Some(expected) {
                return Err(format!(
                    "{name}:{lineno}: expected the complete row of step {expected} (rows up to the checkpoint step {through_step} must be contiguous)"
                ));
            }
        } else if complete && step.is_none() {
            return Err(format!(
                "{name}:{lineno}: the first column is not a step number"
            ));
        }
        expected += 1;
    }
    if expected <= through_step {
        return Err(format!(
            "{name} ends at step {} but the checkpoint is at step {through_step}",
            expected - 1
        ));
    }
    Ok(())
}
