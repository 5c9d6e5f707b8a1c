//! Greedy Makespan Balancing (Son & Yoon, HPG 2017, Sec. 4.2–4.3). See `README.md`.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::data::{DataId, Semantics};
use crate::dcg::{ChanId, DevId, LinkId, MemId};
use crate::job::{JobId, KindId};
use crate::route::RoutePolicy;
use crate::units::Seconds;
use rustc_hash::FxHashMap as HashMap;

mod candidates;
use candidates::{Entry, Keyed, PlaceQueue};

#[derive(Clone, Debug)]
pub struct GmbConfig {
    /// Plan every device up to `now + horizon` (the paper's `k`, 2 s in its experiments).
    pub horizon: Seconds,
    /// A job queued longer than this is served before any younger one (aging, Sec. 4.3).
    /// Defaults to twice the horizon.
    pub aging: Option<Seconds>,
    pub route: RoutePolicy,
    /// A job that must fetch a replicable block, and whose run would take less than `batch`
    /// times the fetch (by the model, channel load ignored), is not planned while the fetch
    /// would queue behind others on its route: it stays queued, so work that arrives for
    /// that block joins it, until it is worth the fetch, its route is free, it ages, or
    /// nothing at all is planned. 0 turns the rule off (the paper's GMB).
    pub batch: f64,
    /// The job GMB chose for the first free device runs on the device, of any node, that
    /// finishes it first (free time, inputs' arrival, exec time), which is that device
    /// unless another is sooner (on by default; README.md "Variants"). Off (`gmb-paper`):
    /// the first free device takes the job, as Sec. 4.2 writes it.
    pub finish_guard: bool,
    /// Plan ahead: a round is called for when a device's planned work ends within what
    /// planning takes, so its next work is planned while it still runs. Off (the default,
    /// README.md "Variants"): when a device runs dry, as Sec. 4.2 does.
    pub plan_ahead: bool,
    /// New work for a block joins a planned, unstarted job for it where merging pays
    /// ([`Scheduler::merges_into_planned`]; on by default, README.md "Variants"), and runs
    /// apart from a large queued job while a device idles
    /// ([`Scheduler::runs_new_work_apart`]). Off (`gmb-paper`): only while the job's block
    /// is fetched, and always into a queued job.
    pub merge_planned: bool,
    /// Rent or buy: once moving the work for a replicable block away from the memory its
    /// other inputs were in (to another node) has taken as long as moving the block there
    /// would take now, both routed with the channels' planned load, a copy of the block is
    /// planned into that memory, where it fits beside what the memory holds (on by default,
    /// README.md "Variants"). Off (`gmb-paper`): a block moves only for a job planned there.
    pub replicate: bool,
}

impl Default for GmbConfig {
    fn default() -> Self {
        GmbConfig {
            horizon: Seconds(2.0),
            aging: None,
            route: RoutePolicy::Sdc,
            batch: 1.0,
            finish_guard: true,
            plan_ahead: false,
            merge_planned: true,
            replicate: true,
        }
    }
}

/// Compute devices grouped by what makes them interchangeable to the planner (one memory, one
/// device class, the same job kinds runnable): the places a job could run, each with its
/// devices, for the finish guard.
#[derive(Debug)]
struct Places {
    list: Vec<(MemId, crate::dcg::ClassId, Vec<DevId>)>,
    /// Each device's place in `list`.
    of: Vec<usize>,
}

impl Places {
    fn new(ctx: &PlanCtx<'_>) -> Places {
        let mut list: Vec<(MemId, crate::dcg::ClassId, Vec<DevId>)> = Vec::new();
        let mut of = Vec::new();
        for d in ctx.dcg.dev_ids() {
            let c = ctx.dcg.compute(d);
            match list.iter().position(|p| p.0 == c.memory && p.1 == c.class && ctx.runs_as(p.2[0], d)) {
                Some(i) => {
                    list[i].2.push(d);
                    of.push(i);
                }
                None => {
                    of.push(list.len());
                    list.push((c.memory, c.class, vec![d]));
                }
            }
        }
        Places { list, of }
    }

    /// Whether these are the places of `ctx`'s devices.
    fn matches(&self, ctx: &PlanCtx<'_>) -> bool {
        self.of.len() == ctx.dcg.computes().len()
            && ctx.dcg.dev_ids().all(|d| {
                let (m, class, devs) = &self.list[self.of[d.index()]];
                let c = ctx.dcg.compute(d);
                *m == c.memory && *class == c.class && ctx.runs_as(devs[0], d)
            })
    }
}

#[derive(Debug)]
pub struct Gmb {
    cfg: GmbConfig,
    /// Kept between rounds: the transfer bounds while the model's channel stamp is the
    /// same (computing them is cubic in memories), the places while the devices are.
    bounds: Option<(u64, Bounds)>,
    places: Option<Places>,
    /// The last round's groups, kept for their allocations only.
    groups: Groups,
    /// Per (replicable block, memory without it): the time that moving work for the block
    /// away from that memory to where the block is has taken, as planned
    /// ([`GmbConfig::replicate`]).
    rent: HashMap<(DataId, MemId), Seconds>,
}

impl Gmb {
    pub fn new(cfg: GmbConfig) -> Gmb {
        Gmb { cfg, bounds: None, places: None, groups: Groups::new(), rent: HashMap::default() }
    }

    /// What placing job `j` in memory `m` would rent: where its other inputs are all in one
    /// memory, its home, and `m` is on another node, the time until its inputs can all be
    /// in `m` (routed with the channels' planned load, so a congested link charges its
    /// queue), and the home.
    fn rent_of(&self, ctx: &mut PlanCtx<'_>, bounds: &Bounds, j: JobId, m: MemId) -> Option<(MemId, Seconds)> {
        let mut home = None;
        let mut moved = crate::units::Bytes::ZERO;
        for &x in &ctx.jobs.get(j).inputs {
            if ctx.data.semantics(x) == Semantics::Replicable {
                continue;
            }
            let &(at, _) = ctx.sched.sources(x).first()?;
            if home.is_some_and(|h| h != at) {
                return None;
            }
            home = Some(at);
            moved += ctx.data.size(x);
        }
        let h = home.filter(|&h| ctx.dcg.memory(h).node != ctx.dcg.memory(m).node)?;
        let lower = bounds.time(h, m, moved);
        let exact = ctx.inputs_arrival(j, m, self.cfg.route).map_or(lower, |(t, _, _)| t - ctx.now);
        Some((h, exact.max(lower)))
    }

