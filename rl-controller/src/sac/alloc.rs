//! Keeps glibc from handing freed tensor memory back to the kernel between SAC updates.
//!
//! An update allocates and frees a few MB of activations and gradients (blocks of 64 KB to
//! 700 KB). With glibc's defaults, blocks above the (sliding) mmap threshold are `munmap`ped
//! on free and the top of the heap is trimmed past 128 KB, so the next update page-faults the
//! same memory in again: measured ≈ 450 faults (1.8 MB of zeroed pages) per update at obs 48 /
//! act 15 / [256, 256] / batch 256, several percent of its time. Raising both thresholds makes
//! freed blocks stay in the heap and be reused; resident memory stays at its peak instead
//! (a few MB more).

/// Raises glibc's mmap and trim thresholds (process-wide, idempotent). Elsewhere a no-op.
pub fn retain_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // glibc's `mallopt` parameters (malloc.h).
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        unsafe extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        // SAFETY: mallopt only sets allocator tunables; it takes its own lock and is safe to
        // call at any time from any thread. 32 MB is glibc's largest mmap threshold.
        unsafe {
            let _ = mallopt(M_MMAP_THRESHOLD, 32 << 20);
            let _ = mallopt(M_TRIM_THRESHOLD, 256 << 20);
        }
    }
}
