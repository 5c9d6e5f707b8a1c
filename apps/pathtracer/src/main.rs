use clap::Parser;

fn main() -> std::process::ExitCode {
    fixed_mmap_threshold();
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_env("KAIROS_LOG")).with_writer(std::io::stderr).init();
    kairos_pathtracer::cli::main(kairos_pathtracer::cli::Cli::parse())
}

/// glibc serves allocations below a threshold from its heaps, and raises the threshold (up
/// to 32 MiB) each time a larger mapped block is freed; scene blocks and ray queues of a
/// few MiB then come from heaps that keep what is freed, and the process holds well over
/// what `--mem-budget` grants (2.2 GiB at a 2 GiB budget on the dragon museum). A fixed
/// threshold gives blocks over 256 KiB back to the system when they are freed.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn fixed_mmap_threshold() {
    // SAFETY: mallopt only changes allocator parameters; called before any other thread
    // exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 10);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn fixed_mmap_threshold() {}