    /// Charges the move of job `j`'s work away from its home `h` to each replicable input
    /// of `j` that `h` lacks; those whose rent reaches the time their own move into `h`
    /// would take now (routed with the channels' load) go to `due`.
    fn pay_rent(&mut self, ctx: &mut PlanCtx<'_>, bounds: &Bounds, j: JobId, (h, paid): (MemId, Seconds), due: &mut Vec<(DataId, MemId)>) {
        for i in 0..ctx.jobs.get(j).inputs.len() {
            let x = ctx.jobs.get(j).inputs[i];
            if ctx.data.semantics(x) != Semantics::Replicable || ctx.sched.ready_in(x, h).is_some() || due.contains(&(x, h)) {
                continue;
            }
            let rent = self.rent.entry((x, h)).or_default();
            *rent += paid;
            let rent = *rent;
            // The load-blind bound first: routing is the costly part.
            if rent >= bounds.arrival(ctx, x, h) - ctx.now && ctx.arrival(x, h, self.cfg.route).is_some_and(|t| rent >= t - ctx.now) {
                due.push((x, h));
            }
        }
    }
}

/// A cache indexed by a small dense key (a memory's or a device class's index): the scan
/// reads it for every group on every device visit, where hashing showed in profiles.
#[derive(Debug, Default)]
struct Dense<T: Copy>(Vec<Option<T>>);

impl<T: Copy> Dense<T> {
    fn get(&self, k: usize) -> Option<T> {
        self.0.get(k).copied().flatten()
    }
    fn insert(&mut self, k: usize, v: T) {
        if self.0.len() <= k {
            self.0.resize(k + 1, None);
        }
        self.0[k] = Some(v);
    }
    fn get_or(&mut self, k: usize, f: impl FnOnce() -> T) -> T {
        match self.get(k) {
            Some(v) => v,
            None => {
                let v = f();
                self.insert(k, v);
                v
            }
        }
    }
    fn clear(&mut self) {
        self.0.iter_mut().for_each(|v| *v = None);
    }
}

/// Jobs that are interchangeable for the scheduler: same kind, same replicable inputs, the
/// other inputs in the same memories. Members are ordered largest first (coarsest work).
#[derive(Debug)]
struct Group {
    kind: KindId,
    members: Vec<JobId>,
    oldest: Seconds,
    /// Where the representative's inputs are (a hash of their copies, sizes and whether one is
    /// leaving somewhere): groups with equal signatures share arrival times.
    sig: Option<u64>,
    /// Per memory: a lower bound on that, or the exact time when every input is there
    /// already (`true`). Depends only on where the inputs are, not on channel load.
    bound: Dense<(Seconds, bool)>,
    /// Per memory: whether the representative's anchored inputs allow it there (cached like
    /// `bound`).
    allow: Dense<bool>,
    /// Per (memory, device class): the batch rule's run over fetch where below the batch
    /// factor (cached like `bound`: it depends on where the inputs are).
    worth: HashMap<(MemId, u16), Option<f64>>,
    /// Per device class: exec time and setup ratio of the representative (cached).
    exec: Dense<(Seconds, f64)>,
    after: Seconds,
    /// Bytes the representative needs in a device's memory at once.
    need: crate::units::Bytes,
    /// Bumped whenever what the candidate queues hold for the group may be wrong.
    ver: u32,
}

type GroupKey = (KindId, Vec<(DataId, u32)>);

#[derive(Debug)]
struct Groups {
    list: Vec<Group>,
    by_key: HashMap<GroupKey, usize>,
    /// Reverse indexes for cache invalidation.
    /// When inputs with a signature can all be in a memory, and the reverse indexes that
    /// say which of these a change to a channel or link may have made wrong.
    arrival: HashMap<(u64, MemId), Seconds>,
    /// Arrivals a change made stale: still lower bounds, since within a round channels only
    /// fill up and room only shrinks (for the same copies, which the signature names).
    stale: HashMap<(u64, MemId), Seconds>,
    by_chan: HashMap<ChanId, Vec<(u64, MemId)>>,
    by_link: HashMap<LinkId, Vec<(u64, MemId)>>,
    by_data: HashMap<DataId, Vec<usize>>,
    /// Groups of earlier rounds, emptied, whose allocations the next ones reuse.
    spare: Vec<Group>,
    /// The round's groups in the order they changed (with repeats): what each place's
    /// candidate queue must file again.
    log: Vec<usize>,
}

impl Groups {
    fn new() -> Groups {
        Groups {
            list: Vec::new(),
            by_key: HashMap::default(),
            arrival: HashMap::default(),
            stale: HashMap::default(),
            by_chan: HashMap::default(),
            by_link: HashMap::default(),
            by_data: HashMap::default(),
            spare: Vec::new(),
            log: Vec::new(),
        }
    }

    /// Empties everything for a new round, keeping the allocations.
    fn reset(&mut self) {
        for mut g in self.list.drain(..) {
            g.members.clear();
            g.bound.clear();
            g.allow.clear();
            g.worth.clear();
            g.exec.clear();
            self.spare.push(g);
        }
        self.by_key.clear();
        self.arrival.clear();
        self.stale.clear();
        self.by_chan.clear();
        self.by_link.clear();
        self.by_data.clear();
        self.log.clear();
    }

