//! Budge, Bernardin, Stuart, Sengupta, Joy & Owens, "Out-of-core data management for path
//! tracing on hybrid resources", Computer Graphics Forum 28(2), 2009
//! (`../shared/BASELINES.md`).
//!
//! - Image-space decomposition across nodes: jobs that carry no rays yet (no mergeable
//!   input: a frame's request, a tile's ray generation) are dealt to the nodes in turn, in
//!   the order they arrive; every job that carries rays (a mergeable input: a ray, hit,
//!   shadow or splat queue) runs on the node that holds its rays, so every ray descended
//!   from a node's pixels stays on that node. Nodes never exchange rays; they fetch scene
//!   blocks, from their own disk or from the master, by direct transfer.
//! - Within a node, work is queues of rays per (kernel, block); a processor that falls idle
//!   takes the queue of highest priority, whole (every job in it), which grows with its fill
//!   and doubles when its block is already resident in that processor's memory. Processors whose memory is not
//!   host memory (GPUs) weigh fill once more, favouring large queues to amortise uploads.
//! - Caching is the runtime's residency (disk → host → device memory, least recently
//!   released first, blocks in use pinned), which is what the paper's two LRU levels do.
//!
//! Readings taken where the paper's text was not at hand: the priority's exact form (fill ×
//! residency, above) is ours; a processor takes one queue at a time, up to the horizon of
//! planned work, which is how "takes the queue of highest priority when idle" maps onto a
//! timeline.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::data::Semantics;
use crate::dcg::DevId;
use crate::job::JobId;
use crate::route::RoutePolicy;
use crate::units::Seconds;
use std::collections::{BTreeMap, HashMap};

#[derive(Debug)]
pub struct Budge {
    horizon: Seconds,
    /// The node each ray-less job was dealt to, and the next node in turn.
    dealt: HashMap<JobId, usize>,
    next_node: usize,
}

impl Budge {
    pub fn new(horizon: Seconds) -> Budge {
        Budge { horizon, dealt: HashMap::new(), next_node: 0 }
    }

    /// The node a job must run on.
    fn node_of(&mut self, ctx: &PlanCtx<'_>, j: JobId, nodes: &[usize]) -> usize {
        let job = ctx.jobs.get(j);
        let rays = job.inputs.iter().copied().find(|&x| ctx.data.semantics(x) == Semantics::Mergeable);
        if let Some(x) = rays
            && let Some((m, _)) = ctx.sched.sources(x).first()
        {
            return ctx.dcg.memory(*m).node;
        }
        *self.dealt.entry(j).or_insert_with(|| {
            let n = nodes[self.next_node % nodes.len()];
            self.next_node += 1;
            n
        })
    }
}

impl Scheduler for Budge {
    fn name(&self) -> &str {
        "budge"
    }

    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let limit = ctx.now + self.horizon;
        let mut nodes: Vec<usize> = ctx.dcg.dev_ids().map(|d| ctx.dcg.compute(d).node).collect();
        nodes.sort();
        nodes.dedup();
        let mut by_node: BTreeMap<usize, Vec<JobId>> = BTreeMap::new();
        for j in ctx.queue() {
            let mut n = self.node_of(ctx, j, &nodes);
            // A job no processor of its node can run goes to the first node that can.
            let kind = ctx.jobs.get(j).kind;
            let runs_on =
                |ctx: &PlanCtx<'_>, n: usize| ctx.dcg.dev_ids().any(|d| ctx.dcg.compute(d).node == n && ctx.can_run(kind, d) && ctx.fits(j, d));
            if !runs_on(ctx, n)
                && let Some(&other) = nodes.iter().find(|&&o| runs_on(ctx, o))
            {
                n = other;
            }
            by_node.entry(n).or_default().push(j);
        }
        for (node, jobs) in by_node {
            // The node's queues: jobs of one kind on the same replicable inputs (rays waiting
            // for one kernel on one block), each with its fill.
            let mut queues: BTreeMap<(crate::job::KindId, Vec<crate::data::DataId>), (Vec<JobId>, f64)> = BTreeMap::new();
            for j in jobs {
                let job = ctx.jobs.get(j);
                let blocks: Vec<_> = job.inputs.iter().copied().filter(|&x| ctx.data.semantics(x) == Semantics::Replicable).collect();
                let fill: f64 =
                    job.inputs.iter().filter(|&&x| ctx.data.semantics(x) != Semantics::Replicable).map(|&x| ctx.data.size(x).0 as f64).sum();
                let q = queues.entry((job.kind, blocks)).or_default();
                q.0.push(j);
                q.1 += fill;
            }
            let mut devices: Vec<DevId> = ctx.dcg.dev_ids().filter(|&d| ctx.dcg.compute(d).node == node).collect();
            while !queues.is_empty() {
                // The processor that falls idle first takes the best queue it can run, whole.
                let Some(d) = devices
                    .iter()
                    .copied()
                    .filter(|&d| ctx.device_free(d) < limit)
                    .min_by(|a, b| ctx.device_free(*a).cmp(&ctx.device_free(*b)).then(a.cmp(b)))
                else {
                    break;
                };
                let m = ctx.dcg.compute(d).memory;
                let gpu_like = !ctx.dcg.memory(m).props.host_visible;
                let mut best: Option<(f64, (crate::job::KindId, Vec<crate::data::DataId>))> = None;
                for (key, (members, fill)) in &queues {
                    if !(ctx.can_run(key.0, d) && ctx.fits(members[0], d)) {
                        continue;
                    }
                    let resident = key.1.iter().all(|&x| ctx.sched.ready_in(x, m).is_some());
                    let fill = fill + 1.0;
                    let p = fill * if resident { 2.0 } else { 1.0 } * if gpu_like { fill } else { 1.0 };
                    if best.as_ref().is_none_or(|b| p > b.0) {
                        best = Some((p, key.clone()));
                    }
                }
                let Some((_, key)) = best else {
                    // Nothing this processor can run: it stays idle this round.
                    devices.retain(|&x| x != d);
                    continue;
                };
                let (members, _) = queues.remove(&key).expect("chosen from the map");
                for j in members {
                    match ctx.place(j, d, RoutePolicy::Direct) {
                        Ok(_) => {}
                        Err(PlaceError::Unreachable { .. }) => {
                            devices.retain(|&x| x != d);
                            break;
                        }
                        Err(e) => return Err(e),
                    }
                }
            }
            for (key, (members, _)) in queues {
                let j = members[0];
                if !ctx.dcg.dev_ids().any(|d| ctx.can_run(key.0, d) && ctx.fits(j, d)) {
                    let name = ctx.kinds[key.0.index()].name.clone();
                    return Err(PlaceError::Unplaceable { job: j, kind: name, why: "no device has a kernel for it and room for its inputs".into() });
                }
            }
        }
        self.dealt.retain(|j, _| ctx.jobs.get(*j).state == crate::job::JobState::Queued);
        Ok(())
    }
}
