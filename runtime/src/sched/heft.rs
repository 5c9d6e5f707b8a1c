//! HEFT, Heterogeneous Earliest Finish Time (Topcuoglu, Hariri & Wu, IEEE TPDS 13(3), 2002),
//! as an online list scheduler on the runtime's queue.
//!
//! Each planning round ranks the ready jobs by upward rank, `rank_u(i) = w̄_i + max over
//! successors (c̄_ij + rank_u(j))`, over the part of the job graph that exists (queued jobs
//! and the `after` edges between them; a path tracer's jobs learn their successors only when
//! they run, so most ranks are `w̄`), and places them in decreasing rank, each on the device
//! where it finishes earliest: `max(device free, inputs arrived, dependencies done) + exec`
//! over every device that can run it, with exec times from the same timing model GMB uses
//! and inputs fetched by a single direct transfer each, as HEFT's communication model has it
//! (no routing around busy channels). A job whose earliest finish is on a device already
//! planned past the horizon waits for a later round: taking the best device that is still
//! open instead would commit it to a far worse finish (a remote node, behind a slow link).
//!
//! Choices the paper leaves open, taken the stronger way: `w̄` is the mean over the device
//! classes that can run the job (not over all devices); `c̄` is the output estimate over the
//! mean bandwidth of the channels into the job's candidate memories. Departure: placements
//! are appended to a device's timeline rather than inserted into idle gaps (the online form,
//! as StarPU's `dmda`); gaps in a timeline that is replanned every round are short.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::dcg::{ClassId, DevId};
use crate::job::JobId;
use crate::route::RoutePolicy;
use crate::units::Seconds;
use std::collections::HashMap;

#[derive(Debug)]
pub struct Heft {
    horizon: Seconds,
}

impl Heft {
    pub fn new(horizon: Seconds) -> Heft {
        Heft { horizon }
    }
}

/// Mean execution time of job `j` over the classes of devices that can run it.
fn mean_exec(ctx: &PlanCtx<'_>, j: JobId) -> f64 {
    let kind = ctx.jobs.get(j).kind;
    let mut classes: Vec<ClassId> = ctx.dcg.dev_ids().filter(|&d| ctx.can_run(kind, d)).map(|d| ctx.dcg.compute(d).class).collect();
    classes.sort();
    classes.dedup();
    if classes.is_empty() {
        return 0.0;
    }
    classes.iter().map(|&c| ctx.exec_time(j, c).0.0).sum::<f64>() / classes.len() as f64
}

/// Mean bandwidth of the channels (bytes/s), for `c̄`.
fn mean_bandwidth(ctx: &PlanCtx<'_>) -> f64 {
    let n = ctx.dcg.channels().len();
    if n == 0 {
        return f64::INFINITY;
    }
    ctx.dcg.chan_ids().map(|c| ctx.model.channel(c).bandwidth.0).sum::<f64>() / n as f64
}

/// Upward ranks of the queued jobs over the `after` edges among them.
fn upward_ranks(ctx: &PlanCtx<'_>, queue: &[JobId]) -> HashMap<JobId, f64> {
    let bw = mean_bandwidth(ctx);
    let queued: std::collections::HashSet<JobId> = queue.iter().copied().collect();
    let mut succ: HashMap<JobId, Vec<JobId>> = HashMap::new();
    for &j in queue {
        for &a in &ctx.jobs.get(j).after {
            if queued.contains(&a) {
                succ.entry(a).or_default().push(j);
            }
        }
    }
    let mut rank: HashMap<JobId, f64> = HashMap::new();
    // Depth-first with an explicit stack; `after` edges form a DAG.
    for &root in queue {
        let mut stack = vec![(root, false)];
        while let Some((j, expanded)) = stack.pop() {
            if rank.contains_key(&j) {
                continue;
            }
            let kids = succ.get(&j).cloned().unwrap_or_default();
            if !expanded && kids.iter().any(|k| !rank.contains_key(k)) {
                stack.push((j, true));
                stack.extend(kids.iter().filter(|k| !rank.contains_key(k)).map(|&k| (k, false)));
                continue;
            }
            let c = ctx.jobs.get(j).output_estimate.0 as f64 / bw;
            let tail = kids.iter().map(|k| c + rank.get(k).copied().unwrap_or(0.0)).fold(0.0, f64::max);
            rank.insert(j, mean_exec(ctx, j) + tail);
        }
    }
    rank
}

impl Scheduler for Heft {
    fn name(&self) -> &str {
        "heft"
    }

    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let limit = ctx.now + self.horizon;
        let queue = ctx.queue();
        let rank = upward_ranks(ctx, &queue);
        let mut order = queue.clone();
        // Decreasing rank; the older job first among equals.
        order.sort_by(|a, b| rank[b].total_cmp(&rank[a]));
        for j in order {
            if !ctx.dcg.dev_ids().any(|d| ctx.device_free(d) < limit) {
                break;
            }
            let kind = ctx.jobs.get(j).kind;
            // Every device competes, busy ones included (HEFT's earliest finish is over all
            // processors): a job whose earliest finish is on a device already planned past
            // the window stays queued for a later round rather than taking a worse open one.
            // Where a placement fails (no room there now), the next earliest finish is tried.
            let mut finishes: Vec<(Seconds, DevId)> = Vec::new();
            for d in ctx.dcg.dev_ids().filter(|&d| ctx.can_run(kind, d) && ctx.fits(j, d)).collect::<Vec<_>>() {
                let m = ctx.dcg.compute(d).memory;
                let Some((arrival, _, _)) = ctx.inputs_arrival(j, m, RoutePolicy::Direct) else { continue };
                let start = ctx.device_free(d).max(arrival).max(ctx.after_ready(j));
                finishes.push((start + ctx.exec_time(j, ctx.dcg.compute(d).class).0, d));
            }
            if finishes.is_empty() {
                if !ctx.dcg.dev_ids().any(|d| ctx.can_run(kind, d) && ctx.fits(j, d)) {
                    let name = ctx.kinds[kind.index()].name.clone();
                    return Err(PlaceError::Unplaceable { job: j, kind: name, why: "no device has a kernel for it and room for its inputs".into() });
                }
                continue;
            }
            finishes.sort_by_key(|f| (f.0, f.1));
            for (_, d) in finishes {
                if ctx.device_free(d) >= limit {
                    break;
                }
                match ctx.place(j, d, RoutePolicy::Direct) {
                    Ok(_) => break,
                    Err(PlaceError::Unreachable { .. }) => continue,
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(())
    }
}
