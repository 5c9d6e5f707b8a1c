//! Streaming clients (`RenderSettings::stream`): each client asks for its next frame when its
//! last is composed, until the stream's time is up; every frame's samples all arrive, the
//! first frame is the image a single render makes, and throughput is measured after the
//! warm-up.

use kairos_pathtracer::render::{RenderSettings, Request, SceneView, Stream, render_requests};
use kairos_pathtracer::scene::default_scene;
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use std::path::PathBuf;

fn spec(name: &str) -> ClusterSpec {
    ClusterSpec::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/clusters").join(name), &kairos_pathtracer::registry()).unwrap()
}

fn run(stream: Option<Stream>, clients: u16) -> kairos_pathtracer::render::Rendered {
    let scene = default_scene(16, 16).unwrap();
    let parts = kairos_pathtracer::partition::partition(&scene.mesh, 4);
    let blocks: Vec<_> = parts.iter().enumerate().map(|(i, p)| kairos_pathtracer::block::SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera.clone() };
    let requests: Vec<Request> =
        (0..clients).map(|k| Request { camera: scene.camera.orbited(5.0 * k as f32).unwrap(), spp: 4, seed: k as u64 }).collect();
    let settings = RenderSettings { spp: 4, blocks: 4, stream, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Virtual, sched_time_scale: 0.0, validate: true, ..RunOptions::default() };
    render_requests(view, blocks, requests, settings, &spec("two-memories.toml"), &kairos_pathtracer::registry(), &opts).unwrap()
}

#[test]
fn streaming_clients_render_frame_after_frame_and_lose_no_sample() {
    let single = run(None, 2);
    let one_frame = single.report.app["samples_requested"].as_u64().unwrap();
    assert_eq!(single.report.app["frames_completed"], 2);
    let frame_time = single.report.makespan_s;
    let stream = Stream { duration: frame_time * 6.0, warmup: frame_time };
    let r = run(Some(stream), 2);
    let frames = r.report.app["frames_completed"].as_u64().unwrap();
    assert!(frames >= 6, "two clients over six single-frame times composed only {frames} frames");
    assert_eq!(r.report.app["samples_requested"].as_u64().unwrap(), frames * one_frame / 2, "every frame's samples were requested");
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"], "and every one arrived");
    assert!(r.report.makespan_s >= stream.duration, "frames were requested until the stream's end");
    for r in [&single, &r] {
        assert_eq!(r.report.app["rays_traced"], r.report.app["rays"], "every ray shot is traced to its end once");
        assert_eq!(r.report.jobs_beyond_estimate, 0, "every job created no more than its output estimate");
    }
    let steady = r.report.app["steady_rays_per_s"].as_f64().unwrap();
    let whole = r.report.app["rays_per_s"].as_f64().unwrap();
    assert!(steady > 0.5 * whole && steady < 2.0 * whole, "steady {steady} against the whole run's {whole}");
    for (a, b) in single.images.iter().zip(&r.images) {
        assert_eq!(a.rgb, b.rgb, "a client's image is its first frame, the one a single render makes");
    }
}

#[test]
fn the_window_opens_once_a_frame_per_client_is_composed() {
    let single = run(None, 3);
    let frame_time = single.report.makespan_s;
    // A warm-up far shorter than a frame: the window waits for the first frames instead.
    let early = Stream { duration: frame_time * 4.0, warmup: frame_time * 0.05 };
    let r = run(Some(early), 3);
    let open = r.report.app["window_start_s"].as_f64().unwrap();
    assert_eq!(r.report.app["window_steady"], true);
    assert!(open > 0.5 * frame_time, "the window opened at {open} s, before the first frames ({frame_time} s for all three)");
    assert!(r.report.app["all_first_frames_s"].as_f64().is_some(), "every client had its first frame");
    assert!(r.report.makespan_s >= open + early.window(), "clients streamed until the window closed");
    // A stream over before the first frames are in: the window opens at its end, marked.
    let short = Stream { duration: frame_time * 0.2, warmup: frame_time * 0.1 };
    let r = run(Some(short), 3);
    assert_eq!(r.report.app["window_steady"], false);
    assert_eq!(r.report.app["window_start_s"].as_f64().unwrap(), short.duration);
}