    /// Group `gi` changed: its candidate entries are out of date.
    fn touch(&mut self, gi: usize) {
        self.list[gi].ver = self.list[gi].ver.wrapping_add(1);
        self.log.push(gi);
    }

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
                    let mut loc = u32::MAX - 1;
                    ctx.sched.for_each_source(d, |m, _| loc = loc.min(m.0));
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
            let fresh = |kind, oldest| Group {
                kind,
                members: Vec::new(),
                oldest,
                sig: None,
                bound: Dense::default(),
                allow: Dense::default(),
                worth: HashMap::default(),
                exec: Dense::default(),
                after: Seconds::ZERO,
                need: crate::units::Bytes::ZERO,
                ver: 0,
            };
            let g = match self.spare.pop() {
                Some(g) => Group { kind: job.kind, oldest: job.enqueued, sig: None, after: Seconds::ZERO, need: crate::units::Bytes::ZERO, ..g },
                None => fresh(job.kind, job.enqueued),
            };
            self.list.push(g);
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
        g.sig = None;
        g.bound.clear();
        g.allow.clear();
        g.worth.clear();
        g.exec.clear();
        g.after = g.members.first().map_or(Seconds::ZERO, |&j| ctx.after_ready(j));
        g.need = g.members.first().map_or(crate::units::Bytes::ZERO, |&j| ctx.memory_need(j));
        self.touch(gi);
    }

    fn invalidate(&mut self, ch: &super::Change) {
        for c in &ch.chans {
            for k in self.by_chan.remove(c).unwrap_or_default() {
                if let Some(t) = self.arrival.remove(&k) {
                    self.stale.insert(k, t);
                }
            }
        }
        for l in &ch.links {
            for k in self.by_link.remove(l).unwrap_or_default() {
                if let Some(t) = self.arrival.remove(&k) {
                    self.stale.insert(k, t);
                }
            }
        }
        for d in &ch.blocks {
            for i in 0..self.by_data.get(d).map_or(0, |v| v.len()) {
                let g = self.by_data[d][i];
                self.list[g].sig = None;
                self.list[g].bound.clear();
                self.list[g].allow.clear();
                self.list[g].worth.clear();
                self.touch(g);
            }
        }
    }
}

/// Where job `j`'s inputs are: copies and their ready times, sizes, and whether a copy is
/// leaving some memory (such a block cannot come back there yet).
fn signature(ctx: &PlanCtx<'_>, j: JobId) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = rustc_hash::FxHasher::default();
    for &x in &ctx.jobs.get(j).inputs {
        ctx.sched.hash_sources(x, &mut h);
        ctx.data.size(x).hash(&mut h);
        if ctx.sched.residency.iter().any(|r| r.is_doomed(x)) {
            x.hash(&mut h);
        }
    }
    h.finish()
}

/// A job held back by the batch rule: (device, group, exec time over fetch time, load-blind
/// arrival of its inputs).
type Small = (DevId, usize, f64, Seconds);

/// Keeps, per device, the most worthwhile job held back.
fn hold_back(small: &mut Vec<Small>, s: Small) {
    if small.iter().all(|o| o.0 != s.0 || o.2 < s.2) {
        small.retain(|o| o.0 != s.0);
        small.push(s);
    }
}

/// The best candidate so far for one device.
#[derive(Clone, Copy, Debug)]
struct Choice {
    aged: bool,
    start: Seconds,
    /// A [source](crate::job::JobKind::source) job: it wins ties on start.
    source: bool,
    ratio: f64,
    group: usize,
    oldest: Seconds,
}

/// Lower bounds on transfer times between memories, from the planning model: over any
/// path, `Σ latency + size · Σ 1/bandwidth ≥ min Σ latency + size · min Σ 1/bandwidth`,
/// both minima by Floyd–Warshall, with channel load ignored.
#[derive(Debug)]
struct Bounds {
    n: usize,
    latency: Vec<f64>,
    inv_bw: Vec<f64>,
}

impl Bounds {
    fn new(ctx: &PlanCtx<'_>) -> Bounds {
        let n = ctx.dcg.memories().len();
        let (mut lat, mut inv) = (vec![f64::INFINITY; n * n], vec![f64::INFINITY; n * n]);
        for i in 0..n {
            lat[i * n + i] = 0.0;
            inv[i * n + i] = 0.0;
        }
        for c in ctx.dcg.chan_ids() {
            let ch = ctx.dcg.channel(c);
            let p = ctx.model.channel(c);
            let k = ch.from.index() * n + ch.to.index();
            lat[k] = lat[k].min(p.latency.0);
            inv[k] = inv[k].min(1.0 / p.bandwidth.0);
        }
        for k in 0..n {
            for i in 0..n {
                for j in 0..n {
                    lat[i * n + j] = lat[i * n + j].min(lat[i * n + k] + lat[k * n + j]);
                    inv[i * n + j] = inv[i * n + j].min(inv[i * n + k] + inv[k * n + j]);
                }
            }
        }
        Bounds { n, latency: lat, inv_bw: inv }
    }

    /// No route moves `size` bytes from `a` to `b` in less.
    fn time(&self, a: MemId, b: MemId, size: crate::units::Bytes) -> Seconds {
        let k = a.index() * self.n + b.index();
        Seconds(self.latency[k] + size.as_f64() * self.inv_bw[k])
    }

    /// No route brings block `x` into `m` before this.
    fn arrival(&self, ctx: &PlanCtx<'_>, x: DataId, m: MemId) -> Seconds {
        let size = ctx.data.size(x).as_f64();
        let mut best = f64::INFINITY;
        ctx.sched.for_each_source(x, |s, ready| {
            let k = s.index() * self.n + m.index();
            best = best.min(ready.max(ctx.now).0 + self.latency[k] + size * self.inv_bw[k]);
        });
        Seconds(best)
    }
}

/// Group `gi`'s [signature], cached.
fn group_sig(ctx: &PlanCtx<'_>, groups: &mut Groups, gi: usize) -> u64 {
    let g = &mut groups.list[gi];
    *g.sig.get_or_insert_with(|| signature(ctx, g.members[0]))
}

