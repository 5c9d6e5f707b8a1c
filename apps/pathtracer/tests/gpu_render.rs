//! The default scene rendered with GPU devices (wgpu on lavapipe, OpenCL on PoCL where there
//! is no GPU) is the CPU's image: whole-path jobs (one block) and intersect and shadow jobs
//! (four blocks) run on the GPU device, and only there, trace there, and give the same pixels
//! to float error.

use kairos_pathtracer::render::{Image, RenderSettings, render};
use kairos_pathtracer::scene::default_scene;
use kairos_runtime::{ClockKind, ClusterSpec, Report, RunOptions};
use std::path::PathBuf;

/// One GPU driver at a time in this test process: lavapipe and PoCL both run on the one
/// libLLVM-15 here, and the two drivers used at once from two test threads corrupted the heap
/// (glibc's `malloc_consolidate(): unaligned fastbin chunk detected`, three times in some 290 runs of
/// `gpu_render` with other work on the machine, never in 50 runs of either backend alone).
static ONE_DRIVER_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn render_on(cluster: &str, blocks: usize) -> Result<(Image, Report), String> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/clusters").join(cluster);
    let spec = ClusterSpec::load(&p, &kairos_pathtracer::registry()).map_err(|e| e.to_string())?;
    let settings = RenderSettings { spp: 16, blocks, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Real, validate: true, ..RunOptions::default() };
    let mut r = render(default_scene(32, 32).unwrap(), settings, &spec, &kairos_pathtracer::registry(), &opts).map_err(|e| e.to_string())?;
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"], "{cluster}");
    Ok((r.images.swap_remove(0), r.report))
}

/// With one block the device runs whole-path jobs; with four, intersect and shadow jobs.
fn same_image_with(cluster: &str, device: &str, blocks: usize, format: &str) {
    let _one = ONE_DRIVER_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (reference, _) = render_on("single-core.toml", 1).unwrap();
    let (img, report) = match render_on(cluster, blocks) {
        Ok(x) => x,
        Err(e) if e.contains("no GPU adapter") || e.contains("no OpenCL") => {
            assert!(std::env::var("CI").as_deref() != Ok("true"), "no device for {cluster} in CI: {e}");
            eprintln!("skipped: {e}");
            return;
        }
        Err(e) => panic!("{cluster}: {e}"),
    };
    let on_device = report.devices.iter().find(|d| d.name == device).unwrap_or_else(|| panic!("no device {device}"));
    let kinds: &[&str] = if blocks == 1 { &["path"] } else { &["intersect", "shadow"] };
    for k in kinds {
        let n = on_device.jobs_by_kind.get(&format!("{k} ({format})")).copied().unwrap_or(0);
        assert!(n > 0, "{cluster}, {blocks} blocks: the GPU device ran no {k} job in {format}: {:?}", on_device.jobs_by_kind);
    }
    // The spec keeps the CPU off the jobs that trace: every one ran on the GPU device.
    for d in report.devices.iter().filter(|d| d.name != device) {
        for k in ["path", "intersect", "shadow"] {
            assert!(
                !d.jobs_by_kind.keys().any(|key| key.starts_with(&format!("{k} ("))),
                "{cluster}, {blocks} blocks: {} ran {k} jobs: {:?}",
                d.name,
                d.jobs_by_kind
            );
        }
    }
    let mut worst = 0.0f32;
    for (p, q) in reference.rgb.iter().zip(&img.rgb) {
        for k in 0..3 {
            worst = worst.max((p[k] - q[k]).abs() / p[k].abs().max(q[k].abs()).max(1e-2));
        }
    }
    let mean: f32 = img.rgb.iter().map(|p| p[0] + p[1] + p[2]).sum::<f32>() / img.rgb.len() as f32;
    assert!(mean > 0.05, "{cluster}: the image is black");
    assert!(worst <= 1e-3, "{cluster}: a pixel differs from the CPU image by {worst} (relative)");
}

#[cfg(feature = "wgpu")]
#[test]
fn the_default_scene_on_a_wgpu_device_is_the_cpu_image() {
    same_image_with("workstation-wgpu.toml", "local.gpu", 1, "wgsl");
    same_image_with("workstation-wgpu.toml", "local.gpu", 4, "wgsl");
}

#[cfg(feature = "opencl")]
#[test]
fn the_default_scene_on_an_opencl_device_is_the_cpu_image() {
    same_image_with("workstation-opencl.toml", "local.gpu", 1, "opencl-c");
    same_image_with("workstation-opencl.toml", "local.gpu", 4, "opencl-c");
}
