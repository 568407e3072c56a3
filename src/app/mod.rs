//! Application layer: case configuration, run loops, output scheduling, the refinement
//! studies behind the CLI subcommands, case-specific (Rayleigh–Taylor) diagnostics, and all
//! printing: the layers below return what they have to say.

pub mod allocator;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod console;
pub mod diagnostics;
pub mod growth;
pub mod interrupt;
pub mod lock;
pub mod memory;
pub mod output;
pub mod progress;
pub mod run;
pub mod scalar;
pub mod status;
pub mod stokes_study;
pub mod two_phase;

pub use config::{load_case, CaseConfig, ConfigError, LoadedCase, Model};

use crate::flow::FlowError;

/// Errors surfaced to the CLI; `exit_code` maps them to 2 (bad input) or 1 (failed run).
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// Invalid case file or option.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Invalid input that is not part of the case file (output folder, resume folder, ...).
    #[error("{0}")]
    Input(String),
    /// Writing output failed.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// The run failed numerically.
    #[error("run failed: {0}")]
    Flow(#[from] FlowError),
    /// Setting up the discretisation failed.
    #[error("{0}")]
    Setup(String),
    /// Standard output cannot be written (closed or full).
    #[error("{0}")]
    Output(String),
    /// SIGINT / SIGTERM: a checkpoint was written at the given step.
    #[error("interrupted at step {step} (t = {time}); checkpoint written; continue with: pmflow run {case} --resume {dir}")]
    Interrupted {
        /// Last completed step.
        step: usize,
        /// Its time.
        time: f64,
        /// The case file of the run.
        case: String,
        /// Output folder.
        dir: String,
    },
}

impl AppError {
    /// Process exit code: 2 for bad input, 1 for a run that failed.
    pub fn exit_code(&self) -> i32 {
        match self {
            AppError::Config(_) | AppError::Input(_) | AppError::Setup(_) => 2,
            AppError::Io(_) | AppError::Flow(_) | AppError::Output(_) => 1,
            AppError::Interrupted { .. } => i32::from(interrupt::EXIT_INTERRUPTED),
        }
    }
}

/// Options shared by the run-like subcommands.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output folder (default `output/<name>`).
    pub out: Option<std::path::PathBuf>,
    /// Suppress the progress display.
    pub quiet: bool,
    /// Write into a non-empty output folder.
    pub force: bool,
}

impl RunOptions {
    /// The output folder for `config`.
    pub fn out_dir(&self, config: &CaseConfig) -> std::path::PathBuf {
        self.out_dir_named(&config.name)
    }

    /// The output folder of the case named `name`.
    pub fn out_dir_named(&self, name: &str) -> std::path::PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| std::path::Path::new("output").join(name))
    }
}

/// The `diagnostics.csv` columns of a model.
pub fn columns_of(model: Model) -> &'static [&'static str] {
    match model {
        Model::ScalarTransport => &scalar::SCALAR_COLUMNS,
        Model::TwoPhase => &two_phase::TWO_PHASE_COLUMNS,
    }
}
