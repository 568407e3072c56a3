//! Build script: with the `petsc` feature, generates the raw PETSc bindings
//! (`src/linalg/petsc/sys.rs` includes them) from `petscksp.h` of the system PETSc that
//! pkg-config finds, and links it. Without the feature it does nothing.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "petsc")]
    petsc::generate();
}

#[cfg(feature = "petsc")]
mod petsc {
    use std::path::PathBuf;

    /// Probes PETSc (and the MPI it is built on) with pkg-config and runs bindgen on the
    /// KSP header with an allowlist of what `linalg::petsc` needs.
    pub fn generate() {
        let petsc = pkg_config::Config::new()
            .probe("PETSc")
            .unwrap_or_else(|e| {
                panic!(
                    "the `petsc` feature needs the system PETSc (PETSc.pc on the pkg-config \
                     path; Debian: apt-get install petsc-dev libopenblas0-serial pkg-config \
                     libclang-dev): {e}"
                )
            });
        let mut include: Vec<PathBuf> = petsc.include_paths.clone();
        // PETSc's headers include mpi.h; Debian's PETSc.pc does not name MPI's include path
        if let Ok(mpi) = pkg_config::Config::new()
            .cargo_metadata(false)
            .probe("ompi-c")
        {
            include.extend(mpi.include_paths);
        }
        println!("cargo:rerun-if-changed=src/linalg/petsc/wrapper.h");
        let mut builder = bindgen::Builder::default()
            .header("src/linalg/petsc/wrapper.h")
            .allowlist_function("(Petsc|KSP|PC|Mat|Vec|IS)[A-Za-z0-9_]*")
            .allowlist_type("(Petsc|KSP|PC|Mat|Vec|IS)[A-Za-z0-9_]*")
            .allowlist_var("PETSC_COMM_(WORLD|SELF)|PETSC_DECIDE|(KSP|PC|MAT)[A-Z0-9_]*")
            .default_enum_style(bindgen::EnumVariation::NewType {
                is_bitfield: false,
                is_global: false,
            })
            .layout_tests(false)
            .generate_comments(false)
            .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
        for dir in &include {
            builder = builder.clang_arg(format!("-I{}", dir.display()));
        }
        let bindings = builder
            .generate()
            .expect("bindgen could not parse petscksp.h");
        let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("petsc.rs");
        bindings
            .write_to_file(out)
            .expect("writing the PETSc bindings");
    }
}
