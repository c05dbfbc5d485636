fn main() -> std::process::ExitCode {
    large_blocks_from_the_system();
    beltrami::cli::main()
}

/// Makes glibc's allocator serve every block of 1 MiB or more by its own
/// mapping, returned to the system when freed, instead of raising that
/// threshold as it goes (its default): a solve's large arrays then do not
/// linger in the solver threads' arenas as fragments. Measured on a 10⁶-node
/// .glb adaptation (3 iterations): peak RSS 1006 MB in every run, against
/// 1032–1155 MB from run to run with the default; no change in speed.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn large_blocks_from_the_system() {
    // SAFETY: mallopt only sets a parameter of the allocator; no thread has
    // started yet
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn large_blocks_from_the_system() {}
