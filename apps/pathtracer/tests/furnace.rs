//! Known answers: inside a closed box whose walls all emit radiance 1 and reflect albedo ρ,
//! every pixel sees Σ_{k<D} ρ^k with at most D path segments, and 1/(1−ρ) without a limit
//! (Russian roulette must not bias it).

use glam::Vec3;
use kairos_pathtracer::camera::{Camera, FovAxis};
use kairos_pathtracer::render::{RenderSettings, render};
use kairos_pathtracer::scene::{Material, Scene};
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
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

fn mean_radiance(albedo: f32, max_depth: i32, spp: u32, blocks: usize) -> f64 {
    let spec =
        ClusterSpec::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/clusters/workstation.toml"), &kairos_pathtracer::registry())
            .unwrap();
    let settings = RenderSettings { spp, max_depth, blocks, seed: 3, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Real, validate: true, ..RunOptions::default() };
    let r = render(furnace(albedo), settings, &spec, &kairos_pathtracer::registry(), &opts).unwrap();
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
    let sum: f64 = r.image().rgb.iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).sum();
    sum / r.image().rgb.len() as f64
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