/// [`PlanCtx::anchors_allow`] for group `gi`'s representative in `m`, cached.
fn anchors_allow(ctx: &PlanCtx<'_>, groups: &mut Groups, gi: usize, m: MemId) -> bool {
    let g = &mut groups.list[gi];
    g.allow.get_or(m.index(), || ctx.anchors_allow(g.members[0], m))
}

/// When each node could start new work for group `gi`: `now` plus its devices' planned
/// work past `now`, each device weighted by how fast it runs the group's representative.
/// On an idle cluster that is `now` everywhere, so the fastest device takes new work; on a
/// loaded one new work goes to the node that has room for it.
fn node_backlog(ctx: &PlanCtx<'_>, groups: &mut Groups, gi: usize) -> Vec<Seconds> {
    let (kind, rep) = (groups.list[gi].kind, groups.list[gi].members[0]);
    let mut wait = vec![0.0; ctx.dcg.nodes().len()];
    let mut weight = vec![0.0; wait.len()];
    for o in ctx.dcg.dev_ids().filter(|&o| ctx.can_run(kind, o)) {
        let c = ctx.dcg.compute(o);
        let exec = groups.list[gi].exec.get_or(c.class.0 as usize, || ctx.exec_time(rep, c.class)).0;
        let w = 1.0 / exec.0.max(1e-12);
        wait[c.node] += w * (ctx.device_free(o) - ctx.now).0.max(0.0);
        weight[c.node] += w;
    }
    wait.iter().zip(weight).map(|(t, w)| ctx.now + Seconds(if w > 0.0 { t / w } else { 0.0 })).collect()
}

/// The nodes source group `gi` may start its work on (join the shortest queue): those with
/// the least live data per unit of speed once its output is added, among the nodes with a
/// place that admits it now. A node's live data in the memories its devices use (rays,
/// hits, splats, what its planned work reserves) is the work it has started and not yet
/// drained; its planned backlog, bounded by the horizon, does not show it. `None` where no
/// node admits the job now, or where there is one node.
fn source_nodes(ctx: &PlanCtx<'_>, groups: &mut Groups, gi: usize, places: &Places) -> Option<Vec<bool>> {
    let nodes = ctx.dcg.nodes().len();
    if nodes < 2 {
        return None;
    }
    let (kind, rep, need) = (groups.list[gi].kind, groups.list[gi].members[0], groups.list[gi].need);
    let mut speed = vec![0.0; nodes];
    for o in ctx.dcg.dev_ids().filter(|&o| ctx.can_run(kind, o)) {
        let c = ctx.dcg.compute(o);
        let exec = groups.list[gi].exec.get_or(c.class.0 as usize, || ctx.exec_time(rep, c.class)).0;
        speed[c.node] += 1.0 / exec.0.max(1e-12);
    }
    let mut live = vec![0.0; nodes];
    let mut open = vec![false; nodes];
    let mut counted = vec![false; ctx.dcg.memories().len()];
    for (m, _, devs) in &places.list {
        let node = ctx.dcg.memory(*m).node;
        if !std::mem::replace(&mut counted[m.index()], true) {
            live[node] += ctx.sched.residency[m.index()].live().as_f64();
        }
        open[node] |= ctx.can_run(kind, devs[0])
            && need <= ctx.dcg.memory(*m).capacity
            && anchors_allow(ctx, groups, gi, *m)
            && ctx.admits_need(kind, need, *m);
    }
    let out = ctx.jobs.get(rep).output_estimate.as_f64();
    let score = |n: usize| (live[n] + out) / speed[n];
    let best = (0..nodes).filter(|&n| open[n] && speed[n] > 0.0).map(score).min_by(f64::total_cmp)?;
    Some((0..nodes).map(|n| open[n] && speed[n] > 0.0 && score(n) <= best * (1.0 + 1e-9)).collect())
}

/// Whether every replicable input of job `j` missing from memory `m` fits beside what `m`
/// holds or is getting: fetched, it stays for all the work to come.
fn stays_once_fetched(ctx: &PlanCtx<'_>, j: JobId, m: MemId) -> bool {
    let r = &ctx.sched.residency[m.index()];
    ctx.jobs
        .get(j)
        .inputs
        .iter()
        .all(|&x| ctx.data.semantics(x) != Semantics::Replicable || r.contains(x) || r.used() + ctx.data.size(x) <= r.capacity)
}

/// Group `gi`'s inputs in memory `m`: when they are all there already (`true`: exact), or
/// a load-blind lower bound on when they can be (cached per group and memory).
fn group_bound(ctx: &PlanCtx<'_>, groups: &mut Groups, bounds: &Bounds, gi: usize, m: MemId) -> (Seconds, bool) {
    if let Some(b) = groups.list[gi].bound.get(m.index()) {
        return b;
    }
    let mut here = Seconds::ZERO;
    let mut bound = Seconds::ZERO;
    let mut all_here = true;
    for &x in &ctx.jobs.get(groups.list[gi].members[0]).inputs {
        match ctx.sched.ready_in(x, m) {
            Some(t) => here = here.max(t),
            None => {
                all_here = false;
                bound = bound.max(bounds.arrival(ctx, x, m));
            }
        }
    }
    let b = (bound.max(here), all_here);
    groups.list[gi].bound.insert(m.index(), b);
    b
}

