//! The image does not depend on how it was computed: blocks, scheduler, workers, clock. One
//! block traces whole paths in one job (`render::paths`); more blocks trace them as
//! wavefronts of jobs.

use kairos_pathtracer::block::SceneBlock;
use kairos_pathtracer::partition::partition;
use kairos_pathtracer::render::{Image, RenderSettings, Request, SceneView, render, render_requests};
use kairos_pathtracer::scene::default_scene;
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use std::path::PathBuf;

fn spec(name: &str) -> ClusterSpec {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/clusters").join(name);
    ClusterSpec::load(&p, &kairos_pathtracer::registry()).unwrap()
}

fn image(blocks: usize, cluster: &str, scheduler: &str, clock: ClockKind) -> Image {
    let scene = default_scene(16, 16).unwrap();
    let settings = RenderSettings { spp: 64, blocks, tile: 97, ..RenderSettings::default() };
    // Validating every planning round of 84 devices costs minutes; the scheduler tests do that.
    let validate = !cluster.starts_with("hpg17");
    let opts = RunOptions { clock, scheduler: scheduler.into(), validate, sched_time_scale: 0.0, ..RunOptions::default() };
    let mut r = render(scene, settings, &spec(cluster), &kairos_pathtracer::registry(), &opts)
        .unwrap_or_else(|e| panic!("{blocks} blocks, {cluster}, {scheduler}: {e}"));
    assert_eq!(r.report.app["samples_requested"], 16 * 16 * 64);
    // Every sample's path ended exactly once, whatever ran it.
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"], "{blocks} blocks, {cluster}, {scheduler}");
    assert!(r.report.app["rays"].as_u64().unwrap() > 16 * 16 * 64);
    r.images.swap_remove(0)
}

fn max_rel_diff(a: &Image, b: &Image) -> f32 {
    let mut worst = 0.0f32;
    for (p, q) in a.rgb.iter().zip(&b.rgb) {
        for k in 0..3 {
            let d = (p[k] - q[k]).abs() / p[k].abs().max(q[k].abs()).max(1e-3);
            worst = worst.max(d);
        }
    }
    worst
}

#[test]
fn same_image_whatever_blocks_scheduler_workers_or_clock() {
    let reference = image(1, "single-core.toml", "round-robin", ClockKind::Real);
    let mean: f32 = reference.rgb.iter().map(|p| p[0] + p[1] + p[2]).sum::<f32>() / reference.rgb.len() as f32;
    assert!(mean > 0.05, "the image is black: {mean}");
    for (blocks, cluster, sched, clock) in [
        (8, "single-core.toml", "gmb", ClockKind::Real),
        (1, "workstation.toml", "gmb", ClockKind::Real),
        (1, "hpg17-fig7.toml", "gmb", ClockKind::Virtual),
        (64, "workstation.toml", "gmb", ClockKind::Real),
        (8, "workstation.toml", "round-robin", ClockKind::Real),
        (8, "two-memories.toml", "gmb", ClockKind::Real),
        (8, "hpg17-fig7.toml", "gmb", ClockKind::Virtual),
        (8, "two-memories.toml", "heft", ClockKind::Real),
        (8, "two-memories.toml", "budge", ClockKind::Real),
        (8, "two-memories.toml", "navratil-loadanyonce", ClockKind::Real),
        (8, "two-memories.toml", "navratil-loadonce", ClockKind::Real),
        (8, "hpg17-fig7.toml", "heft", ClockKind::Virtual),
        (8, "hpg17-fig7.toml", "budge", ClockKind::Virtual),
        (8, "hpg17-fig7.toml", "navratil-loadanyonce", ClockKind::Virtual),
    ] {
        let img = image(blocks, cluster, sched, clock);
        let d = max_rel_diff(&reference, &img);
        assert!(d <= 1e-5, "{blocks} blocks, {cluster}, {sched}, {clock:?}: max relative difference {d}");
    }
}

#[test]
fn a_different_seed_gives_a_different_image() {
    let scene = default_scene(16, 16).unwrap();
    let opts = RunOptions { validate: true, ..RunOptions::default() };
    let a = render(
        scene.clone(),
        RenderSettings { spp: 4, seed: 1, ..RenderSettings::default() },
        &spec("single-core.toml"),
        &kairos_pathtracer::registry(),
        &RunOptions { clock: ClockKind::Real, ..opts.clone() },
    )
    .unwrap();
    let b = render(
        scene,
        RenderSettings { spp: 4, seed: 2, ..RenderSettings::default() },
        &spec("single-core.toml"),
        &kairos_pathtracer::registry(),
        &RunOptions { clock: ClockKind::Real, ..opts },
    )
    .unwrap();
    assert!(max_rel_diff(a.image(), b.image()) > 0.1);
}

#[test]
fn prediction_and_concurrent_clients_leave_images_unchanged() {
    let reference = image(8, "workstation.toml", "gmb", ClockKind::Real);
    let registry = kairos_pathtracer::registry();
    for (cluster, clock) in [("workstation.toml", ClockKind::Real), ("hpg17-fig7.toml", ClockKind::Virtual)] {
        let settings = RenderSettings { spp: 64, blocks: 8, tile: 97, ..RenderSettings::default() };
        let opts = RunOptions { clock, predict_depth: 2, validate: !cluster.starts_with("hpg17"), sched_time_scale: 0.0, ..RunOptions::default() };
        let r = render(default_scene(16, 16).unwrap(), settings, &spec(cluster), &registry, &opts).unwrap();
        let d = max_rel_diff(&reference, r.image());
        assert!(d <= 1e-5, "prediction depth 2 on {cluster}: max relative difference {d}");
        let p = &r.report.app["ray_prediction"];
        assert!(p["jobs_checked"].as_u64().unwrap() > 0 && p["ray_accuracy"].as_f64().unwrap() > 0.0, "{p}");
        assert!(r.report.prediction.predicted > 0, "{:?}", r.report.prediction);
    }
    // Two clients in flight at once: each frame is the one its request gives alone.
    let scene = default_scene(16, 16).unwrap();
    let view = || SceneView { materials: scene.materials.clone(), lights: scene.lights.clone(), camera: scene.camera.clone() };
    let blocks = || partition(&scene.mesh, 8).iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect::<Vec<_>>();
    let requests = vec![
        Request { camera: scene.camera.clone(), spp: 64, seed: 0 },
        Request { camera: scene.camera.orbited(10.0).unwrap().resized(12, 20).unwrap(), spp: 16, seed: 5 },
    ];
    let settings = RenderSettings { tile: 97, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Real, validate: true, ..RunOptions::default() };
    let both = render_requests(view(), blocks(), requests.clone(), settings.clone(), &spec("workstation.toml"), &registry, &opts).unwrap();
    assert_eq!(both.report.app["clients"], 2);
    assert_eq!(both.report.app["samples_requested"], 16 * 16 * 64 + 12 * 20 * 16);
    assert_eq!(both.report.app["samples_accumulated"], both.report.app["samples_requested"]);
    assert!(max_rel_diff(&reference, &both.images[0]) <= 1e-5);
    let alone = render_requests(view(), blocks(), vec![requests[1].clone()], settings, &spec("workstation.toml"), &registry, &opts).unwrap();
    assert_eq!((both.images[1].width, both.images[1].height), (12, 20));
    assert!(max_rel_diff(&alone.images[0], &both.images[1]) <= 1e-5);
}
