//! pmflow: particle–mesh operator splitting for incompressible two-phase flow.
//!
//! Lagrangian particles carry density and specific momentum; a PDE-constrained particle → mesh
//! projection in a hybridized discontinuous Galerkin (HDG) setting rebuilds locally conservative
//! mesh fields, and an HDG Stokes step returns a pointwise divergence-free velocity, after
//! Maljaars, Labeur, Trask & Sulsky (LNCSE 132, 2020, doi:10.1007/978-3-030-30705-9_23). The
//! mathematics is in `docs/method.md`, the architecture and file formats in `docs/design.md`,
//! the validation against the literature in `docs/validation.md`.
//!
//! # Crate map
//!
//! Layers, arrows pointing down only (`docs/design.md#layers`):
//!
//! | module | holds |
//! |---|---|
//! | [`app`] | case files ([`app::load_case`]), run loops, output folder, checkpoints, bench, convergence and growth-rate studies, Rayleigh–Taylor diagnostics |
//! | [`flow`] | the order of a time step: [`flow::scalar::ScalarTransport`], [`flow::two_phase::TwoPhase`] |
//! | [`projection`] | ℓ² and bounded ℓ² fits, the PDE-constrained projection [`projection::PdeProjection`] |
//! | [`stokes`] | the HDG Stokes step: spaces, cell kernels, static condensation, boundary conditions, [`stokes::StokesSolver`] |
//! | [`particles`] | [`particles::Particles`] (structure of arrays grouped by cell), seeding, tracking, Runge–Kutta advection |
//! | [`fem`] | Lagrange bases, quadrature, trace (facet) spaces, [`fem::DgField`], fixed-order cell sums |
//! | [`mesh`] | structured triangle meshes ([`mesh::rectangle`]), boundary tags, periodicity |
//! | [`linalg`] | (leaf) dense kernels, scatter/gather plans, orderings, sparse factorisations |
//! | [`io`] | (leaf) VTU/PVD/CSV/JSON writers with atomic writes |
//!
//! The `pmflow` binary (`src/main.rs`) is a thin command line over [`app`].
//!
//! # Example: particles, a projection and the mass
//!
//! A mesh, random particles carrying a function, and its cell-wise ℓ² fit:
//!
//! ```
//! use pmflow::mesh::{rectangle, Diagonal};
//! use pmflow::particles::seed;
//! use pmflow::projection::{project_l2, ParticleView};
//! use pmflow::fem::LagrangeTriangle;
//!
//! // 8 × 8 squares of the unit square, each split by the "right" diagonal: 128 triangles
//! let mesh = rectangle([[0.0, 0.0], [1.0, 1.0]], [8, 8], Diagonal::Right, [false; 2]).unwrap();
//! assert_eq!(mesh.num_cells(), 128);
//!
//! // 12 random particles per cell (seeded: the same particles on every machine)
//! let mut particles = seed::random_per_cell(&mesh, 12, 1);
//! let value = particles.add_property(1);
//! let (x, _cells, psi) = particles.split_property_mut(value);
//! for (p, v) in psi.iter_mut().enumerate() {
//!     *v = 1.0 + x[p][0] * x[p][1]; // a P2 function
//! }
//!
//! // its P2 least-squares fit, cell by cell, is exact
//! let basis = LagrangeTriangle::new(2);
//! let view = ParticleView {
//!     x: &particles.x,
//!     offsets: particles.offsets(),
//!     order: particles.order(),
//!     values: particles.property(value),
//!     dim: 1,
//! };
//! let fit = project_l2(&mesh, &basis, &view).unwrap();
//! let (lo, hi) = fit.min_max();
//! assert!((lo - 1.0).abs() < 1e-9 && (hi - 2.0).abs() < 1e-9);
//! ```
//!
//! The PDE-constrained projection (`docs/method.md#pde-constrained-projection`) of the same
//! particles, with an old field `ψ*` and a constant velocity: the mass changes only by the
//! boundary flux, here (periodic square) not at all, and the cell-wise residual, eq. (14) of the
//! paper, is at round-off:
//!
//! ```
//! use pmflow::fem::{DgField, LagrangeTriangle};
//! use pmflow::mesh::{rectangle, Diagonal};
//! use pmflow::particles::seed;
//! use pmflow::projection::{
//!     Advection, ParticleView, PdeProjection, PdeProjectionInput, PdeProjectionParams,
//! };
//!
//! let mesh = rectangle([[0.0, 0.0], [1.0, 1.0]], [8, 8], Diagonal::Right, [true; 2]).unwrap();
//! let k = 1;
//! let basis = LagrangeTriangle::new(k);
//! let mut particles = seed::random_per_cell(&mesh, 10, 7);
//! let value = particles.add_property(1);
//! let (x, _cells, psi) = particles.split_property_mut(value);
//! for (p, v) in psi.iter_mut().enumerate() {
//!     *v = (6.0 * x[p][0]).sin() + 2.0;
//! }
//! // ψ* = ψ_h^n, here the interpolant of the same function
//! let old = DgField::interpolate(&mesh, &basis, 1, |x, v| v[0] = (6.0 * x[0]).sin() + 2.0);
//!
//! let params = PdeProjectionParams {
//!     beta: 1e-6,
//!     zeta: 0.0,
//!     ordering: Default::default(),
//!     backend: Default::default(),
//! };
//! let mut projection = PdeProjection::new(&mesh, k, params).unwrap();
//! let old_integrals = projection.cell_integrals(&old);
//! let out = projection
//!     .project(
//!         &mesh,
//!         &PdeProjectionInput {
//!             particles: ParticleView {
//!                 x: &particles.x,
//!                 offsets: particles.offsets(),
//!                 order: particles.order(),
//!                 values: particles.property(value),
//!                 dim: 1,
//!             },
//!             dt: 0.05,
//!             old_integrals: &old_integrals,
//!             advection: Advection::Constant([1.0, 0.5]),
//!             cell_weight: None,
//!             facet_weight: None,
//!             dirichlet: None,
//!         },
//!     )
//!     .unwrap();
//! let mass_old = projection.integral(&old)[0];
//! let mass_new = out.weighted_integral[0];
//! assert!((mass_new - mass_old).abs() < 1e-13 * mass_old);
//! assert!(out.local_residual < 1e-12);
//! ```

// Numerical kernels index several arrays with one loop variable, and comparisons are written
// `!(x > 0.0)` on purpose so that NaN fails them.
#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::nonminimal_bool
)]

pub mod app;
pub mod fem;
pub mod flow;
pub mod io;
pub mod linalg;
pub mod mesh;
pub mod particles;
pub mod projection;
pub mod stokes;