impl Gmb {
    /// The device that finishes group `gi` first (finish-time placement), `d` unless another
    /// one, on any node, is sooner by more than float noise: judged first by each place's
    /// earliest-free device, the inputs' load-blind arrival in its memory
    /// (exact where they are there already) and its exec time there; they are then routed
    /// exactly, best bound first, and must still beat `d`'s exact finish, `d_finish`. A device
    /// planned past the window competes too: if it wins, the result is `None` and the job
    /// waits for a later round (a device must not take work a busy one would finish first;
    /// HEFT's rule, BASELINES.md). Places
    /// whose memory cannot hold or admit the job, or that an anchored input keeps it out of,
    /// do not count. A source job also waits for its node's planned work (see below).
    #[allow(clippy::too_many_arguments)]
    fn finishes_first(
        &self,
        ctx: &mut PlanCtx<'_>,
        groups: &mut Groups,
        bounds: &Bounds,
        places: &Places,
        gi: usize,
        d: DevId,
        d_finish: Seconds,
        limit: Seconds,
        failed: &[bool],
        owed: &mut [Seconds],
    ) -> Option<DevId> {
        let (kind, rep, after, need) = {
            let g = &groups.list[gi];
            (g.kind, g.members[0], g.after, g.need)
        };
        // A source job starts new work, mostly done where it runs: it waits for its node's
        // planned work (see `node_backlog`).
        let source = ctx.kinds[kind.index()].source;
        let node_wait = if source { node_backlog(ctx, groups, gi) } else { Vec::new() };
        let waits = |p: usize| if source { node_wait[ctx.dcg.memory(places.list[p].0).node] } else { Seconds::ZERO };
        // And it starts only on a node with the least started work for its speed.
        let nodes = if source { source_nodes(ctx, groups, gi, places) } else { None };
        let allowed = |node: usize| nodes.as_ref().is_none_or(|a| a[node]);
        let d_allowed = allowed(ctx.dcg.compute(d).node);
        let d_finish = if !d_allowed {
            Seconds(f64::INFINITY)
        } else if source {
            let class = ctx.dcg.compute(d).class;
            let exec = groups.list[gi].exec.get_or(class.0 as usize, || ctx.exec_time(rep, class)).0;
            d_finish.max(waits(places.of[d.index()]) + exec)
        } else {
            d_finish
        };
        // Candidates by their load-blind finish, a lower bound on the exact one; they are
        // routed exactly in that order until a bound cannot beat the best exact finish (the
        // bound ignores channel load, so the best by bound are often the busy routes). A
        // device on which a placement failed this round is not placed on again (that would
        // repeat the failure for as long as `d` stays first), but while it has work planned,
        // whose end frees room, it still finishes the job first: the job waits for it.
        // A busy device whose memory cannot admit the job now, or take its inputs in, will
        // when its planned work ends: it competes by its bound (it cannot be routed to yet),
        // and if it finishes first the job waits for it ("held").
        let mut cands: Vec<(Seconds, DevId, MemId, Seconds, Seconds, bool)> = Vec::new();
        for (p, (m, class, devs)) in places.list.iter().enumerate() {
            let open = |o: DevId| !failed[o.index()] || ctx.device_free(o) > ctx.now;
            let Some((free, o)) = devs.iter().filter(|&&o| o != d && open(o)).map(|&o| (ctx.device_free(o) + owed[o.index()], o)).min() else {
                continue;
            };
            if !allowed(ctx.dcg.memory(*m).node)
                || free.max(after) >= d_finish
                || !ctx.can_run(kind, o)
                || need > ctx.dcg.memory(*m).capacity
                || !anchors_allow(ctx, groups, gi, *m)
            {
                continue;
            }
            let held = !ctx.admits_need(kind, need, *m);
            if held && ctx.device_free(o) <= ctx.now {
                continue;
            }
            let exec = groups.list[gi].exec.get_or(class.0 as usize, || ctx.exec_time(rep, *class)).0;
            if free.max(after) + exec >= d_finish {
                continue;
            }
            let (arrival, _) = group_bound(ctx, groups, bounds, gi, *m);
            let wait = waits(p);
            let f = free.max(after).max(arrival).max(wait) + exec;
            if f < d_finish {
                cands.push((f, o, *m, exec, wait, held));
            }
        }
        cands.sort_by_key(|c| c.0);
        let mut best = (d_finish - Seconds(1e-9), d, Seconds::ZERO, false);
        for &(f, o, m, exec, wait, held) in &cands {
            if f >= best.0 {
                break;
            }
            if held {
                best = (f, o, exec, true);
                continue;
            }
            match ctx.inputs_arrival(rep, m, self.cfg.route) {
                Some((t, _, _)) => {
                    let exact = (ctx.device_free(o) + owed[o.index()]).max(after).max(t).max(wait) + exec;
                    if exact < best.0 {
                        best = (exact, o, exec, false);
                    }
                }
                // No route in for now: no room there before its planned work ends.
                None if ctx.device_free(o) > ctx.now => best = (f, o, exec, true),
                None => {}
            }
        }
        // The device that finishes it first is planned past the window, or has no room left
        // now: the job waits for a later round rather than taking a worse finish now
        // (the issue's "a device that cannot finish a job sooner than an already-busy one
        // stays idle"), and is owed that device's time.
        if best.1 == d && !d_allowed {
            return None;
        }
        if best.1 == d || (ctx.device_free(best.1) < limit && !failed[best.1.index()] && !best.3) {
            return Some(best.1);
        }
        owed[best.1.index()] += best.2;
        None
    }

