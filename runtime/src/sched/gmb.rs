//! Greedy Makespan Balancing (Son & Yoon, HPG 2017, Sec. 4.2–4.3). See `README.md`.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::data::{DataId, Semantics};
use crate::dcg::{ChanId, DevId, LinkId, MemId};
use crate::job::{JobId, KindId};
use crate::route::RoutePolicy;
use crate::units::Seconds;
use std::collections::HashMap;

#[derive(Clone, Debug)]
pub struct GmbConfig {
    /// Plan every device up to `now + horizon` (the paper's `k`, 2 s in its experiments).
    pub horizon: Seconds,
    /// A job queued longer than this is served before any younger one (aging, Sec. 4.3).
    /// Defaults to twice the horizon.
    pub aging: Option<Seconds>,
    pub route: RoutePolicy,
}

impl Default for GmbConfig {
    fn default() -> Self {
        GmbConfig { horizon: Seconds(2.0), aging: None, route: RoutePolicy::Sdc }
    }
}

#[derive(Debug)]
pub struct Gmb {
    cfg: GmbConfig,
}

impl Gmb {
    pub fn new(cfg: GmbConfig) -> Gmb {
        Gmb { cfg }
    }
}

/// Jobs that are interchangeable for the scheduler: same kind, same replicable inputs, the
/// other inputs in the same memories. Members are ordered largest first (coarsest work).
#[derive(Debug)]
struct Group {
    kind: KindId,
    members: Vec<JobId>,
    oldest: Seconds,
    /// Per memory: when the representative's inputs can all be there (cached).
    arrival: HashMap<MemId, Seconds>,
    /// Per device class: exec time and setup ratio of the representative (cached).
    exec: HashMap<u16, (Seconds, f64)>,
    after: Seconds,
}

type GroupKey = (KindId, Vec<(DataId, u32)>);

struct Groups {
    list: Vec<Group>,
    by_key: HashMap<GroupKey, usize>,
    /// Reverse indexes for cache invalidation.
    by_chan: HashMap<ChanId, Vec<(usize, MemId)>>,
    by_link: HashMap<LinkId, Vec<(usize, MemId)>>,
    by_data: HashMap<DataId, Vec<usize>>,
}

impl Groups {
    fn key(ctx: &PlanCtx<'_>, j: JobId) -> GroupKey {
        let job = ctx.jobs.get(j);
        let parts = job
            .inputs
            .iter()
            .map(|&d| {
                if ctx.data.semantics(d) == Semantics::Replicable {
                    (d, u32::MAX)
                } else {
                    // Identified by where it is, not by which block it is.
                    let loc = ctx.sched.sources(d).first().map_or(u32::MAX - 1, |s| s.0 .0);
                    (DataId(u32::MAX), loc)
                }
            })
            .collect();
        (job.kind, parts)
    }

    fn add(&mut self, ctx: &PlanCtx<'_>, j: JobId) {
        let key = Self::key(ctx, j);
        let job = ctx.jobs.get(j);
        let gi = *self.by_key.entry(key).or_insert_with(|| {
            self.list.push(Group { kind: job.kind, members: Vec::new(), oldest: job.enqueued, arrival: HashMap::new(), exec: HashMap::new(), after: Seconds::ZERO });
            self.list.len() - 1
        });
        let g = &mut self.list[gi];
        g.members.push(j);
        g.oldest = g.oldest.min(job.enqueued);
        for &d in &job.inputs {
            self.by_data.entry(d).or_default().push(gi);
        }
    }

    /// Orders a group's members largest first and drops what was cached for the old first.
    fn sort_members(&mut self, ctx: &PlanCtx<'_>, gi: usize) {
        let g = &mut self.list[gi];
        let size = |j: &JobId| -> u64 { ctx.jobs.get(*j).inputs.iter().map(|&d| ctx.data.size(d).0).sum() };
        g.members.sort_by_cached_key(|j| (std::cmp::Reverse(size(j)), *j));
        self.new_first(ctx, gi);
    }

    fn new_first(&mut self, ctx: &PlanCtx<'_>, gi: usize) {
        let g = &mut self.list[gi];
        g.arrival.clear();
        g.exec.clear();
        g.after = g.members.first().map_or(Seconds::ZERO, |&j| ctx.after_ready(j));
    }

    fn invalidate(&mut self, ch: &super::Change) {
        for c in &ch.chans {
            for (g, m) in self.by_chan.remove(c).unwrap_or_default() {
                self.list[g].arrival.remove(&m);
            }
        }
        for l in &ch.links {
            for (g, m) in self.by_link.remove(l).unwrap_or_default() {
                self.list[g].arrival.remove(&m);
            }
        }
        for d in &ch.blocks {
            for &g in self.by_data.get(d).map(|v| v.as_slice()).unwrap_or(&[]) {
                self.list[g].arrival.clear();
            }
        }
    }
}

