//! Adding hardware never makes the default scheduler slower: on random clusters (virtual
//! clock, planning free), a stream's steady throughput with one more device or one more
//! node is at least 95% of what it was without it (issue 12, "a property test for scaling").

use kairos_pathtracer::render::{RenderSettings, Request, SceneView, Stream, render_requests};
use kairos_pathtracer::scene::default_scene;
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use proptest::prelude::*;
use std::path::Path;

#[derive(Clone, Debug)]
struct Node {
    threads: u32,
    /// Relative to the reference core.
    cpu_speed: f64,
    /// A GPU's speed and memory (GiB), if the node has one.
    gpu: Option<(f64, u32)>,
    /// MB/s.
    nic: f64,
    /// Whether its disk holds the scene (the first node's always does).
    holds: bool,
}

fn node() -> impl Strategy<Value = Node> {
    (1u32..=4, 0.3f64..1.0, proptest::option::of((5.0f64..40.0, 1u32..=4)), prop_oneof![Just(11.5), Just(115.0)], any::<bool>())
        .prop_map(|(threads, cpu_speed, gpu, nic, holds)| Node { threads, cpu_speed, gpu, nic, holds })
}

/// What is added to the cluster.
#[derive(Clone, Debug)]
enum Added {
    Node(Node),
    /// A CPU thread on node `i % nodes`.
    Thread(usize),
    /// A GPU on node `i % nodes` (where it has none; else a thread).
    Gpu(usize, f64),
}

fn added() -> impl Strategy<Value = Added> {
    prop_oneof![
        node().prop_map(Added::Node),
        any::<usize>().prop_map(Added::Thread),
        (any::<usize>(), 5.0f64..40.0).prop_map(|(i, s)| Added::Gpu(i, s))
    ]
}

fn toml(nodes: &[Node]) -> String {
    let mut t = String::from("name = \"random\"\n");
    for (i, n) in nodes.iter().enumerate() {
        t += &format!("[[timing.speed]]\nclass = \"cpu{i}\"\nfactor = {}\n", n.cpu_speed);
        if let Some((s, _)) = n.gpu {
            t += &format!("[[timing.speed]]\nclass = \"gpu{i}\"\nfactor = {s}\n");
        }
    }
    for (i, n) in nodes.iter().enumerate() {
        t += &format!("[[node]]\nname = \"n{i}\"\nnic = \"{} MB/s\"\n", n.nic);
        if i == 0 || n.holds {
            t += "holds = { disk = [\"scene\"] }\n";
        }
        t += "memory = [\n    { name = \"disk\", kind = \"disk\", capacity = \"1 TB\" },\n    { name = \"ram\", kind = \"host\", capacity = \"8 GiB\" },\n";
        if let Some((_, gib)) = n.gpu {
            t += &format!("    {{ name = \"gpu\", kind = \"gpu\", capacity = \"{gib} GiB\" }},\n");
        }
        t += "]\ncompute = [\n";
        t += &format!("    {{ name = \"cpu\", backend = \"cpu\", class = \"cpu{i}\", count = {}, memory = \"ram\" }},\n", n.threads);
        if n.gpu.is_some() {
            t += &format!("    {{ name = \"gpu\", backend = \"wgpu\", class = \"gpu{i}\", memory = \"gpu\" }},\n");
        }
        t += "]\nchannel = [\n    { from = \"disk\", to = \"ram\", kind = \"disk\", latency = \"8 ms\", bandwidth = \"130 MB/s\", duplex = true },\n";
        if n.gpu.is_some() {
            t += "    { from = \"ram\", to = \"gpu\", kind = \"pcie\", latency = \"10 us\", bandwidth = \"11 GB/s\", duplex = true },\n";
        }
        t += "]\n";
    }
    if nodes.len() > 1 {
        t += "[[network]]\nname = \"lan\"\nattach = \"ram\"\nkind = \"tcp\"\nlatency = \"0.3 ms\"\n";
    }
    t
}

