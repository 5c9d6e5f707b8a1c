//! Known answers: inside a closed box whose walls all emit radiance 1 and reflect albedo ρ,
//! every pixel sees Σ_{k<D} ρ^k with at most D path segments, and 1/(1−ρ) without a limit
//! (Russian roulette must not bias it). And the textbook furnace: a convex diffuse object of
//! albedo ρ under a constant environment of radiance 1 reads ρ on every pixel it covers
//! (it cannot see itself), and at ρ = 1 it vanishes into the background.

use glam::Vec3;
use kairos_pathtracer::camera::{Camera, FovAxis};
use kairos_pathtracer::render::{RenderSettings, render};
use kairos_pathtracer::scene::{Material, Scene};
use kairos_runtime::{ClockKind, ClusterSpec, Report, RunOptions};
use std::path::PathBuf;

/// A unit cube of emitting, reflecting walls, every triangle wound to face inwards: the
/// outward [-1, 1]³ cube of `shapes`, halved, moved to [0, 1]³ and turned inside out.
fn furnace(albedo: f32) -> Scene {
    let mut mesh = kairos_pathtracer::scene::shapes::cube();
    for p in &mut mesh.positions {
        *p = *p * 0.5 + Vec3::splat(0.5);
    }
    for t in &mut mesh.triangles {
        t.swap(1, 2);
    }
    let n = mesh.triangles.len();
    let camera = Camera::look_at(Vec3::new(0.5, 0.5, 0.8), Vec3::new(0.5, 0.5, 0.0), Vec3::Y, 70.0, FovAxis::X, 16, 16).unwrap();
    Scene::new(mesh, vec![0; n], vec![Material { albedo: Vec3::splat(albedo), emission: Vec3::ONE, two_sided: true }], camera)
}

fn rendered(scene: Scene, max_depth: i32, spp: u32, blocks: usize) -> kairos_pathtracer::render::Image {
    rendered_on("workstation.toml", scene, max_depth, spp, blocks).unwrap().0
}

/// On the cluster `spec` (a file of specs/clusters); an error where it cannot be opened.
fn rendered_on(spec: &str, scene: Scene, max_depth: i32, spp: u32, blocks: usize) -> Result<(kairos_pathtracer::render::Image, Report), String> {
    let spec = ClusterSpec::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/clusters").join(spec), &kairos_pathtracer::registry())
        .map_err(|e| e.to_string())?;
    let settings = RenderSettings { spp, max_depth, blocks, seed: 3, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Real, validate: true, ..RunOptions::default() };
    let r = render(scene, settings, &spec, &kairos_pathtracer::registry(), &opts).map_err(|e| e.to_string())?;
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
    Ok((r.image().clone(), r.report))
}

fn mean(img: &kairos_pathtracer::render::Image) -> f64 {
    img.rgb.iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).sum::<f64>() / img.rgb.len() as f64
}

fn mean_radiance(albedo: f32, max_depth: i32, spp: u32, blocks: usize) -> f64 {
    let img = rendered(furnace(albedo), max_depth, spp, blocks);
    let sum: f64 = img.rgb.iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).sum();
    sum / img.rgb.len() as f64
}

/// A cube of albedo ρ seen corner-on under a sky of radiance 1, and for each pixel whether
/// its whole footprint (its four corners' rays) lands on the cube.
fn sky_furnace(albedo: f32) -> (Scene, Vec<bool>) {
    let mesh = kairos_pathtracer::scene::shapes::cube();
    let n = mesh.triangles.len();
    let camera = Camera::look_at(Vec3::new(2.5, 2.0, 3.0), Vec3::ZERO, Vec3::Y, 45.0, FovAxis::X, 24, 24).unwrap();
    let on_cube = |px: f32, py: f32| {
        let (o, d) = (camera.origin, camera.direction(px, py));
        let (t0, t1) = ((Vec3::splat(-1.0) - o) / d, (Vec3::ONE - o) / d);
        t0.min(t1).max_element() < t0.max(t1).min_element()
    };
    let covered = (0..24 * 24)
        .map(|p| {
            let (x, y) = ((p % 24) as f32, (p / 24) as f32);
            [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].iter().all(|(dx, dy)| on_cube(x + dx, y + dy))
        })
        .collect();
    let mut scene = Scene::new(mesh, vec![0; n], vec![Material::diffuse(Vec3::splat(albedo))], camera);
    scene.lights.environment = Vec3::ONE;
    (scene, covered)
}

