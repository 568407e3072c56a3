//! The PETSc back-end (cargo feature `petsc`): one global system of a fixed [`ScatterPlan`]
//! pattern as a PETSc AIJ matrix with exact preallocation, solved by a KSP configured from a
//! run-time options string (docs/design.md#linear-solver-back-ends).
//!
//! Safe wrappers over the generated bindings in `sys`: every PETSc error code becomes a
//! [`LinalgError`] carrying PETSc's own message, and every object is destroyed on drop.
//! PETSc is not thread-safe, so every call into it holds one process-wide lock.
//!
//! Options isolation: each system gets its own options prefix (`pmflow<id>_`), and the user's
//! string is inserted with that prefix in front of every option name (`-ksp_type cg` becomes
//! `-pmflow3_ksp_type cg`, `-fieldsplit_u_pc_type hypre` becomes
//! `-pmflow3_fieldsplit_u_pc_type hypre`), so that two systems never see each other's options.
//! An option PETSc did not read during the first set-up and solve is reported as an error:
//! a misspelt option never passes silently.

mod sys;

use super::{LinalgError, ScatterPlan};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};
use std::sync::{Mutex, MutexGuard, OnceLock};

/// The process-wide PETSc lock (PETSc is not thread-safe).
static LOCK: Mutex<()> = Mutex::new(());
/// The first error message PETSc reported since the last [`take_message`].
static MESSAGE: Mutex<Option<String>> = Mutex::new(None);
/// Result of `PetscInitialize`, done once.
static INIT: OnceLock<Result<(), String>> = OnceLock::new();
/// Counter of the systems created (their options prefixes).
static NEXT_ID: AtomicUsize = AtomicUsize::new(0);

/// Which kind of symmetric system a [`PetscSystem`] solves.
#[derive(Clone, Debug, PartialEq)]
pub enum SystemKind {
    /// Symmetric positive definite (the projections' facet systems).
    Spd,
    /// Symmetric quasi-definite saddle point (the condensed Stokes system) with the dofs of
    /// each field, for `-pc_type fieldsplit` (fields `u` and `p`).
    SaddlePoint {
        /// Dofs of the first field (`u`: facet velocity, decoupled constraint rows).
        velocity: Vec<usize>,
        /// Dofs of the second field (`p`: facet pressure).
        pressure: Vec<usize>,
    },
}

/// Records PETSc's message of an error (the first, originating one) instead of printing it.
unsafe extern "C" fn record_error(
    _comm: sys::MPI_Comm,
    _line: c_int,
    func: *const c_char,
    _file: *const c_char,
    _code: sys::PetscErrorCode,
    _kind: sys::PetscErrorType,
    message: *const c_char,
    _ctx: *mut c_void,
) -> sys::PetscErrorCode {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: PETSc passes NUL-terminated strings.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let mut slot = MESSAGE.lock().unwrap_or_else(|e| e.into_inner());
    if slot.is_none() {
        *slot = Some(format!("{} (in {})", text(message).trim(), text(func)));
    }
    _code
}

fn take_message() -> Option<String> {
    MESSAGE.lock().unwrap_or_else(|e| e.into_inner()).take()
}

/// Turns a PETSc error code into a [`LinalgError`] naming the call and PETSc's message.
fn check(code: sys::PetscErrorCode, call: &str) -> Result<(), LinalgError> {
    if code == 0 {
        return Ok(());
    }
    let message = take_message().unwrap_or_else(|| format!("error code {code}"));
    Err(LinalgError::Petsc(format!("{call}: {message}")))
}

