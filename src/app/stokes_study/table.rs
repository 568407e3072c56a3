//! The results of the Stokes convergence study: one [`ConvergenceRow`] per solve, as a line of
//! `convergence.csv` and as the table the CLI prints.

/// One row of `convergence.csv`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ConvergenceRow {
    /// Degree `k`.
    pub k: usize,
    /// Number of mesh cells (triangles).
    pub cells: usize,
    /// `‖u − u_h‖_{L²}`.
    pub u_l2_error: f64,
    /// Observed velocity rate against the previous level (`None` on the first).
    pub u_rate: Option<f64>,
    /// `‖p − p_h‖_{L²}` after subtracting means.
    pub p_l2_error: f64,
    /// Observed pressure rate.
    pub p_rate: Option<f64>,
    /// `‖∇·u_h‖_{L²}`.
    pub div_u_l2: f64,
    /// `max |[[u_h·n]]|` over interior facets (Gauss and end points).
    pub normal_jump_max: f64,
    /// Wall time of solver set-up and solve (s).
    pub wall_s: f64,
}

impl ConvergenceRow {
    /// The CSV header, in column order.
    pub const COLUMNS: [&'static str; 9] = [
        "k",
        "cells",
        "u_l2_error",
        "u_rate",
        "p_l2_error",
        "p_rate",
        "div_u_l2",
        "normal_jump_max",
        "wall_s",
    ];
    /// The row as CSV text (integers as integers, floats as `{:.16e}`, a missing rate as `NaN`).
    pub fn to_csv_line(&self) -> String {
        let f = |v: f64| format!("{v:.16e}");
        let r = |v: Option<f64>| v.map_or("NaN".to_string(), f);
        format!(
            "{},{},{},{},{},{},{},{},{}",
            self.k,
            self.cells,
            f(self.u_l2_error),
            r(self.u_rate),
            f(self.p_l2_error),
            r(self.p_rate),
            f(self.div_u_l2),
            f(self.normal_jump_max),
            f(self.wall_s)
        )
    }
}

/// Human-readable table of the rows (what the CLI prints).
pub fn format_table(rows: &[ConvergenceRow]) -> String {
    let mut s = String::from(
        " k  cells    ‖u−u_h‖   rate     ‖p−p_h‖   rate    ‖∇·u_h‖   max|[[u·n]]|  wall s\n",
    );
    let r = |v: Option<f64>| v.map_or("    —".to_string(), |v| format!("{v:5.2}"));
    for row in rows {
        s.push_str(&format!(
            "{:2} {:6}  {:9.3e}  {}   {:9.3e}  {}   {:8.1e}  {:8.1e}    {:6.3}\n",
            row.k,
            row.cells,
            row.u_l2_error,
            r(row.u_rate),
            row.p_l2_error,
            r(row.p_rate),
            row.div_u_l2,
            row.normal_jump_max,
            row.wall_s
        ));
    }
    s
}