impl Scheduler for Gmb {
    fn name(&self) -> &str {
        "gmb"
    }

    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let limit = ctx.now + self.cfg.horizon;
        let aging = self.cfg.aging.unwrap_or(self.cfg.horizon * 2.0);
        let ndev = ctx.dcg.computes().len();
        let mut groups = Groups { list: Vec::new(), by_key: HashMap::new(), by_chan: HashMap::new(), by_link: HashMap::new(), by_data: HashMap::new() };
        for j in ctx.queue() {
            groups.add(ctx, j);
        }
        for gi in 0..groups.list.len() {
            groups.sort_members(ctx, gi);
        }
        // A job no device can ever hold or run is an error, not something to wait for.
        for g in &groups.list {
            let j = g.members[0];
            let any = ctx.dcg.dev_ids().any(|d| ctx.can_run(g.kind, d) && ctx.fits(j, d));
            if !any {
                let kind = ctx.kinds[g.kind.index()].name.clone();
                let why = if ctx.dcg.dev_ids().any(|d| ctx.can_run(g.kind, d)) {
                    "its inputs do not fit in the memory of any device that has a kernel for it".to_string()
                } else {
                    "no device's backend has a kernel for it".to_string()
                };
                return Err(PlaceError::Unplaceable { job: j, kind, why });
            }
        }
        let mut exhausted = vec![false; ndev];
        loop {
            let Some(d) = (0..ndev)
                .map(|i| DevId(i as u32))
                .filter(|&d| !exhausted[d.index()])
                .map(|d| (ctx.device_free(d), d))
                .filter(|(t, _)| *t < limit)
                .min()
                .map(|(_, d)| d)
            else {
                break;
            };
            let dev = ctx.dcg.compute(d);
            let (m, class) = (dev.memory, dev.class);
            let free = ctx.device_free(d);
            // (aged?, start if not fetch-free, setup ratio, group)
            let mut best: Option<(bool, Seconds, f64, usize)> = None;
            for gi in 0..groups.list.len() {
                let g = &groups.list[gi];
                if g.members.is_empty() || !ctx.can_run(g.kind, d) {
                    continue;
                }
                let rep = g.members[0];
                if !ctx.fits(rep, d) {
                    continue;
                }
                let arrival = match g.arrival.get(&m) {
                    Some(&t) => t,
                    None => {
                        let Some((t, chans, links)) = ctx.inputs_arrival(rep, m, self.cfg.route) else { continue };
                        for c in chans {
                            groups.by_chan.entry(c).or_default().push((gi, m));
                        }
                        for l in links {
                            groups.by_link.entry(l).or_default().push((gi, m));
                        }
                        groups.list[gi].arrival.insert(m, t);
                        t
                    }
                };
                let g = &mut groups.list[gi];
                let (_, ratio) = *g.exec.entry(class.0).or_insert_with(|| ctx.exec_time(rep, class));
                let start = free.max(arrival).max(g.after);
                let aged = ctx.now - g.oldest > aging;
                // Fetch-free jobs all start at `free`: they tie on start and differ by ratio.
                let key = (aged, start, ratio, gi);
                let better = match best {
                    None => true,
                    Some((ba, bs, br, bg)) => {
                        if aged != ba {
                            aged
                        } else if aged {
                            // Among jobs that waited too long, the longest waiting first.
                            groups.list[gi].oldest < groups.list[bg].oldest
                        } else if (start.0 - bs.0).abs() > 1e-9 {
                            start < bs
                        } else {
                            ratio < br
                        }
                    }
                };
                if better {
                    best = Some(key);
                }
            }
            let Some((_, _, _, gi)) = best else {
                exhausted[d.index()] = true;
                continue;
            };
            let j = groups.list[gi].members[0];
            match ctx.place(j, d, self.cfg.route) {
                Ok(_) => {}
                Err(PlaceError::Unreachable { .. }) => {
                    // Room or path vanished since the estimate: try this device again later.
                    exhausted[d.index()] = true;
                    continue;
                }
                Err(e) => return Err(e),
            }
            let g = &mut groups.list[gi];
            g.members.remove(0);
            if let Some(&o) = g.members.iter().min_by_key(|&&j| ctx.jobs.get(j).enqueued) {
                g.oldest = ctx.jobs.get(o).enqueued;
            }
            groups.new_first(ctx, gi);
            let change = std::mem::take(&mut ctx.changed);
            groups.invalidate(&change);
            for r in &change.ready {
                groups.add(ctx, *r);
                let gi = groups.by_key[&Groups::key(ctx, *r)];
                groups.sort_members(ctx, gi);
            }
            if !change.ready.is_empty() {
                exhausted.iter_mut().for_each(|e| *e = false);
            }
            // Another device whose memory just changed may now have work it did not before.
            if !change.blocks.is_empty() {
                exhausted.iter_mut().for_each(|e| *e = false);
            }
        }
        Ok(())
    }
}
