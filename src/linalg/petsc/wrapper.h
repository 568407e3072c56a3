/* The PETSc API the `petsc` back-end binds (build.rs runs bindgen on this header). */
#include <petscksp.h>