    /// GMB's choice for device `d`: aged before young (the longest waiting first), then the
    /// earliest start (fetch-free jobs all start when the device is free), then source jobs
    /// (not in the paper: new paths first make the largest batches), then the smallest
    /// `T_setup / T_exec`. Branch and bound over the place's candidate queue: entries come
    /// by a lower bound on their start, those that start when `d` is free by rank, and only
    /// those that can still win are routed (routing is the costly part).
    #[allow(clippy::too_many_arguments)]
    fn choose(
        &self,
        ctx: &mut PlanCtx<'_>,
        groups: &mut Groups,
        bounds: &Bounds,
        pq: &mut PlaceQueue,
        d: DevId,
        aging: Seconds,
        small: &mut Vec<Small>,
    ) -> Option<Choice> {
        self.file_changes(ctx, groups, bounds, pq, d, aging);
        let m = ctx.dcg.compute(d).memory;
        let class = ctx.dcg.compute(d).class;
        let free = ctx.device_free(d);
        // Aged groups are chosen by age alone: no route needed to rank them.
        let mut aside = Vec::new();
        let mut pick = None;
        while let Some(k) = pq.aged.pop() {
            let g = &groups.list[k.gi];
            if g.ver != k.ver || g.members.is_empty() {
                continue;
            }
            aside.push(k);
            if !ctx.admits_need(g.kind, g.need, m) {
                continue;
            }
            let (bound, _) = group_bound(ctx, groups, bounds, k.gi, m);
            let g = &mut groups.list[k.gi];
            let rep = g.members[0];
            let ratio = g.exec.get_or(class.0 as usize, || ctx.exec_time(rep, class)).1;
            let source = ctx.kinds[g.kind.index()].source;
            pick = Some(Choice { aged: true, start: free.max(bound).max(g.after), source, ratio, group: k.gi, oldest: g.oldest });
            break;
        }
        pq.aged.extend(aside);
        if pick.is_some() {
            return pick;
        }
        pq.release(free);
        let mut best: Option<Choice> = None;
        let mut back: Vec<Entry> = Vec::new();
        let mut top_small: Option<Option<usize>> = None;
        while let Some(e) = pq.pop() {
            let g = &groups.list[e.gi];
            if g.ver != e.ver || g.members.is_empty() {
                continue;
            }
            if !ctx.admits_need(g.kind, g.need, m) {
                back.push(e);
                continue;
            }
            let (lo, all_here, exact) = lower_start(ctx, groups, bounds, e.gi, m);
            if lo.0 > e.lo.0 + 1e-12 {
                // Its bound grew since it was filed: filed again under the new one.
                pq.push(Entry { lo, ..e });
                continue;
            }
            let source = !e.not_source;
            if let Some(b) = &best {
                let start = lo.max(free);
                let outranks = (source && !b.source) || (source == b.source && e.ratio < b.ratio);
                // Entries come by bound, and among those that start when `d` is free, by
                // rank: once one cannot win, none after it can.
                if start.0 > b.start.0 + 1e-9 || (b.start.0 <= free.0 + 1e-9 && !outranks) {
                    back.push(e);
                    break;
                }
                if start.0 >= b.start.0 - 1e-9 && !outranks {
                    back.push(e);
                    continue;
                }
            }
            let bound = group_bound(ctx, groups, bounds, e.gi, m).0;
            // Not worth its fetch, and not the most worthwhile such job: it waits, queued,
            // for more work to join it (no route needed to know that).
            let small_worth = if all_here { None } else { self.small_worth(ctx, groups, e.gi, m, class) };
            if let Some(w) = small_worth
                && *top_small.get_or_insert_with(|| self.top_small(ctx, groups, pq, m, class)) != Some(e.gi)
            {
                hold_back(small, (d, e.gi, w, bound));
                back.push(e);
                continue;
            }
            let arrival = match exact {
                Some(t) => t,
                None => {
                    let sig = group_sig(ctx, groups, e.gi);
                    let Some((t, chans, links)) = ctx.inputs_arrival(groups.list[e.gi].members[0], m, self.cfg.route) else {
                        back.push(e);
                        continue;
                    };
                    for c in chans {
                        groups.by_chan.entry(c).or_default().push((sig, m));
                    }
                    for l in links {
                        groups.by_link.entry(l).or_default().push((sig, m));
                    }
                    groups.arrival.insert((sig, m), t);
                    groups.stale.remove(&(sig, m));
                    t
                }
            };
            let g = &groups.list[e.gi];
            back.push(Entry { lo: arrival.max(g.after).max(e.lo), ..e });
            // The most worthwhile small job, but its route is busy: it waits too.
            if let Some(w) = small_worth
                && (arrival - ctx.now).0 > 1.1 * (bound - ctx.now).0 + 1e-6
            {
                hold_back(small, (d, e.gi, w, bound));
                continue;
            }
            let c = Choice { aged: false, start: free.max(arrival).max(g.after), source, ratio: e.ratio, group: e.gi, oldest: g.oldest };
            if best.as_ref().is_none_or(|b| better(&c, b)) {
                best = Some(c);
            }
        }
        for e in back {
            pq.push(e);
        }
        best
    }

    /// Files in `pq` every group changed since the place's last visit, as seen from its
    /// device `d`: aged groups by age, young ones by a lower bound on their start, and those
    /// the batch rule finds small by their worth.
    fn file_changes(&self, ctx: &PlanCtx<'_>, groups: &mut Groups, bounds: &Bounds, pq: &mut PlaceQueue, d: DevId, aging: Seconds) {
        let m = ctx.dcg.compute(d).memory;
        let class = ctx.dcg.compute(d).class;
        let capacity = ctx.dcg.memory(m).capacity;
        while pq.cursor < groups.log.len() {
            let gi = groups.log[pq.cursor];
            pq.cursor += 1;
            let g = &groups.list[gi];
            let ver = g.ver;
            if !pq.file(gi, ver) || g.members.is_empty() || !ctx.can_run(g.kind, d) || g.need > capacity || !anchors_allow(ctx, groups, gi, m) {
                continue;
            }
            let g = &groups.list[gi];
            if ctx.now - g.oldest > aging {
                pq.aged.push(Keyed { key: g.oldest.0, gi, ver });
                continue;
            }
            let (lo, all_here, _) = lower_start(ctx, groups, bounds, gi, m);
            let g = &mut groups.list[gi];
            let rep = g.members[0];
            let ratio = g.exec.get_or(class.0 as usize, || ctx.exec_time(rep, class)).1;
            let not_source = !ctx.kinds[g.kind.index()].source;
            pq.push(Entry { lo, not_source, ratio, gi, ver });
            if !all_here
                && self.cfg.batch > 0.0
                && let Some(w) = self.worth(ctx, groups, bounds, gi, m, class)
            {
                pq.small.push(Keyed { key: -w, gi, ver });
            }
        }
    }

