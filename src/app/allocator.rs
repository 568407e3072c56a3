//! Allocator tuning for long runs (glibc only).
//!
//! A time step allocates and frees many arrays of 0.1–30 MB (fields, right sides, particle
//! scratch). With glibc's defaults those are `mmap`ed and returned to the kernel on `free`, so
//! every step pays for fresh zeroed pages (≈ 10 % of a 60 × 240 Rayleigh–Taylor step in
//! `clear_page_erms` and page faults, measured with `perf`). Raising the mmap and trim
//! thresholds keeps the freed memory in the heap for the next step.

/// Raises glibc's mmap threshold to its maximum (32 MiB) and disables heap trimming below
/// 1 GiB. A no-op on other platforms.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: mallopt only changes allocator parameters; it is called before any other
        // thread exists, and the values are within glibc's documented ranges.
        unsafe {
            mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
            mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
        }
    }
}
