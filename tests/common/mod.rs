//! Helpers shared by the integration tests that drive the `pmflow` binary.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::PathBuf;
use std::process::Command;

/// The `pmflow` binary cargo built for these tests.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_pmflow")
}

/// A command for the `pmflow` binary.
pub fn pmflow() -> Command {
    Command::new(bin())
}

/// A fresh, empty folder under the system temp dir, unique per test crate, tag and process.
pub fn temp_dir(tag: &str) -> PathBuf {
    let crate_name = env!("CARGO_CRATE_NAME");
    let d = std::env::temp_dir().join(format!("pmflow-{crate_name}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs pmflow with `args`; exit code and stderr.
pub fn run(args: &[&str]) -> (i32, String) {
    let out = pmflow().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// Asserts that `err` is one line of at most 300 characters and no panic.
pub fn one_line(err: &str) {
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    assert!(
        lines[0].chars().count() <= 300,
        "at most 300 characters: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// Sends signal `name` (`INT`, `TERM`, `KILL`) to `pid`.
pub fn signal(pid: u32, name: &str) {
    let status = Command::new("kill")
        .arg(format!("-{name}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(status.success());
}

/// The rows of `dir/diagnostics.csv` (header excluded) without their `wall_s` column, which
/// differs between runs (two-phase logs have columns after it).
pub fn rows_without_wall(dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("diagnostics.csv")).unwrap();
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let wall = header
        .iter()
        .position(|c| *c == "wall_s")
        .expect("a wall_s column");
    lines
        .map(|row| {
            let mut cells: Vec<&str> = row.split(',').collect();
            assert_eq!(cells.len(), header.len(), "row `{row}`");
            cells.remove(wall);
            cells.join(",")
        })
        .collect()
}

/// The values of column `name` of a CSV text (e.g. `diagnostics.csv`).
pub fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect()
}