thread_local! {
    /// This thread holds [`LOCK`] (so that a nested [`lock`], e.g. the `Drop` of a system
    /// whose construction failed under the lock, does not deadlock).
    static HELD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Holds the PETSc lock for its lifetime (or nothing, when this thread already held it).
struct Guard(Option<MutexGuard<'static, ()>>);

impl Drop for Guard {
    fn drop(&mut self) {
        if self.0.take().is_some() {
            HELD.with(|h| h.set(false));
        }
    }
}

/// Locks PETSc (re-entrantly on one thread) and initialises it on first use
/// (`PetscInitializeNoArguments` with `-no_signal_handler`, and an error handler that records
/// messages instead of printing them).
fn lock() -> Result<Guard, LinalgError> {
    let guard = if HELD.with(|h| h.get()) {
        Guard(None)
    } else {
        let g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        HELD.with(|h| h.set(true));
        Guard(Some(g))
    };
    let init = INIT.get_or_init(|| {
        // SAFETY: called once, under the lock, before any other PETSc call.
        unsafe {
            // keep Rust's SIGSEGV handler (its stack-overflow report) instead of PETSc's
            if sys::PetscOptionsCreateDefault() != 0
                || sys::PetscOptionsSetValue(
                    std::ptr::null_mut(),
                    c"-no_signal_handler".as_ptr(),
                    std::ptr::null(),
                ) != 0
            {
                return Err("setting PETSc's start-up options failed".into());
            }
            if sys::PetscInitializeNoArguments() != 0 {
                return Err("PetscInitializeNoArguments failed".into());
            }
            if sys::PetscPushErrorHandler(Some(record_error), std::ptr::null_mut()) != 0 {
                return Err("PetscPushErrorHandler failed".into());
            }
        }
        Ok(())
    });
    match init {
        Ok(()) => Ok(guard),
        Err(e) => Err(LinalgError::Petsc(e.clone())),
    }
}

fn c_string(s: &str) -> Result<CString, LinalgError> {
    CString::new(s).map_err(|_| LinalgError::Petsc(format!("NUL byte in {s:?}")))
}

/// The option names (with the leading `-`) and the string to insert: every token `-name`
/// (a dash and a letter) of `options` becomes `-<prefix>name`.
fn prefixed(options: &str, prefix: &str) -> (Vec<String>, String) {
    let mut names = Vec::new();
    let mut out = Vec::new();
    for token in options.split_whitespace() {
        let is_name = token.len() > 1
            && token.starts_with('-')
            && token[1..].starts_with(|c: char| c.is_ascii_alphabetic());
        if is_name {
            let name = format!("-{prefix}{}", &token[1..]);
            names.push(name.clone());
            out.push(name);
        } else {
            out.push(token.to_string());
        }
    }
    (names, out.join(" "))
}

/// One global system in PETSc: the AIJ matrix of a fixed pattern (rows owned by this rank,
/// preallocated exactly), its KSP configured from an options string, and the two vectors.
pub(crate) struct PetscSystem {
    mat: sys::Mat,
    ksp: sys::KSP,
    x: sys::Vec,
    b: sys::Vec,
    fields: Vec<sys::IS>,
    /// Global row range `[first, last)` owned here.
    rows: (usize, usize),
    /// CSR of the owned rows (the plan's pattern is symmetric: row `i` is column `i`), in
    /// PETSc's integer type, and for each entry its index into the plan's values.
    row_ptr: Vec<usize>,
    col_idx: Vec<sys::PetscInt>,
    row_values: Vec<f64>,
    /// Index in the plan's values of the first owned row's first entry.
    value_offset: usize,
    /// Symmetric positive definite (a projection), else a saddle point (Stokes).
    spd: bool,
    /// Option names inserted for this system (with its prefix), cleared on drop.
    option_names: Vec<String>,
    /// The options were checked for use after the first solve.
    options_checked: bool,
    /// The matrix of the last [`PetscSystem::set_matrix`] is set up in the KSP.
    configured: bool,
    /// Iterations of the last solve (summed over its right-hand sides).
    pub(crate) last_iterations: usize,
    /// `-ksp_initial_guess_nonzero` was given: each solve starts from the previous solution
    /// of its column.
    warm_start: bool,
    /// The previous solution, owned rows, column after column (empty before the first).
    guess: Vec<f64>,
}

// SAFETY: the PETSc objects are only touched under the process-wide lock (also through
// `&self`), so the value may move between and be shared by threads.
unsafe impl Send for PetscSystem {}
// SAFETY: as for `Send`.
unsafe impl Sync for PetscSystem {}

impl PetscSystem {
    /// Creates the matrix (pattern of `plan`, exact preallocation), vectors and KSP, with the
    /// user's `options` (see the module documentation) and, for a saddle point, the two
    /// fields `u` and `p` for `-pc_type fieldsplit`.
    pub(crate) fn new(
        plan: &ScatterPlan,
        kind: SystemKind,
        options: &str,
    ) -> Result<Self, LinalgError> {
        let _guard = lock()?;
        let n = plan.num_dofs();
        let to_int = |v: usize| {
            sys::PetscInt::try_from(v).map_err(|_| {
                LinalgError::Petsc(format!(
                    "{n} unknowns exceed PETSc's 32-bit index (use a 64-bit PETSc)"
                ))
            })
        };
        let id = NEXT_ID.fetch_add(1, AtomicOrdering::Relaxed);
        let prefix = format!("pmflow{id}_");
        let (option_names, inserted) = prefixed(options, &prefix);
        // SAFETY: every pointer passed below is valid for the call; objects are owned by the
        // returned value and destroyed in `Drop` (also on the error paths, through `system`).
        unsafe {
            let comm = sys::PETSC_COMM_WORLD;
            let mut system = PetscSystem {
                mat: std::ptr::null_mut(),
                ksp: std::ptr::null_mut(),
                x: std::ptr::null_mut(),
                b: std::ptr::null_mut(),
                fields: Vec::new(),
                rows: (0, n),
                row_ptr: Vec::new(),
                col_idx: Vec::new(),
                row_values: Vec::new(),
                value_offset: 0,
                spd: kind == SystemKind::Spd,
                option_names,
                options_checked: false,
                configured: false,
                last_iterations: 0,
                warm_start: false,
                guess: Vec::new(),
            };
            let text = c_string(&inserted)?;
            check(
                sys::PetscOptionsInsertString(std::ptr::null_mut(), text.as_ptr()),
                "PetscOptionsInsertString",
            )?;
            check(sys::MatCreate(comm, &mut system.mat), "MatCreate")?;
            let ni = to_int(n)?;
            check(
                sys::MatSetSizes(system.mat, sys::PETSC_DECIDE, sys::PETSC_DECIDE, ni, ni),
                "MatSetSizes",
            )?;
            check(
                sys::MatSetType(system.mat, sys::MATAIJ.as_ptr().cast()),
                "MatSetType",
            )?;
            check(sys::MatSetUp(system.mat), "MatSetUp")?;
            let (mut first, mut last) = (0, 0);
            check(
                sys::MatGetOwnershipRange(system.mat, &mut first, &mut last),
                "MatGetOwnershipRange",
            )?;
            let (first, last) = (first as usize, last as usize);
            system.rows = (first, last);
            // the owned rows' CSR and exact preallocation (diagonal / off-diagonal block)
            let (col_ptr, row_idx) = plan.pattern();
            let mut d_nnz = Vec::with_capacity(last - first);
            let mut o_nnz = Vec::with_capacity(last - first);
            system.row_ptr.push(0);
            for i in first..last {
                let cols = &row_idx[col_ptr[i]..col_ptr[i + 1]];
                let inside = cols.iter().filter(|&&j| j >= first && j < last).count();
                d_nnz.push(to_int(inside)?);
                o_nnz.push(to_int(cols.len() - inside)?);
                for &j in cols {
                    system.col_idx.push(to_int(j)?);
                }
                system.row_ptr.push(system.col_idx.len());
            }
            system.row_values = vec![0.0; system.col_idx.len()];
            system.value_offset = col_ptr[first];
            check(
                sys::MatSeqAIJSetPreallocation(system.mat, 0, d_nnz.as_ptr()),
                "MatSeqAIJSetPreallocation",
            )?;
            check(
                sys::MatMPIAIJSetPreallocation(system.mat, 0, d_nnz.as_ptr(), 0, o_nnz.as_ptr()),
                "MatMPIAIJSetPreallocation",
            )?;
            let (symmetric, spd) = (sys::MatOption::MAT_SYMMETRIC, sys::MatOption::MAT_SPD);
            let yes = sys::PetscBool::PETSC_TRUE;
            check(
                sys::MatSetOption(system.mat, symmetric, yes),
                "MatSetOption",
            )?;
            check(
                sys::MatSetOption(system.mat, sys::MatOption::MAT_SYMMETRY_ETERNAL, yes),
                "MatSetOption",
            )?;
            if system.spd {
                check(sys::MatSetOption(system.mat, spd, yes), "MatSetOption")?;
            }
            check(
                sys::MatCreateVecs(system.mat, &mut system.x, &mut system.b),
                "MatCreateVecs",
            )?;
            check(sys::KSPCreate(comm, &mut system.ksp), "KSPCreate")?;
            let prefix = c_string(&prefix)?;
            check(
                sys::KSPSetOptionsPrefix(system.ksp, prefix.as_ptr()),
                "KSPSetOptionsPrefix",
            )?;
            check(sys::KSPSetFromOptions(system.ksp), "KSPSetFromOptions")?;
            // `-ksp_initial_guess_nonzero`: PETSc starts from what `x` holds, which `solve`
            // makes the previous solution of the same right-hand-side column
            let mut nonzero = sys::PetscBool::PETSC_FALSE;
            check(
                sys::KSPGetInitialGuessNonzero(system.ksp, &mut nonzero),
                "KSPGetInitialGuessNonzero",
            )?;
            system.warm_start = nonzero == sys::PetscBool::PETSC_TRUE;
            // the field dofs live on in PETSc's index sets only
            if let SystemKind::SaddlePoint { velocity, pressure } = kind {
                let mut pc = std::ptr::null_mut();
                check(sys::KSPGetPC(system.ksp, &mut pc), "KSPGetPC")?;
                for (name, dofs) in [(c"u", velocity), (c"p", pressure)] {
                    let owned: Vec<sys::PetscInt> = dofs
                        .iter()
                        .filter(|&&d| d >= first && d < last)
                        .map(|&d| to_int(d))
                        .collect::<Result<_, _>>()?;
                    let mut is = std::ptr::null_mut();
                    check(
                        sys::ISCreateGeneral(
                            comm,
                            to_int(owned.len())?,
                            owned.as_ptr(),
                            sys::PetscCopyMode::PETSC_COPY_VALUES,
                            &mut is,
                        ),
                        "ISCreateGeneral",
                    )?;
                    system.fields.push(is);
                    // a no-op unless the options chose `-pc_type fieldsplit`
                    check(
                        sys::PCFieldSplitSetIS(pc, name.as_ptr(), is),
                        "PCFieldSplitSetIS",
                    )?;
                }
            }
            Ok(system)
        }
    }

    /// Copies the matrix `values` (in the plan's order) into PETSc and sets up the
    /// preconditioner (an AMG hierarchy, or a direct factorisation through MUMPS).
    pub(crate) fn set_matrix(&mut self, values: &[f64]) -> Result<(), LinalgError> {
        let _guard = lock()?;
        self.configured = false;
        // the plan's values of column i are those of row i (symmetric pattern)
        let range = self.value_offset..self.value_offset + self.row_values.len();
        self.row_values.copy_from_slice(&values[range]);
        // SAFETY: the row and column arrays match the preallocated pattern.
        unsafe {
            for (r, i) in (self.rows.0..self.rows.1).enumerate() {
                let (a, b) = (self.row_ptr[r], self.row_ptr[r + 1]);
                let row = i as sys::PetscInt;
                check(
                    sys::MatSetValues(
                        self.mat,
                        1,
                        &row,
                        (b - a) as sys::PetscInt,
                        self.col_idx[a..b].as_ptr(),
                        self.row_values[a..b].as_ptr(),
                        sys::InsertMode::INSERT_VALUES,
                    ),
                    "MatSetValues",
                )?;
            }
            check(
                sys::MatAssemblyBegin(self.mat, sys::MatAssemblyType::MAT_FINAL_ASSEMBLY),
                "MatAssemblyBegin",
            )?;
            check(
                sys::MatAssemblyEnd(self.mat, sys::MatAssemblyType::MAT_FINAL_ASSEMBLY),
                "MatAssemblyEnd",
            )?;
            check(
                sys::KSPSetOperators(self.ksp, self.mat, self.mat),
                "KSPSetOperators",
            )?;
            check(sys::KSPSetUp(self.ksp), "KSPSetUp (preconditioner set-up)")?;
        }
        self.configured = true;
        Ok(())
    }

    /// Solves `A X = B` in place for `ncols` right-hand sides stored column after column.
    /// From a zero initial guess; with `-ksp_initial_guess_nonzero` in the options, from the
    /// previous solution of the same column (the first solve from zero) unless `correction`:
    /// a correction's right-hand side is a residual, whose solution is unrelated to the
    /// last one, so it starts from zero and is not remembered.
    ///
    /// # Errors
    /// No matrix set, a PETSc error, or a KSP that did not converge (its reason and
    /// iterations).
    pub(crate) fn solve(
        &mut self,
        rhs: &mut [f64],
        ncols: usize,
        correction: bool,
    ) -> Result<(), LinalgError> {
        let _guard = lock()?;
        if !self.configured {
            return Err(LinalgError::Petsc("solve before a matrix was set".into()));
        }
        let (first, last) = self.rows;
        let n = rhs.len() / ncols.max(1);
        let owned = last - first;
        self.last_iterations = 0;
        let warm = self.warm_start && !correction;
        if warm && self.guess.len() != owned * ncols {
            self.guess = vec![0.0; owned * ncols];
        }
        for c in 0..ncols {
            let column = &mut rhs[c * n..(c + 1) * n];
            // SAFETY: the arrays PETSc returns hold the owned rows, `last - first` entries.
            unsafe {
                let mut b = std::ptr::null_mut();
                check(sys::VecGetArray(self.b, &mut b), "VecGetArray")?;
                std::slice::from_raw_parts_mut(b, owned).copy_from_slice(&column[first..last]);
                check(sys::VecRestoreArray(self.b, &mut b), "VecRestoreArray")?;
                if self.warm_start {
                    let mut x = std::ptr::null_mut();
                    check(sys::VecGetArray(self.x, &mut x), "VecGetArray")?;
                    let start = std::slice::from_raw_parts_mut(x, owned);
                    if warm {
                        start.copy_from_slice(&self.guess[c * owned..(c + 1) * owned]);
                    } else {
                        start.fill(0.0);
                    }
                    check(sys::VecRestoreArray(self.x, &mut x), "VecRestoreArray")?;
                }
                check(sys::KSPSolve(self.ksp, self.b, self.x), "KSPSolve")?;
                let mut reason = sys::KSPConvergedReason(0);
                check(
                    sys::KSPGetConvergedReason(self.ksp, &mut reason),
                    "KSPGetConvergedReason",
                )?;
                let mut its = 0;
                check(
                    sys::KSPGetIterationNumber(self.ksp, &mut its),
                    "KSPGetIterationNumber",
                )?;
                self.last_iterations += its.max(0) as usize;
                if reason.0 < 0 {
                    let mut name: *const c_char = std::ptr::null();
                    sys::KSPGetConvergedReasonString(self.ksp, &mut name);
                    let name = if name.is_null() {
                        format!("{}", reason.0)
                    } else {
                        CStr::from_ptr(name).to_string_lossy().into_owned()
                    };
                    return Err(LinalgError::Petsc(format!(
                        "KSP did not converge: {name} after {its} iterations"
                    )));
                }
                let mut x: *const f64 = std::ptr::null();
                check(sys::VecGetArrayRead(self.x, &mut x), "VecGetArrayRead")?;
                let solution = std::slice::from_raw_parts(x, owned);
                column[first..last].copy_from_slice(solution);
                if warm {
                    self.guess[c * owned..(c + 1) * owned].copy_from_slice(solution);
                }
                check(
                    sys::VecRestoreArrayRead(self.x, &mut x),
                    "VecRestoreArrayRead",
                )?;
            }
        }
        if !self.options_checked {
            self.options_checked = true;
            self.check_options_used()?;
        }
        Ok(())
    }

    /// Errors naming the first inserted option PETSc has not read.
    fn check_options_used(&self) -> Result<(), LinalgError> {
        for name in &self.option_names {
            // the options database stores names without the leading dash
            let text = c_string(&name[1..])?;
            let mut used = sys::PetscBool::PETSC_FALSE;
            // SAFETY: valid string and output pointer.
            check(
                unsafe { sys::PetscOptionsUsed(std::ptr::null_mut(), text.as_ptr(), &mut used) },
                "PetscOptionsUsed",
            )?;
            if used != sys::PetscBool::PETSC_TRUE {
                let prefix_end = name.find('_').map_or(1, |i| i + 1);
                return Err(LinalgError::Petsc(format!(
                    "option -{} was not used by PETSc (misspelt, or not an option of the \
                     solver it configures)",
                    &name[prefix_end..]
                )));
            }
        }
        Ok(())
    }

    /// The KSP and preconditioner types, e.g. `"cg + hypre"`.
    pub(crate) fn description(&self) -> String {
        let _guard = match lock() {
            Ok(g) => g,
            Err(_) => return "petsc".into(),
        };
        // SAFETY: valid objects; PETSc returns static type names.
        unsafe {
            let mut pc = std::ptr::null_mut();
            let mut ksp_type: *const c_char = std::ptr::null();
            let mut pc_type: *const c_char = std::ptr::null();
            sys::KSPGetType(self.ksp, &mut ksp_type);
            sys::KSPGetPC(self.ksp, &mut pc);
            sys::PCGetType(pc, &mut pc_type);
            let s = |p: *const c_char| {
                if p.is_null() {
                    "?".to_string()
                } else {
                    CStr::from_ptr(p).to_string_lossy().into_owned()
                }
            };
            format!("{} + {}", s(ksp_type), s(pc_type))
        }
    }
}

impl Drop for PetscSystem {
    fn drop(&mut self) {
        let Ok(_guard) = lock() else { return };
        // SAFETY: each object was created by this value (or is null, which PETSc's destroy
        // functions accept).
        unsafe {
            for is in &mut self.fields {
                sys::ISDestroy(is);
            }
            sys::KSPDestroy(&mut self.ksp);
            sys::VecDestroy(&mut self.x);
            sys::VecDestroy(&mut self.b);
            sys::MatDestroy(&mut self.mat);
            for name in &self.option_names {
                if let Ok(text) = CString::new(name.as_str()) {
                    sys::PetscOptionsClearValue(std::ptr::null_mut(), text.as_ptr());
                }
            }
        }
        take_message();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_get_the_prefix_values_do_not() {
        let (names, s) = prefixed("-ksp_type cg -ksp_rtol 1e-12 -x -3 -pc_type  hypre", "p0_");
        assert_eq!(
            s,
            "-p0_ksp_type cg -p0_ksp_rtol 1e-12 -p0_x -3 -p0_pc_type hypre"
        );
        assert_eq!(
            names,
            ["-p0_ksp_type", "-p0_ksp_rtol", "-p0_x", "-p0_pc_type"]
        );
    }
}
