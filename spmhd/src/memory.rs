//! Allocator settings for long runs.
//!
//! A substep allocates and frees O(N) buffers (the force loop's per-particle inputs, neighbour
//! lists, per-chunk results). glibc's allocator hands large freed blocks back to the kernel
//! (`munmap`, or trimming the top of an arena), so the next substep faults the same pages in again
//! and zeroes them, and every unmap flushes the TLB of the other threads too. On the 47 884-particle
//! non-ideal collapse at two threads that was 581 000–677 000 page faults from its dump 384 to the
//! end, against 41 000 on one thread and 34 000 with this setting (`perf stat -e page-faults`,
//! `BENCHMARKS.md`).
//! [`keep_freed_memory`] keeps freed memory in the process instead: the run's footprint stays at
//! its peak, which is what the next substep needs anyway.

/// Largest block served from the allocator's arenas rather than by its own `mmap` (glibc's
/// ceiling for `M_MMAP_THRESHOLD` on 64-bit targets, 32 MiB).
const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory at the top of an arena kept before trimming (1 GiB: in practice never trimmed).
const TRIM_THRESHOLD: i32 = 1 << 30;

/// Tell glibc's `malloc` to keep freed memory in the process (`mallopt(M_MMAP_THRESHOLD)`,
/// `mallopt(M_TRIM_THRESHOLD)`). Call once at the start of a program, before threads start
/// allocating; it returns whether both settings were accepted. Elsewhere than Linux with glibc it
/// does nothing and returns false.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's parameters; both values are in range.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_settings() {
        assert!(super::keep_freed_memory());
    }
}