/// Five clients on five CPU threads of one memory: camera rays of every client for a block
/// would all join one queued job, which one thread runs while the rest idle and the clients
/// fall into step; new work runs apart instead while a thread idles.
#[test]
fn new_work_for_a_block_runs_apart_while_a_thread_idles() {
    const FIVE: &str = r#"
        name = "five"
        [[node]]
        name = "n"
        memory = [ { name = "ram", kind = "host", capacity = "4 GiB", holds = ["scene"] } ]
        compute = [ { name = "cpu", backend = "cpu", class = "core", count = 5, memory = "ram" } ]
    "#;
    let spec = ClusterSpec::parse(FIVE, "five.toml".as_ref(), &kairos_pathtracer::registry()).unwrap();
    let scene = default_scene(16, 16).unwrap();
    let parts = kairos_pathtracer::partition::partition(&scene.mesh, 4);
    let blocks: Vec<_> = parts.iter().enumerate().map(|(i, p)| kairos_pathtracer::block::SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera.clone() };
    let requests: Vec<Request> = (0..5).map(|k| Request { camera: scene.camera.orbited(5.0 * k as f32).unwrap(), spp: 2, seed: k as u64 }).collect();
    let settings =
        RenderSettings { spp: 2, blocks: 4, ray_weight: 100, stream: Some(Stream { duration: 4.0, warmup: 1.0 }), ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Virtual, sched_time_scale: 0.0, validate: true, ..RunOptions::default() };
    let r = render_requests(view, blocks, requests, settings, &spec, &kairos_pathtracer::registry(), &opts).unwrap();
    assert!(r.report.jobs_run_apart > 0, "no new work ran apart from a queued job");
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"], "and no sample was lost");
    assert_eq!(r.report.app["rays_traced"], r.report.app["rays"]);
}

/// A client's frame stays in its home memory, so every compose runs on the first node, and
/// the client's next frame starts there: a slow node behind 100 Mb, idle when a compose is
/// ready, does not take the client's frames with it (the scaling property's case in the
/// README, "Adding hardware").
#[test]
fn composes_stay_on_the_clients_home_node() {
    const TWO: &str = r#"
        name = "slow-neighbour"
        [[timing.speed]]
        class = "cpu0"
        factor = 0.3
        [[timing.speed]]
        class = "gpu0"
        factor = 5
        [[timing.speed]]
        class = "cpu1"
        factor = 0.3
        [[node]]
        name = "n0"
        nic = "11.5 MB/s"
        holds = { disk = ["scene"] }
        memory = [
            { name = "disk", kind = "disk", capacity = "1 TB" },
            { name = "ram", kind = "host", capacity = "8 GiB" },
            { name = "gpu", kind = "gpu", capacity = "1 GiB" },
        ]
        compute = [
            { name = "cpu", backend = "cpu", class = "cpu0", memory = "ram" },
            { name = "gpu", backend = "wgpu", class = "gpu0", memory = "gpu" },
        ]
        channel = [
            { from = "disk", to = "ram", kind = "disk", latency = "8 ms", bandwidth = "130 MB/s", duplex = true },
            { from = "ram", to = "gpu", kind = "pcie", latency = "10 us", bandwidth = "11 GB/s", duplex = true },
        ]
        [[node]]
        name = "n1"
        nic = "11.5 MB/s"
        memory = [
            { name = "disk", kind = "disk", capacity = "1 TB" },
            { name = "ram", kind = "host", capacity = "8 GiB" },
        ]
        compute = [ { name = "cpu", backend = "cpu", class = "cpu1", memory = "ram" } ]
        channel = [ { from = "disk", to = "ram", kind = "disk", latency = "8 ms", bandwidth = "130 MB/s", duplex = true } ]
        [[network]]
        name = "lan"
        attach = "ram"
        kind = "tcp"
        latency = "0.3 ms"
    "#;
    let spec = ClusterSpec::parse(TWO, "slow-neighbour.toml".as_ref(), &kairos_pathtracer::registry()).unwrap();
    let scene = default_scene(16, 16).unwrap();
    let parts = kairos_pathtracer::partition::partition(&scene.mesh, 4);
    let blocks: Vec<_> = parts.iter().enumerate().map(|(i, p)| kairos_pathtracer::block::SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera.clone() };
    let requests: Vec<Request> = (0..2).map(|k| Request { camera: scene.camera.orbited(5.0 * k as f32).unwrap(), spp: 2, seed: k as u64 }).collect();
    let settings =
        RenderSettings { spp: 2, blocks: 4, ray_weight: 100, stream: Some(Stream { duration: 4.0, warmup: 1.0 }), ..RenderSettings::default() };
    let opts =
        RunOptions { clock: ClockKind::Virtual, sched_time_scale: 0.0, stand_in: vec!["wgpu".into()], validate: true, ..RunOptions::default() };
    let r = render_requests(view, blocks, requests, settings, &spec, &kairos_pathtracer::registry(), &opts).unwrap();
    let composes = |prefix: &str| -> u64 {
        r.report.devices.iter().filter(|d| d.name.starts_with(prefix)).filter_map(|d| d.jobs_by_kind.get("compose (host)")).sum()
    };
    assert!(composes("n0.") > 10, "too few frames to tell: {:?}", r.report.devices);
    assert_eq!(composes("n1."), 0, "n1 composed frames: {:?}", r.report.devices);
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
}
