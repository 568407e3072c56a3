//! `pmflow status DIR`: what a running or finished run is doing, read from its output folder
//! (`case.toml`, `diagnostics.csv`, the folder's lock) without disturbing it.

use super::config::TimeConfig;

/// The part of a run's `case.toml` the status needs, in any dimension and model.
#[derive(serde::Deserialize)]
struct RunCaseHead {
    name: String,
    time: TimeConfig,
}
use super::AppError;
use std::fmt::Write as _;
use std::path::Path;

/// Rows used for the rate: the last this many steps (or all there are).
const RATE_WINDOW: usize = 50;

/// One parsed row: step, time, mass_rel_change, local_mass_residual, wall_s.
struct Row {
    step: usize,
    time: f64,
    drift: f64,
    residual: f64,
    wall: f64,
}

fn column(header: &[&str], name: &str, path: &Path) -> Result<usize, AppError> {
    header.iter().position(|c| *c == name).ok_or_else(|| {
        AppError::Input(format!(
            "{}: no column `{name}` (not a pmflow diagnostics log)",
            path.display()
        ))
    })
}

fn duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return "unknown".into();
    }
    let s = seconds.round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, (s % 3600) / 60),
    }
}

/// The status report of the run in `dir`, as printed by `pmflow status`.
///
/// # Errors
/// [`AppError::Input`] when `dir` holds no readable `case.toml` or `diagnostics.csv`.
pub fn status(dir: &Path) -> Result<String, AppError> {
    if !dir.is_dir() {
        return Err(AppError::Input(format!(
            "{}: no such output folder",
            dir.display()
        )));
    }
    let case_path = dir.join("case.toml");
    let case_text = std::fs::read_to_string(&case_path).map_err(|e| {
        AppError::Input(format!(
            "{}: not a pmflow run folder ({}: {e})",
            dir.display(),
            case_path.display()
        ))
    })?;
    let case: RunCaseHead = toml::from_str(&case_text).map_err(|e| {
        AppError::Input(format!(
            "{}: {}",
            case_path.display(),
            e.message().lines().next().unwrap_or("does not parse")
        ))
    })?;
    let log_path = dir.join("diagnostics.csv");
    let log = std::fs::read_to_string(&log_path)
        .map_err(|e| AppError::Input(format!("{}: {e}", log_path.display())))?;
    // only complete lines: the run may be writing the last one right now
    let complete = &log[..log.rfind('\n').map_or(0, |i| i + 1)];
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let [c_step, c_time, c_drift, c_res, c_wall] = [
        "step",
        "time",
        "mass_rel_change",
        "local_mass_residual",
        "wall_s",
    ]
    .map(|n| column(&header, n, &log_path));
    let (c_step, c_time, c_drift, c_res, c_wall) = (c_step?, c_time?, c_drift?, c_res?, c_wall?);
    let rows: Vec<Row> = lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |c: usize| f.get(c).and_then(|v| v.trim().parse::<f64>().ok());
            Some(Row {
                step: f.get(c_step)?.trim().parse().ok()?,
                time: num(c_time)?,
                drift: num(c_drift)?,
                residual: num(c_res)?,
                wall: num(c_wall)?,
            })
        })
        .collect();
    let total = case.time.steps();
    let holder = super::lock::holder(dir);
    let finished = rows.last().is_some_and(|r| r.step >= total) && holder.is_none();
    let mut out = String::new();
    let _ = writeln!(out, "case      {} ({})", case.name, dir.display());
    let state = match (holder, finished) {
        (Some(pid), _) => format!("running (process {pid})"),
        (None, true) => "finished".to_string(),
        (None, false) => format!(
            "not running (stopped before the end; continue with: pmflow run CASE --resume {})",
            dir.display()
        ),
    };
    let _ = writeln!(out, "state     {state}");
    let Some(last) = rows.last() else {
        let _ = writeln!(out, "step      0 / {total} (no step logged yet)");
        return Ok(out);
    };
    let max_drift = rows.iter().map(|r| r.drift.abs()).fold(0.0, f64::max);
    let max_res = rows.iter().map(|r| r.residual).fold(0.0, f64::max);
    let _ = writeln!(
        out,
        "step      {} / {total}   t = {} / {}",
        last.step, last.time, case.time.t_end
    );
    let _ = writeln!(
        out,
        "mass      mass_rel_change {:+.3e} (max |…| so far {:.3e})",
        last.drift, max_drift
    );
    let _ = writeln!(out, "eq. (14)  max so far {max_res:.3e}");
    // rate over the last rows of this invocation (wall_s restarts its clock on resume only
    // through the checkpoint's total, so it is monotone within the window)
    let window = &rows[rows.len().saturating_sub(RATE_WINDOW)..];
    let (a, b) = (&window[0], last);
    let rate = if b.step > a.step && b.wall > a.wall {
        (b.step - a.step) as f64 / (b.wall - a.wall)
    } else {
        f64::NAN
    };
    if finished {
        let _ = writeln!(
            out,
            "rate      {:.3} steps/s (wall {})",
            rate,
            duration(last.wall)
        );
    } else {
        let eta = (total.saturating_sub(last.step)) as f64 / rate;
        let _ = writeln!(
            out,
            "rate      {:.3} steps/s, ETA {}",
            rate,
            if holder.is_some() {
                duration(eta)
            } else {
                format!("{} once resumed", duration(eta))
            }
        );
    }
    Ok(out)
}
