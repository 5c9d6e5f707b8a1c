//! The GPU kernels (WGSL on wgpu, OpenCL C on OpenCL) find the CPU kernel's hits on the full
//! Stanford dragon, for incoherent and coherent rays: the same triangle, `t` within 1e-4, on
//! at least 99.9% of rays, closest hit and any hit alike.

use kairos_pathtracer::bench_trace::run_device;
use std::path::PathBuf;

/// One GPU driver at a time in this test process: lavapipe and PoCL both run on the one
/// libLLVM-15 here, and the two drivers used at once from two test threads corrupted the heap
/// (glibc's `malloc_consolidate(): unaligned fastbin chunk detected`, three times in some 290 runs of
/// `gpu_render` with other work on the machine, never in 50 runs of either backend alone).
static ONE_DRIVER_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn dragon() -> kairos_pathtracer::mesh::Mesh {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/meshes/dragon_vrip.ply.gz");
    kairos_pathtracer::mesh::load(&path).unwrap_or_else(|e| panic!("{e} (scripts/fetch-meshes.sh fetches it)")).0
}

fn agrees(backend: &str) {
    let _one = ONE_DRIVER_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mesh = dragon();
    for coherent in [false, true] {
        let r = match run_device(&mesh, 100_000, coherent, backend) {
            Ok(r) => r,
            Err(e) => {
                assert!(std::env::var("CI").as_deref() != Ok("true"), "no {backend} device in CI: {e}");
                eprintln!("skipped: {e}");
                return;
            }
        };
        eprintln!("{backend}, coherent {coherent}: {r:?}");
        assert!(r.hit_fraction > 0.2, "the rays hit the dragon: {}", r.hit_fraction);
        let (c, a) = (r.agree_closest.unwrap(), r.agree_any.unwrap());
        assert!(c >= 0.999 && a >= 0.999, "{backend}, coherent {coherent}: closest hits agree on {c}, any hits on {a}");
    }
}

#[cfg(feature = "wgpu")]
#[test]
#[ignore = "needs the dragon (scripts/fetch-meshes.sh); .ci/run runs it"]
fn the_wgsl_kernels_find_the_cpu_kernels_hits_on_the_dragon() {
    agrees("wgpu");
}

#[cfg(feature = "opencl")]
#[test]
#[ignore = "needs the dragon (scripts/fetch-meshes.sh); .ci/run runs it"]
fn the_opencl_kernels_find_the_cpu_kernels_hits_on_the_dragon() {
    agrees("opencl");
}