#[test]
fn a_convex_object_under_a_constant_sky_reads_its_albedo() {
    for (albedo, max_depth) in [(0.5, 2), (0.5, -1), (0.8, 5), (1.0, -1)] {
        let (scene, covered) = sky_furnace(albedo);
        assert!(covered.iter().filter(|c| **c).count() > 100, "the cube fills much of the frame");
        let img = rendered(scene, max_depth, 16, 3);
        for (p, (rgb, on)) in img.rgb.iter().zip(&covered).enumerate() {
            // Both strategies see the sky unoccluded with equal densities and every path leaves
            // after one bounce (before Russian roulette starts): each sample is ρ exactly, so
            // the tolerance is float error, not noise.
            let want = if *on {
                albedo
            } else if albedo == 1.0 {
                1.0
            } else {
                continue;
            };
            assert!(rgb.iter().all(|c| (c - want).abs() < 1e-4), "albedo {albedo}, depth {max_depth}, pixel {p}: {rgb:?}, want {want}");
        }
        let corner = img.rgb[0];
        assert!(covered[0] || corner == [1.0; 3], "a background pixel sees the sky: {corner:?}");
    }
}

#[test]
fn truncated_paths_give_the_truncated_series() {
    for (depth, want) in [(1, 1.0), (2, 1.5), (3, 1.75)] {
        let got = mean_radiance(0.5, depth, 64, 4);
        eprintln!("max depth {depth}: {got} (expected {want})");
        assert!((got / want - 1.0).abs() < 0.005, "max depth {depth}: {got} instead of {want}");
    }
}

#[test]
fn russian_roulette_leaves_the_full_solution_unbiased() {
    let got = mean_radiance(0.5, -1, 128, 2);
    eprintln!("unlimited: {got} (expected 2)");
    assert!((got / 2.0 - 1.0).abs() < 0.006, "{got} instead of 2");
}

/// The known answers with GPU devices tracing (wgpu on lavapipe, OpenCL on PoCL where there
/// is no GPU): the truncated series in a closed furnace, whole paths in one block and as
/// wavefronts in four, and the sky furnace's exact albedo; the GPU device must have traced.
#[test]
fn the_known_answers_hold_on_each_gpu_backend() {
    'spec: for (spec, enabled) in [("workstation-wgpu.toml", cfg!(feature = "wgpu")), ("workstation-opencl.toml", cfg!(feature = "opencl"))] {
        if !enabled {
            continue;
        }
        for blocks in [1, 4] {
            let (img, report) = match rendered_on(spec, furnace(0.5), 2, 32, blocks) {
                Ok(x) => x,
                Err(e) if e.contains("no GPU adapter") || e.contains("no OpenCL") => {
                    assert!(std::env::var("CI").as_deref() != Ok("true"), "no device for {spec} in CI: {e}");
                    eprintln!("skipped: {e}");
                    continue 'spec;
                }
                Err(e) => panic!("{spec}: {e}"),
            };
            let got = mean(&img);
            assert!((got / 1.5 - 1.0).abs() < 0.01, "{spec}, {blocks} blocks: {got} instead of 1.5");
            let gpu = report.devices.iter().find(|d| d.name == "local.gpu").expect("the spec's GPU device");
            assert!(gpu.jobs_by_kind.iter().any(|(k, n)| !k.ends_with("(host)") && *n > 0), "{spec}: the GPU traced nothing: {:?}", gpu.jobs_by_kind);
        }
        let (scene, covered) = sky_furnace(0.8);
        let (img, _) = rendered_on(spec, scene, 5, 16, 3).unwrap_or_else(|e| panic!("{spec}: {e}"));
        for (p, (rgb, on)) in img.rgb.iter().zip(&covered).enumerate() {
            if *on {
                assert!(rgb.iter().all(|c| (c - 0.8).abs() < 1e-4), "{spec}, pixel {p}: {rgb:?}, want 0.8");
            }
        }
    }
}