fn grown(nodes: &[Node], add: &Added) -> Vec<Node> {
    let mut more = nodes.to_vec();
    match add {
        Added::Node(n) => more.push(n.clone()),
        Added::Thread(i) => more[i % nodes.len()].threads += 1,
        Added::Gpu(i, s) => {
            let n = &mut more[i % nodes.len()];
            match n.gpu {
                None => n.gpu = Some((*s, 2)),
                Some(_) => n.threads += 1,
            }
        }
    }
    more
}

/// The stream's steady weighted rays per second, and the run's report for messages.
fn steady(nodes: &[Node], clients: u16, stream: Option<Stream>) -> (f64, f64) {
    let scene = default_scene(16, 16).unwrap();
    let parts = kairos_pathtracer::partition::partition(&scene.mesh, 4);
    let blocks: Vec<_> = parts.iter().enumerate().map(|(i, p)| kairos_pathtracer::block::SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera.clone() };
    let requests: Vec<Request> =
        (0..clients).map(|k| Request { camera: scene.camera.orbited(5.0 * k as f32).unwrap(), spp: 2, seed: k as u64 }).collect();
    let settings = RenderSettings { spp: 2, blocks: 4, ray_weight: 100, stream, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Virtual, sched_time_scale: 0.0, stand_in: vec!["wgpu".into()], ..RunOptions::default() };
    let spec = ClusterSpec::parse(&toml(nodes), Path::new("random.toml"), &kairos_pathtracer::registry()).unwrap();
    let r = render_requests(view, blocks, requests, settings, &spec, &kairos_pathtracer::registry(), &opts).unwrap();
    let steady = r.report.app.get("steady_rays_per_s").and_then(|v| v.as_f64()).unwrap_or(0.0);
    (steady, r.report.makespan_s)
}

/// Steady throughput before and after `add`, over a stream 64 times what one frame per
/// client takes on the smaller cluster (eight frame times are not steady: blocks that a
/// remote node fetches arrive late).
fn before_and_after(nodes: &[Node], add: &Added, clients: u16) -> (f64, f64) {
    let (_, frame) = steady(nodes, clients, None);
    let k = 64.0;
    let stream = Stream { duration: k * frame, warmup: k / 4.0 * frame };
    let (before, _) = steady(nodes, clients, Some(stream));
    let (after, _) = steady(&grown(nodes, add), clients, Some(stream));
    (before, after)
}

fn check(nodes: &[Node], add: &Added, clients: u16) -> Result<(), TestCaseError> {
    let (before, after) = before_and_after(nodes, add, clients);
    prop_assert!(before > 0.0);
    prop_assert!(
        after >= 0.95 * before,
        "{after:.4e} rays/s with {add:?} against {before:.4e} without (ratio {:.3})\n{}",
        after / before,
        toml(&grown(nodes, add))
    );
    Ok(())
}

/// Random clusters of one to three nodes and what is added to them. The same cases every
/// run unless `PROPTEST_RNG_SEED` names another seed; `PROPTEST_CASES` sets how many (8).
#[test]
#[ignore = "minutes in the debug profile; .ci/run runs it in release"]
fn adding_a_device_or_a_node_never_lowers_steady_throughput() {
    let seeded = std::env::var("PROPTEST_RNG_SEED").is_ok();
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(8);
    let config = ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() };
    let config = if seeded { config } else { ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..config } };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let cases = (proptest::collection::vec(node(), 1..=3), added(), 2u16..=6);
    runner.run(&cases, |(nodes, add, clients)| check(&nodes, &add, clients)).unwrap_or_else(|e| panic!("{e}"));
}

/// The case the property found first (README "Adding hardware"): a node of a slow thread
/// behind 100 Mb, without the scene, beside one of a slow thread and a 5x GPU. New frames
/// started on the idle slow node, and their clients waited on it (0.34x, later 0.59x).
#[test]
fn a_slow_node_behind_a_slow_link_does_not_slow_a_stream() {
    let fast = Node { threads: 1, cpu_speed: 0.3, gpu: Some((5.0, 2)), nic: 11.5, holds: true };
    let slow = Node { threads: 1, cpu_speed: 0.3, gpu: None, nic: 11.5, holds: false };
    check(&[fast], &Added::Node(slow), 2).unwrap();
}