    /// The batch rule: how much of its fetch into `m` group `gi`'s run on `class` is worth,
    /// where less than the batch factor (cached: it depends on where the inputs are).
    fn worth(&self, ctx: &PlanCtx<'_>, groups: &mut Groups, bounds: &Bounds, gi: usize, m: MemId, class: crate::dcg::ClassId) -> Option<f64> {
        if let Some(&w) = groups.list[gi].worth.get(&(m, class.0)) {
            return w;
        }
        let rep = groups.list[gi].members[0];
        let fetch = ctx
            .jobs
            .get(rep)
            .inputs
            .iter()
            .filter(|&&x| ctx.data.semantics(x) == Semantics::Replicable && ctx.sched.ready_in(x, m).is_none())
            .map(|&x| (bounds.arrival(ctx, x, m) - ctx.now).0)
            .fold(0.0, f64::max);
        let exec = groups.list[gi].exec.get_or(class.0 as usize, || ctx.exec_time(rep, class)).0;
        let w = (exec.0 < self.cfg.batch * fetch).then(|| exec.0 / fetch);
        groups.list[gi].worth.insert((m, class.0), w);
        w
    }

    /// Group `gi`'s worth if the batch rule holds it back from `m` now: small, and its block
    /// would not stay once fetched (a block that stays is paid for once, for all the work to
    /// come; not cached, since room shrinks within a round).
    fn small_worth(&self, ctx: &PlanCtx<'_>, groups: &Groups, gi: usize, m: MemId, class: crate::dcg::ClassId) -> Option<f64> {
        if self.cfg.batch <= 0.0 {
            return None;
        }
        let w = groups.list[gi].worth.get(&(m, class.0)).copied().flatten()?;
        (!stays_once_fetched(ctx, groups.list[gi].members[0], m)).then_some(w)
    }

    /// The most worthwhile small group the place could take now, the only one the batch
    /// rule lets take a free route.
    fn top_small(&self, ctx: &PlanCtx<'_>, groups: &Groups, pq: &mut PlaceQueue, m: MemId, class: crate::dcg::ClassId) -> Option<usize> {
        let mut aside = Vec::new();
        let mut top = None;
        while let Some(k) = pq.small.pop() {
            let g = &groups.list[k.gi];
            if g.ver != k.ver || g.members.is_empty() {
                continue;
            }
            aside.push(k);
            if ctx.admits_need(g.kind, g.need, m) && self.small_worth(ctx, groups, k.gi, m, class).is_some() {
                top = Some(k.gi);
                break;
            }
        }
        pq.small.extend(aside);
        top
    }
}

/// Whether choice `c` beats `b` (see [`Gmb::choose`]).
fn better(c: &Choice, b: &Choice) -> bool {
    if c.aged != b.aged {
        c.aged
    } else if c.aged {
        c.oldest < b.oldest
    } else if (c.start.0 - b.start.0).abs() > 1e-9 {
        c.start < b.start
    } else if c.source != b.source {
        // Paths started as early as memory admits make the largest batches.
        c.source
    } else {
        c.ratio < b.ratio
    }
}

/// A lower bound on when group `gi` can start in memory `m` (its inputs there, its `after`
/// met), whether its inputs are all there already, and their exact arrival where known.
fn lower_start(ctx: &PlanCtx<'_>, groups: &mut Groups, bounds: &Bounds, gi: usize, m: MemId) -> (Seconds, bool, Option<Seconds>) {
    let (bound, all_here) = group_bound(ctx, groups, bounds, gi, m);
    let after = groups.list[gi].after;
    if all_here {
        return (bound.max(after), true, Some(bound));
    }
    let sig = group_sig(ctx, groups, gi);
    let exact = groups.arrival.get(&(sig, m)).copied();
    let known = exact.or_else(|| groups.stale.get(&(sig, m)).copied());
    (known.map_or(bound, |k| k.max(bound)).max(after), false, exact)
}

impl Scheduler for Gmb {
    fn name(&self) -> &str {
        "gmb"
    }

    fn plans_ahead(&self) -> bool {
        self.cfg.plan_ahead
    }

    fn merges_into_planned(&self) -> bool {
        self.cfg.merge_planned
    }

    fn runs_new_work_apart(&self) -> bool {
        self.cfg.merge_planned
    }

    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let stamp = ctx.model.channel_stamp();
        if !self.bounds.as_ref().is_some_and(|(s, b)| *s == stamp && b.n == ctx.dcg.memories().len()) {
            self.bounds = Some((stamp, Bounds::new(ctx)));
        }
        if !self.places.as_ref().is_some_and(|p| p.matches(ctx)) {
            self.places = Some(Places::new(ctx));
        }
        let (Some((_, bounds)), Some(places)) = (self.bounds.take(), self.places.take()) else { unreachable!("both set above") };
        let r = self.plan_with(ctx, &bounds, &places);
        self.bounds = Some((stamp, bounds));
        self.places = Some(places);
        r
    }
}

