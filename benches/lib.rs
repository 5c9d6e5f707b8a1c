//! Set-ups shared by the benchmarks and experiment runners.

use kairos_runtime::job::JobTable;
use kairos_runtime::*;
use std::sync::Arc;

/// One planning problem: the paper's cluster with a scene in `blocks` blocks on every disk,
/// and `jobs` queued ray-intersection jobs whose ray queues sit in the nodes' RAM.
#[derive(Debug)]
pub struct PlanningProblem {
    pub dcg: Dcg,
    pub model: TimingModel,
    pub kinds: Vec<JobKind>,
    pub data: DataTable,
    pub jobs: JobTable,
    pub sched: Schedule,
    pub runnable: Vec<Vec<bool>>,
}

/// Bytes of one ray in a queue, and rays per queued job.
pub const RAY_BYTES: u64 = 32;
pub const RAYS_PER_JOB: u64 = 65_536;

pub fn fig7_problem(root: &std::path::Path, blocks: usize, jobs: usize, seed: u64) -> PlanningProblem {
    let mut reg = Registry::new();
    for (role, names) in [(Role::Compute, &["wgpu"][..]), (Role::Memory, &["disk", "gpu"][..]), (Role::Channel, &["disk", "pcie", "tcp"][..])] {
        for n in names {
            reg.add_known(role, n, "bench").unwrap();
        }
    }
    reg.add_known_memory("host", MemoryProps::HOST, "bench").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "bench").unwrap();
    let spec = ClusterSpec::load(&root.join("specs/clusters/hpg17-fig7.toml"), &reg).expect("hpg17-fig7 spec");
    let dcg = Dcg::from_spec(&spec);
    // A reference core traces ~2 M incoherent rays/s: 16 ns a ray, 0.5 ns a queue byte.
    let kinds = vec![JobKind {
        source: false,
        name: "intersect".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(50e-6), vec![0.0, 0.5e-9]),
    }];
    let mut rt = Runtime::new(&spec);
    rt.add_kind(kinds[0].clone());
    let model = rt.timing_model();
    let mut data = DataTable::default();
    let scene = data.add_class(DataClass { name: "scene".into(), semantics: Semantics::Replicable, merge: None });
    let queue =
        data.add_class(DataClass { name: "rays".into(), semantics: Semantics::Mergeable, merge: Some(Arc::new(|mut v: Vec<Payload>| v.remove(0))) });
    let mut sched = Schedule::new(&dcg);
    // Boeing 777 in the paper: 26.5 GiB in 129 blocks, about 205 MiB each.
    let block_size = Bytes(26_500 * (1 << 20) / 129);
    let disks = dcg.holders("scene");
    let block_ids: Vec<DataId> = (0..blocks)
        .map(|i| {
            let d = data.add(DataInfo { name: format!("block{i}"), class: scene, size: block_size, merge_key: 0, tag: Some("scene".into()) });
            for &m in &disks {
                sched.place_initial(m, d, block_size, false, Seconds::ZERO).expect("block fits on disk");
            }
            d
        })
        .collect();
    let rams: Vec<MemId> = dcg.mem_ids().filter(|&m| dcg.memory(m).kind == "host").collect();
    let mut table = JobTable::default();
    let mut s = seed;
    for i in 0..jobs {
        let b = (rng::splitmix64(&mut s) % blocks as u64) as usize;
        let at = rams[(rng::splitmix64(&mut s) % rams.len() as u64) as usize];
        let size = Bytes(RAYS_PER_JOB * RAY_BYTES);
        let q = data.add(DataInfo { name: format!("q{i}"), class: queue, size, merge_key: b as u64, tag: None });
        sched.place_initial(at, q, size, false, Seconds::ZERO).expect("queue fits in RAM");
        table.submit(
            JobSpec { kind: KindId(0), inputs: vec![block_ids[b], q], output_estimate: size, size_hint: None, after: vec![] },
            None,
            false,
            Seconds::ZERO,
        );
    }
    // The kind runs on every device: the CPU threads, and the GPUs as host-kernel stand-ins.
    let runnable = vec![vec![true; dcg.computes().len()]];
    PlanningProblem { dcg, model, kinds, data, jobs: table, sched, runnable }
}

impl PlanningProblem {
    /// Plans one round with `sched` at time 0; returns the number of E-jobs placed.
    pub fn plan(&mut self, sched: &mut dyn kairos_runtime::sched::Scheduler) -> usize {
        let mut ctx = kairos_runtime::sched::PlanCtx::new(
            Seconds::ZERO,
            &self.dcg,
            &self.model,
            &self.kinds,
            &self.data,
            &mut self.jobs,
            &mut self.sched,
            &self.runnable,
        );
        sched.plan(&mut ctx).expect("plannable");
        ctx.placed.len()
    }
}
