//! How a scene is cut follows from its size and the memories it must fit: one block when it
//! fits, the fewest that fit otherwise.

use kairos_pathtracer::render::{RenderSettings, Request, estimated_scene_bytes, fitting_blocks, render};
use kairos_pathtracer::scene::default_scene;
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};

/// One node, two CPU workers in `capacity` bytes of RAM, the scene on its disk.
fn machine(capacity: u64) -> ClusterSpec {
    let text = format!(
        r#"
        name = "small"
        [[node]]
        name = "n"
        memory = [ {{ name = "disk", kind = "disk", capacity = "1 TB", holds = ["scene"] }},
                   {{ name = "ram", kind = "host", capacity = "{capacity} B" }} ]
        compute = [ {{ name = "cpu", backend = "cpu", class = "core", count = 2, memory = "ram" }} ]
        channel = [ {{ from = "disk", to = "ram", kind = "disk", latency = "1 ms", bandwidth = "500 MB/s" }} ]
        "#
    );
    ClusterSpec::parse(&text, "small.toml".as_ref(), &kairos_pathtracer::registry()).unwrap()
}

#[test]
fn a_scene_that_fits_is_one_block_and_one_that_does_not_is_cut_to_fit() {
    let scene = default_scene(32, 32).unwrap();
    let settings = RenderSettings { spp: 4, tile: 256, ..RenderSettings::default() };
    let requests = vec![Request { camera: scene.camera.clone(), spp: 4, seed: 0 }];
    let roomy = fitting_blocks(&scene, &machine(1 << 30), &requests, &settings);
    assert_eq!(roomy.blocks, 1, "{}", roomy.why);

    // Room for four jobs' queues with their results and the film, and half the scene.
    let beside = 4 * (4 * 256 * 4 * 96) + 32 * 32 * 24;
    let scene_bytes = estimated_scene_bytes(&scene, &settings);
    let tight = machine(beside + scene_bytes / 2);
    let cut = fitting_blocks(&scene, &tight, &requests, &settings);
    assert!(cut.blocks > 1, "{}", cut.why);
    // The virtual clock: an in-memory scene stands for the block store on the disk. Planning
    // free, so that the run does not depend on this machine's load: with planning's wall time
    // charged, about one run in forty under load stalled with two queued jobs placed nowhere
    // (a liveness bug of tight memories under charged planning, not of the cut; open).
    let opts = RunOptions { validate: true, clock: ClockKind::Virtual, sched_time_scale: 0.0, ..RunOptions::default() };
    let reg = kairos_pathtracer::registry();
    let r = render(scene.clone(), RenderSettings { blocks: cut.blocks, ..settings.clone() }, &tight, &reg, &opts);
    let r = r.unwrap_or_else(|e| panic!("{} blocks do not fit where they were chosen to: {e}", cut.blocks));
    assert_eq!(r.report.app["blocks"], cut.blocks);
    // The fewest: with room for the whole scene beside the same queues, one block.
    let enough = fitting_blocks(&scene, &machine(beside + scene_bytes + 1), &requests, &settings);
    assert_eq!(enough.blocks, 1, "{}", enough.why);
}
