//! A synthetic ray-like workload for tests and benchmarks: scene blocks (replicable),
//! queues of "rays" (mergeable), and one job kind that processes a block's queue and sends
//! each ray on to its next block. Each ray's path depends only on its id, so what must be
//! processed is known in advance, whatever the scheduler, merging, devices or clock:
//! [`Workload::check`] tells whether every (ray, hop) was processed exactly once.

use crate::*;
use parking_lot::Mutex;
use std::sync::Arc;

/// Bytes per ray in a queue.
pub const RAY_BYTES: u64 = 32;

/// The payload of a queue: (ray, hop) pairs.
#[derive(Clone, Debug)]
pub struct Rays(pub Vec<(u32, u32)>); // (ray, hop)

/// How many blocks ray `ray` visits.
pub fn lifetime(ray: u32, seed: u64) -> u32 {
    (rng::hash(&[seed, ray as u64]) % 4) as u32 + 1
}

/// The block ray `ray` visits at hop `hop`.
pub fn block_of(ray: u32, hop: u32, seed: u64, blocks: usize) -> usize {
    (rng::hash(&[seed, ray as u64, hop as u64, 7]) % blocks as u64) as usize
}

/// The registered workload and what it must process.
pub struct Workload {
    pub kind: KindId,
    pub log: Arc<Mutex<Vec<(u32, u32)>>>,
    pub expected: Vec<(u32, u32)>,
}

impl std::fmt::Debug for Workload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workload").field("expected", &self.expected.len()).finish()
    }
}

/// Registers the classes and the kind, adds `sizes.len()` blocks at `homes`, and submits
/// the first queue of each block (rays `0..rays` spread by their first block).
pub fn ray_workload(rt: &mut Runtime, sizes: &[u64], homes: &[MemId], rays: u32, seed: u64) -> Workload {
    let block = rt.add_data_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
    let queue = rt.add_data_class(DataClass {
        name: "queue".into(),
        semantics: Semantics::Mergeable,
        merge: Some(Arc::new(|parts: Vec<Payload>| {
            let mut all = Vec::new();
            for p in parts {
                all.extend_from_slice(&p.downcast_ref::<Rays>().expect("rays").0);
            }
            Arc::new(Rays(all)) as Payload
        })),
    });
    let nblocks = sizes.len();
    let block_ids: Vec<DataId> = sizes
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            rt.add_data(DataInfo { name: format!("block{i}"), class: block, size: Bytes(s), merge_key: 0, tag: None }, Arc::new(i), &[homes[i]])
        })
        .collect();
    let log = Arc::new(Mutex::new(Vec::new()));
    let log2 = log.clone();
    let ids = block_ids.clone();
    let kind_slot = Arc::new(Mutex::new(None::<KindId>));
    let ks = kind_slot.clone();
    let kind = rt.add_kind(JobKind {
        source: false,
        name: "trace".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(move |ctx: &mut JobCtx| {
            let b = *ctx.input::<usize>(0);
            let rays = ctx.input::<Rays>(1).0.clone();
            let mut next: Vec<Vec<(u32, u32)>> = vec![Vec::new(); nblocks];
            {
                let mut log = log2.lock();
                for &(r, hop) in &rays {
                    if block_of(r, hop, seed, nblocks) != b {
                        return Err(format!("ray {r} hop {hop} in the queue of block {b}"));
                    }
                    log.push((r, hop));
                    if hop + 1 < lifetime(r, seed) {
                        next[block_of(r, hop + 1, seed, nblocks)].push((r, hop + 1));
                    }
                }
            }
            ctx.consume(1);
            let me = ks.lock().expect("kind registered");
            for (nb, rs) in next.into_iter().enumerate() {
                if rs.is_empty() {
                    continue;
                }
                let size = Bytes(rs.len() as u64 * RAY_BYTES);
                let q = ctx.create(DataInfo { name: format!("q{nb}"), class: queue, size, merge_key: nb as u64, tag: None }, Arc::new(Rays(rs)));
                // A queue's rays at most all go on: its size bounds what the job creates.
                ctx.spawn(SpawnReq { kind: me, inputs: vec![DataRef::Existing(ids[nb]), q], after: vec![], output_estimate: size });
            }
            Ok(())
        })),
        cost: ExecParams::linear(Seconds(1e-4), vec![1e-10, 1e-8]),
    });
    *kind_slot.lock() = Some(kind);
    let mut first: Vec<Vec<(u32, u32)>> = vec![Vec::new(); nblocks];
    let mut expected = Vec::new();
    for r in 0..rays {
        first[block_of(r, 0, seed, nblocks)].push((r, 0));
        for h in 0..lifetime(r, seed) {
            expected.push((r, h));
        }
    }
    for (b, rs) in first.into_iter().enumerate() {
        if rs.is_empty() {
            continue;
        }
        let size = Bytes(rs.len() as u64 * RAY_BYTES);
        let home = homes[b];
        let q = rt.add_data(DataInfo { name: format!("q{b}"), class: queue, size, merge_key: b as u64, tag: None }, Arc::new(Rays(rs)), &[home]);
        rt.submit(JobSpec { kind, inputs: vec![block_ids[b], q], output_estimate: size, ..Default::default() });
    }
    expected.sort();
    Workload { kind, log, expected }
}

impl Workload {
    /// Every (ray, hop) processed exactly once.
    pub fn check(&self) -> Result<(), String> {
        let mut got = self.log.lock().clone();
        got.sort();
        if got == self.expected {
            return Ok(());
        }
        let dup = got.windows(2).filter(|w| w[0] == w[1]).count();
        Err(format!("processed {} (ray, hop) pairs, expected {} ({dup} duplicates)", got.len(), self.expected.len()))
    }
}

/// A registry for virtual-clock tests: the runtime's schedulers, and each of `computes` a
/// compute backend known by name whose devices run host kernels (no backend is in it).
pub fn registry(computes: &[&str]) -> Registry {
    let mut r = Registry::new();
    for c in computes {
        r.add_known_compute(c, &[KernelFormat::HOST], "a test's simulated device").expect("distinct names");
    }
    r
}
