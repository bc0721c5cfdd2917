//! The process's allocator tuned for tensor buffers.
//!
//! glibc serves every allocation above its mmap threshold (128 KiB at start, raised only as
//! such blocks are freed) with a fresh `mmap` and gives it back on `free`, so each forward pass
//! page-faults and zeroes its larger activations anew: at `small` sizes that was a tenth of an
//! evaluation's time (`clear_page_erms`, `exc_page_fault` in the profile), and a 220 × 512
//! matrix product took 2.4× as long in a loop as with the buffer kept. Keeping freed blocks up to
//! 32 MiB in the heap, and trimming it only past 1 GiB free, lets the next pass reuse them.

/// Blocks up to this size come from the heap (glibc's largest allowed threshold on 64-bit).
const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory at the top of the heap kept before it is given back to the system.
const TRIM_THRESHOLD: i32 = 1 << 30;

/// Keeps freed tensor buffers for reuse (see the module docs). Call once at start-up; a no-op
/// off glibc.
pub fn keep_tensor_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; both values are within glibc's bounds.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}