impl Gmb {
    fn plan_with(&mut self, ctx: &mut PlanCtx<'_>, bounds: &Bounds, places: &Places) -> Result<(), PlaceError> {
        let limit = ctx.now + self.cfg.horizon;
        let aging = self.cfg.aging.unwrap_or(self.cfg.horizon * 2.0);
        let ndev = ctx.dcg.computes().len();
        let mut groups = std::mem::replace(&mut self.groups, Groups::new());
        groups.reset();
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
        // `exhausted`: no work this round can start on the device within the window (it is
        // not offered work again until something changes); `failed`: a placement on it failed
        // this round, so the finish guard does not offer it either.
        let mut exhausted = vec![false; ndev];
        let mut failed = vec![false; ndev];
        // Work left queued this round for each busy device that finishes it first: the
        // finish guard counts it ahead of later jobs, so when more waits for a GPU than it
        // can run before a free CPU thread would finish a job, the thread takes that job.
        let mut owed = vec![Seconds::ZERO; ndev];
        // Whether a job was left queued for a busy device that finishes it first: a round is
        // then not empty for want of work, and nothing is forced onto worse devices.
        let mut waited = false;
        let mut deferred: Vec<(DevId, usize, JobId, Seconds)> = Vec::new();
        let mut small: Vec<Small> = Vec::new();
        let mut queues: Vec<PlaceQueue> = (0..places.list.len()).map(|_| PlaceQueue::default()).collect();
        // Blocks whose rent reached their size this round (see `GmbConfig::replicate`).
        let mut due: Vec<(DataId, MemId)> = Vec::new();
        while let Some(d) = (0..ndev)
            .map(|i| DevId(i as u32))
            .filter(|&d| !exhausted[d.index()])
            .map(|d| (ctx.device_free(d), d))
            .filter(|(t, _)| *t < limit)
            .min()
            .map(|(_, d)| d)
        {
            let m = ctx.dcg.compute(d).memory;
            let class = ctx.dcg.compute(d).class;
            let free = ctx.device_free(d);
            let best = self.choose(ctx, &mut groups, bounds, &mut queues[places.of[d.index()]], d, aging, &mut small);
            // A job that could not start within the window (its inputs arrive after
            // `now + k`) is not planned this round: the device would wait on the fetch with
            // nothing else planned, and a later round may find it a better job or place.
            // If a round would place nothing at all, each device's such job is placed at its end.
            if let Some(b) = best.filter(|b| !b.aged && b.start >= limit) {
                deferred.push((d, b.group, groups.list[b.group].members[0], b.start));
            }
            let best = best.filter(|b| b.aged || b.start < limit).map(|b| (b.aged, b.start, b.ratio, b.group));
            let Some((aged_pick, start, _, gi)) = best else {
                // Devices of one place differ only in when they are free: what cannot start
                // in the window here cannot on one of them that is free no sooner.
                for &o in &places.list[places.of[d.index()]].2 {
                    if ctx.device_free(o) >= free {
                        exhausted[o.index()] = true;
                    }
                }
                continue;
            };
            // Finish-time placement: GMB chose the job; it runs where it finishes first,
            // which is this device unless another would finish it sooner (a GPU beside a CPU
            // thread), so a slow device never takes work a faster one would finish first.
            let target = if self.cfg.finish_guard {
                let rep = groups.list[gi].members[0];
                let exec = groups.list[gi].exec.get_or(class.0 as usize, || ctx.exec_time(rep, class)).0;
                // An aged group was ranked without routing it: its start here is exact only
                // once routed, and it may go past the window wherever it finishes first.
                let (start, window) = if aged_pick {
                    match ctx.inputs_arrival(rep, m, self.cfg.route) {
                        Some((t, _, _)) => (free.max(t).max(groups.list[gi].after), Seconds(f64::INFINITY)),
                        None => (Seconds(f64::INFINITY), Seconds(f64::INFINITY)),
                    }
                } else {
                    (start, limit)
                };
                match self.finishes_first(ctx, &mut groups, bounds, places, gi, d, start + exec, window, &failed, &mut owed) {
                    Some(t) => t,
                    None => {
                        waited = true;
                        // It stays queued for a later round; the group's next member, which
                        // may be small enough for this device, is considered in its place.
                        groups.list[gi].members.remove(0);
                        groups.new_first(ctx, gi);
                        continue;
                    }
                }
            } else {
                d
            };
            let j = groups.list[gi].members[0];
            let rent = if self.cfg.replicate { self.rent_of(ctx, bounds, j, ctx.dcg.compute(target).memory) } else { None };
            match ctx.place(j, target, self.cfg.route) {
                Ok(_) => {
                    if let Some(r) = rent {
                        self.pay_rent(ctx, bounds, j, r, &mut due);
                    }
                }
                Err(PlaceError::Unreachable { .. }) => {
                    // Room or path vanished since the estimate: try this device again later.
                    exhausted[target.index()] = true;
                    failed[target.index()] = true;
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
            // Another device whose memory just gained or lost a replicable block may now have
            // work it did not before. (A moved block of the placed job's own, its rays, is in
            // no other queued job.)
            if change.blocks.iter().any(|&x| ctx.data.semantics(x) == Semantics::Replicable) {
                exhausted.iter_mut().for_each(|e| *e = false);
            }
        }
        if ctx.placed.is_empty() && !waited {
            for (d, gi, j, start) in deferred {
                if ctx.jobs.get(j).state != crate::job::JobState::Queued || groups.list[gi].members.first() != Some(&j) {
                    continue;
                }
                // On the device that finishes it first, past the window as it must be; where
                // that is a busy device with no room for it yet, it waits for it.
                let target = if self.cfg.finish_guard {
                    let class = ctx.dcg.compute(d).class;
                    let exec = groups.list[gi].exec.get_or(class.0 as usize, || ctx.exec_time(j, class)).0;
                    let first =
                        self.finishes_first(ctx, &mut groups, bounds, places, gi, d, start + exec, Seconds(f64::INFINITY), &failed, &mut owed);
                    let Some(t) = first else { continue };
                    t
                } else {
                    d
                };
                match ctx.place(j, target, self.cfg.route) {
                    Ok(_) | Err(PlaceError::Unreachable { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
        }
        // Small batches wait while something planned may add to them; when nothing at all
        // is planned, each device's most worthwhile one is placed.
        if ctx.placed.is_empty() && (0..ndev).all(|i| ctx.device_free(DevId(i as u32)) <= ctx.now) {
            small.sort_by(|a, b| b.2.total_cmp(&a.2));
            for (d, gi, _, _) in small {
                let Some(&j) = groups.list[gi].members.first() else { continue };
                if ctx.jobs.get(j).state != crate::job::JobState::Queued {
                    continue;
                }
                match ctx.place(j, d, self.cfg.route) {
                    Ok(_) | Err(PlaceError::Unreachable { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
        }
        // Blocks bought where their work has paid their size in moves: each copy is planned
        // once (a failed one, for room, is not tried again until its rent is paid again).
        for (x, h) in due {
            ctx.replicate(x, h, self.cfg.route);
            self.rent.remove(&(x, h));
        }
        self.groups = groups;
        Ok(())
    }
}
