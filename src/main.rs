//! The `pmflow` command line: parses arguments, calls the `app` layer, maps errors to exit
//! codes (0 success, 1 failed run, 2 invalid input) and prints one-line messages.

use clap::{Parser, Subcommand};
use pmflow::app::{self, AppError, Model, RunOptions};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "pmflow",
    version,
    about = "Particle–mesh simulation of incompressible two-phase flow (PDE-constrained HDG projection + HDG Stokes)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case and write its output folder.
    Run {
        /// Case file (TOML).
        case: PathBuf,
        /// Output folder (default output/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a case key: --set mesh.cells=[16,64].
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Continue the run in this output folder from its checkpoint.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output folder.
        #[arg(long)]
        force: bool,
    },
    /// Refinement study (prints a table, writes DIR/convergence.csv).
    Convergence {
        /// Case file with a [convergence] table.
        case: PathBuf,
        /// Output folder (default output/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a case key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Benchmark: N timed steps after a warm-up step; writes DIR/bench.json.
    Bench {
        /// Two-phase case file.
        case: PathBuf,
        /// Timed steps.
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// Override a case key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder for bench.json (default output/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a case file and print the resolved configuration.
    Check {
        /// Case file.
        case: PathBuf,
        /// Override a case key.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Report on a running or finished run: step, time, mass drift, rate, ETA, alive or not.
    Status {
        /// Output folder of the run.
        dir: PathBuf,
    },
}

/// Largest length of an error message (one line).
const MAX_MESSAGE: usize = 300;

/// `text` on one line of at most [`MAX_MESSAGE`] characters.
fn one_line(text: &str) -> String {
    let flat: String = text
        .split(['\n', '\r'])
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    if flat.chars().count() <= MAX_MESSAGE {
        flat
    } else {
        let mut cut: String = flat.chars().take(MAX_MESSAGE - 1).collect();
        cut.push('…');
        cut
    }
}

fn main() -> ExitCode {
    app::allocator::keep_freed_memory();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    app::interrupt::install();
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let text = e.to_string();
            let line = one_line(&if matches!(e, AppError::Interrupted { .. }) {
                text
            } else {
                format!("error: {text}")
            });
            let _ = writeln!(std::io::stderr(), "{line}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// The text of a case file, read once (a missing file is an input error naming it).
fn read_case(case: &std::path::Path) -> Result<String, AppError> {
    std::fs::read_to_string(case).map_err(|e| {
        AppError::Config(app::ConfigError::Read {
            path: case.to_path_buf(),
            reason: e.to_string(),
        })
    })
}

fn dispatch(command: Command) -> Result<(), AppError> {
    match command {
        Command::Check { case, set } => {
            let text = read_case(&case)?;
            let cube = if app::stokes_study::is_stokes_study(&text) {
                app::stokes_study::parse_cube_study(&case, &text, &set)?
            } else {
                None
            };
            let (resolved, memory) = if let Some(study) = cube {
                (
                    toml::to_string(&study).expect("serialisable"),
                    String::new(),
                )
            } else if app::stokes_study::is_stokes_study(&text) {
                let study = app::stokes_study::parse_study(&case, &text, &set)?;
                let estimate = app::stokes_study::ensure_fits(&study)?;
                let memory = app::memory::describe(estimate, app::memory::available_bytes());
                (toml::to_string(&study).expect("serialisable"), memory)
            } else if let Some(c) = app::config::load_case_3d(&case, &text, &set)? {
                let memory = if c.model == Model::TwoPhase {
                    let estimate = app::memory::ensure_fits_3d(&c)?;
                    app::memory::describe(estimate, app::memory::available_bytes())
                } else {
                    String::new()
                };
                (toml::to_string(&c).expect("serialisable"), memory)
            } else {
                let loaded = app::load_case(&case, &set)?;
                let memory = app::memory::check_report(&loaded.config)?;
                (
                    toml::to_string(&loaded.config).expect("serialisable"),
                    memory,
                )
            };
            app::console::print(&resolved)?;
            if !memory.is_empty() {
                app::console::warn(&memory);
            }
            Ok(())
        }
        Command::Status { dir } => {
            let report = app::status::status(&dir)?;
            app::console::print(&report)
        }
        Command::Run {
            case,
            out,
            set,
            resume,
            quiet,
            force,
        } => {
            let text = read_case(&case)?;
            if app::stokes_study::is_stokes_study(&text) {
                return Err(AppError::Input(format!(
                    "{} is a refinement study (HDG Stokes manufactured solutions), not a run: use pmflow convergence {}",
                    case.display(),
                    case.display()
                )));
            }
            let opts = RunOptions { out, quiet, force };
            if let Some(c) = app::config::load_case_3d(&case, &text, &set)? {
                if c.model != Model::TwoPhase {
                    return Err(AppError::Input(format!(
                        "{}: a 3D scalar-transport case is a refinement study, not a run: use pmflow convergence {}",
                        case.display(),
                        case.display()
                    )));
                }
                app::memory::ensure_fits_3d(&c)?;
                app::two_phase::run_two_phase_3d(&case, &c, &opts, resume.as_deref())?;
                return Ok(());
            }
            let loaded = app::load_case(&case, &set)?;
            app::memory::ensure_fits(&loaded.config, false)?;
            match loaded.config.model {
                Model::ScalarTransport => {
                    app::scalar::run_scalar(&case, &loaded.config, &opts, resume.as_deref())?;
                }
                Model::TwoPhase => {
                    app::two_phase::run_two_phase(&case, &loaded.config, &opts, resume.as_deref())?;
                }
            }
            Ok(())
        }
        Command::Bench {
            case,
            steps,
            set,
            out,
        } => {
            let opts = RunOptions {
                out,
                ..Default::default()
            };
            if let Some(c) = app::config::load_case_3d(&case, &read_case(&case)?, &set)? {
                let dir = app::output::OutputDir::for_report(&opts.out_dir_named(&c.name))?;
                app::bench::bench_3d(&c, steps, &dir.path)?;
                return Ok(());
            }
            let loaded = app::load_case(&case, &set)?;
            app::memory::ensure_fits(&loaded.config, false)?;
            let dir = app::output::OutputDir::for_report(&opts.out_dir(&loaded.config))?;
            app::bench::bench(&loaded.config, steps, &dir.path)?;
            Ok(())
        }
        Command::Convergence { case, out, set } => {
            let text = read_case(&case)?;
            if app::stokes_study::is_stokes_study(&text) {
                match app::stokes_study::parse_cube_study(&case, &text, &set)? {
                    Some(c) => app::stokes_study::cube_convergence(&case, &c, out)?,
                    None => app::stokes_study::stokes_convergence(&case, &text, &set, out)?,
                };
                return Ok(());
            }
            if let Some(c) = app::config::load_case_3d(&case, &text, &set)? {
                let dir_path = out.unwrap_or_else(|| PathBuf::from("output").join(&c.name));
                let dir = app::output::OutputDir::for_report(&dir_path)?;
                let rows = app::scalar::convergence_scalar_3d(&c, |rows| {
                    app::scalar::write_convergence_csv(&dir.path, rows)
                })?;
                return print_scalar_table(&dir.path, &rows);
            }
            let loaded = app::load_case(&case, &set)?;
            app::memory::ensure_fits(&loaded.config, true)?;
            let opts = RunOptions {
                out,
                quiet: false,
                force: true,
            };
            let dir = app::output::OutputDir::for_report(&opts.out_dir(&loaded.config))?;
            let rows = app::scalar::convergence_scalar(&loaded.config, |rows| {
                app::scalar::write_convergence_csv(&dir.path, rows)
            })?;
            print_scalar_table(&dir.path, &rows)
        }
    }
}

/// Writes `convergence.csv` of a scalar study once more and prints its table.
fn print_scalar_table(
    dir: &std::path::Path,
    rows: &[app::scalar::ConvergenceRow],
) -> Result<(), AppError> {
    {
        let mut table = format!(
            "{:>2} {:>7} {:>9} {:>9} {:>10} {:>6} {:>10} {:>10} {:>8}\n",
            "k", "cells", "dt", "particles", "L2 error", "rate", "eq.(14)", "mass err", "wall s"
        );
        for r in rows {
            let rate = if r.rate.is_nan() {
                "–".to_string()
            } else {
                format!("{:.2}", r.rate)
            };
            table.push_str(&format!(
                "{:>2} {:>7} {:>9.5} {:>9} {:>10.3e} {:>6} {:>10.1e} {:>10.1e} {:>8.2}\n",
                r.k,
                r.cells,
                r.dt,
                r.particles,
                r.l2_error,
                rate,
                r.local_mass_residual,
                r.global_mass_error,
                r.wall_s
            ));
        }
        app::scalar::write_convergence_csv(dir, rows)?;
        table.push_str(&format!(
            "wrote {}\n",
            dir.join("convergence.csv").display()
        ));
        // the table is a view: the results are in convergence.csv even if stdout is closed
        let _ = app::console::print(&table);
        Ok(())
    }
}
