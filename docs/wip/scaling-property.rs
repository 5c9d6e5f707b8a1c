// The scaling property test of issue 12, kept here until it passes (it is not compiled:
// copy it to apps/pathtracer/tests/scaling.rs and run
// `cargo test --release -p kairos-pathtracer --test scaling`). It fails today on a cluster
// where a slow node behind 100 Mb is added (0.59x at 789e725 on one node of a 0.3 thread and
// a 5x GPU with a node of one 0.3 thread added, two clients; README "Adding hardware").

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
    prop_oneof![node().prop_map(Added::Node), any::<usize>().prop_map(Added::Thread), (any::<usize>(), 5.0f64..40.0).prop_map(|(i, s)| Added::Gpu(i, s))]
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

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]
    #[test]
    fn adding_a_device_or_a_node_never_lowers_steady_throughput(
        nodes in proptest::collection::vec(node(), 1..=3),
        add in added(),
        clients in 2u16..=6,
    ) {
        // The stream lasts 64 times what one frame per client takes on the smaller cluster.
        let (_, frame) = steady(&nodes, clients, None);
        // Eight frame times are not steady (blocks that a remote node fetches arrive late).
        let k = 64.0;
        let stream = Stream { duration: k * frame, warmup: k / 4.0 * frame };
        let (before, _) = steady(&nodes, clients, Some(stream));
        let more = grown(&nodes, &add);
        let (after, _) = steady(&more, clients, Some(stream));
        prop_assert!(before > 0.0);
        prop_assert!(after >= 0.95 * before, "{after:.4e} rays/s with {add:?} against {before:.4e} without (ratio {:.3})\n{}", after / before, toml(&more));
    }
}
