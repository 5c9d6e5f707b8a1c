//! What a scheduler may look at and do during one planning round.

use crate::data::{DataId, DataTable};
use crate::dcg::{ChanId, Dcg, DevId, LinkId, MemId};
use crate::job::{JobId, JobKind, JobTable, KindId};
use crate::route::{Route, RoutePolicy, sdc};
use crate::schedule::{PlannedExec, Schedule, TaskState};
use crate::timeline::{Interval, Task};
use crate::timing::TimingModel;
use crate::units::{Bytes, Seconds};
use rustc_hash::FxHashMap as HashMap;
use std::collections::HashSet;

/// Why a job cannot be placed on a device.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlaceError {
    #[error("no kernel for job kind `{kind}` on {device} (backend `{backend}`)")]
    NoKernel { kind: String, device: String, backend: String },
    /// The job's inputs and output reservation exceed the device memory: it can never run
    /// there (StarPU issue 38 livelocks here; kairos refuses).
    #[error("job {job:?} ({kind}) needs {need:?} in {memory} at once, more than its capacity {capacity:?}")]
    TooBig { job: JobId, kind: String, need: Bytes, memory: String, capacity: Bytes },
    /// An input has no path (now) into the device's memory, or no room there yet.
    #[error("input {data:?} of job {job:?} cannot reach {memory} now")]
    Unreachable { job: JobId, data: DataId, memory: String },
    /// An anchored input of the job is elsewhere, and its kind does not gather.
    #[error("job {job:?} ({kind}) reads anchored data that is not in {memory}")]
    Anchored { job: JobId, kind: String, memory: String },
    /// A job no device of the cluster can ever run.
    #[error("job {job:?} ({kind}) can run on no device: {why}")]
    Unplaceable { job: JobId, kind: String, why: String },
}

/// Routes depend on where the copies are and from when, the size and the target; blocks
/// with equal copies share one. A block on its way out of some memory is routed alone
/// (and still by its copies: their ready times move as work is planned on them).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum RouteKey {
    Copies(Vec<(u32, u64)>),
    Block(DataId, Vec<(u32, u64)>),
}

#[derive(Debug, Clone)]
struct Cached {
    key: RouteKey,
    target: MemId,
    size: Bytes,
    sdc: bool,
    route: Option<Route>,
    chans: Vec<ChanId>,
    links: Vec<LinkId>,
    mems: Vec<MemId>,
    /// The [`Stamps`] epoch it was routed in.
    made: u64,
}

/// When each channel, link, memory and block last changed, as epochs: a cached route is
/// good while nothing it touches changed since it was routed. Invalidation is then a stamp
/// per changed thing, not a pass over the cache.
#[derive(Debug)]
struct Stamps {
    epoch: u64,
    chans: Vec<u64>,
    links: Vec<u64>,
    mems: Vec<u64>,
    blocks: HashMap<DataId, u64>,
    /// Per memory, the largest block any cached route brings into or through it, and
    /// whether one was routed while its block did not fit there beside what it held.
    biggest: Vec<Bytes>,
    tight: Vec<bool>,
}

impl Stamps {
    fn new(dcg: &Dcg) -> Stamps {
        Stamps {
            epoch: 1,
            chans: vec![0; dcg.channels().len()],
            links: vec![0; dcg.links().len()],
            mems: vec![0; dcg.memories().len()],
            blocks: HashMap::default(),
            biggest: vec![Bytes::ZERO; dcg.memories().len()],
            tight: vec![false; dcg.memories().len()],
        }
    }

    fn valid(&self, c: &Cached) -> bool {
        let block_ok = match c.key {
            RouteKey::Block(d, _) => self.blocks.get(&d).is_none_or(|&t| t < c.made),
            RouteKey::Copies(_) => true,
        };
        block_ok
            && c.chans.iter().all(|x| self.chans[x.index()] < c.made)
            && c.links.iter().all(|x| self.links[x.index()] < c.made)
            && c.mems.iter().all(|x| self.mems[x.index()] < c.made)
    }
}

/// The schedule, the queue and the model, for one planning round at time `now`.
#[derive(Debug)]
pub struct PlanCtx<'a> {
    pub now: Seconds,
    pub dcg: &'a Dcg,
    pub model: &'a TimingModel,
    pub kinds: &'a [JobKind],
    pub data: &'a DataTable,
    pub jobs: &'a mut JobTable,
    pub sched: &'a mut Schedule,
    /// Kernel availability, `[kind][device]`.
    runnable: &'a [Vec<bool>],
    /// Routes by a hash of their key; each bucket checks the full key.
    cache: HashMap<u64, Vec<Cached>>,
    stamps: Stamps,
    /// E-jobs placed in this round.
    pub placed: Vec<u32>,
    /// What the last [`place`](Self::place) changed, for schedulers that cache estimates.
    pub changed: Change,
    /// Which jobs this pass plans: real ones, or predicted ones (`Some(true)`), or all.
    pass: Option<bool>,
}

/// Channels, links and blocks whose state a placement changed.
#[derive(Debug, Clone, Default)]
pub struct Change {
    pub chans: Vec<ChanId>,
    pub links: Vec<LinkId>,
    pub blocks: Vec<DataId>,
    /// Jobs that became ready because the placed job was their last unplanned dependency.
    pub ready: Vec<JobId>,
}

impl<'a> PlanCtx<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        now: Seconds,
        dcg: &'a Dcg,
        model: &'a TimingModel,
        kinds: &'a [JobKind],
        data: &'a DataTable,
        jobs: &'a mut JobTable,
        sched: &'a mut Schedule,
        runnable: &'a [Vec<bool>],
    ) -> PlanCtx<'a> {
        PlanCtx {
            now,
            dcg,
            model,
            kinds,
            data,
            jobs,
            sched,
            runnable,
            cache: HashMap::default(),
            stamps: Stamps::new(dcg),
            placed: Vec::new(),
            changed: Change::default(),
            pass: None,
        }
    }

    /// Plans only real jobs (`false`) or only predicted ones (`true`) from now on. A round
    /// plans real work first, with predicted E-jobs after a device's real work giving way to
    /// it, and then the predictions behind it: a prediction never delays real work.
    pub fn set_pass(&mut self, predicted: bool) {
        self.pass = Some(predicted);
    }

    fn in_pass(&self, j: JobId) -> bool {
        self.pass.is_none_or(|p| self.jobs.get(j).predicted == p)
    }

    /// Whether device `d` has a kernel for job kind `k`.
    pub fn can_run(&self, k: KindId, d: DevId) -> bool {
        self.runnable[k.index()][d.index()]
    }

    /// Whether devices `d` and `o` run the same job kinds.
    pub fn runs_as(&self, d: DevId, o: DevId) -> bool {
        self.runnable.iter().all(|row| row[d.index()] == row[o.index()])
    }

    /// When device `d` is free for new work: for real work, where its real work ends
    /// (predicted E-jobs after it give way).
    pub fn device_free(&self, d: DevId) -> Seconds {
        if self.pass == Some(false) { self.sched.device_free_for_real(d, self.now) } else { self.sched.device_free(d, self.now) }
    }

    /// Ready jobs of this pass, oldest first.
    pub fn queue(&self) -> Vec<JobId> {
        self.jobs.queue().iter().copied().filter(|&j| self.in_pass(j)).collect()
    }

    /// Bytes job `j` needs in a device's memory at once: inputs and output estimate.
    pub fn memory_need(&self, j: JobId) -> Bytes {
        let job = self.jobs.get(j);
        let mut seen = HashSet::new();
        let inputs: Bytes = job.inputs.iter().filter(|d| seen.insert(**d)).map(|&d| self.data.size(d)).sum();
        inputs + job.output_estimate
    }

    /// Whether job `j` can run on device `d` as far as memory goes: its needs fit in the
    /// device's memory, and its anchored inputs are there (unless its kind gathers them).
    pub fn fits(&self, j: JobId, d: DevId) -> bool {
        let m = self.dcg.compute(d).memory;
        self.memory_need(j) <= self.dcg.memory(m).capacity && self.anchors_allow(j, m)
    }

    /// Whether memory `m` may take job `j` now as far as [source](crate::job::JobKind::source)
    /// jobs are held back: always for other kinds; for a source, while its needs and two
    /// of the largest replicable blocks fit beside the live data (or nothing is live).
    pub fn admits(&self, j: JobId, m: MemId) -> bool {
        let kind = self.jobs.get(j).kind;
        !self.kinds[kind.index()].source || self.admits_need(kind, self.memory_need(j), m)
    }

    /// [`admits`](Self::admits) for a job of `kind` that needs `need` (as `memory_need`
    /// gives it), for callers that keep the need.
    pub fn admits_need(&self, kind: KindId, need: Bytes, m: MemId) -> bool {
        if !self.kinds[kind.index()].source {
            return true;
        }
        let live = self.sched.residency[m.index()].live();
        live == Bytes::ZERO || live + need + self.sched.headroom <= self.dcg.memory(m).capacity
    }

    /// Whether every anchored input of job `j` is in memory `m`, or `j`'s kind gathers them.
    pub fn anchors_allow(&self, j: JobId, m: MemId) -> bool {
        let job = self.jobs.get(j);
        self.kinds[job.kind.index()].gathers
            || job.inputs.iter().all(|&x| self.data.semantics(x) != crate::data::Semantics::Anchored || self.sched.ready_in(x, m).is_some())
    }

    /// The cache slot of block `d`'s route into `m`, computed without allocating.
    fn route_hash(&self, d: DataId, m: MemId, policy: RoutePolicy) -> (u64, bool) {
        use std::hash::{Hash, Hasher};
        let mut h = rustc_hash::FxHasher::default();
        let doomed = self.sched.residency.iter().any(|r| r.is_doomed(d));
        if doomed {
            d.hash(&mut h);
        }
        self.sched.hash_sources(d, &mut h);
        (m, self.data.size(d), policy == RoutePolicy::Sdc).hash(&mut h);
        (h.finish(), doomed)
    }

    fn lookup(&mut self, d: DataId, m: MemId, policy: RoutePolicy) -> &Cached {
        let (h, doomed) = self.route_hash(d, m, policy);
        let size = self.data.size(d);
        let sdc = policy == RoutePolicy::Sdc;
        let sources = self.sched.sources(d);
        let copies = sources.iter().map(|s| (s.0.0, s.1.0.to_bits())).collect();
        let key = if doomed { RouteKey::Block(d, copies) } else { RouteKey::Copies(copies) };
        let stamps = &self.stamps;
        let pos = match self.cache.get_mut(&h) {
            Some(b) => {
                b.retain(|c| stamps.valid(c));
                b.iter().position(|c| c.key == key && c.target == m && c.size == size && c.sdc == sdc)
            }
            None => None,
        };
        if let Some(i) = pos {
            // Invariant: a cached route that is still valid is no earlier than routing again
            // would give (a later one is safe, only less good; an earlier one would plan a
            // transfer the channels cannot run).
            #[cfg(debug_assertions)]
            if policy == RoutePolicy::Sdc {
                let view = self.sched.view(self.dcg, self.model, self.now, Some(d));
                let fresh = sdc::route(self.dcg, &view, size, &sources, m, self.now).map(|r| r.arrival);
                let cached = self.cache[&h][i].route.as_ref().map(|r| r.arrival);
                debug_assert!(
                    match (cached, fresh) {
                        (Some(c), Some(f)) => f.0 <= c.0 + 1e-9,
                        (Some(_), None) => false,
                        (None, _) => true,
                    },
                    "cached route of {d:?} into {m:?} arrives at {cached:?}, routing again gives {fresh:?}"
                );
            }
            return &self.cache[&h][i];
        }
        let view = self.sched.view(self.dcg, self.model, self.now, Some(d));
        let route = match policy {
            RoutePolicy::Sdc => sdc::route(self.dcg, &view, size, &sources, m, self.now),
            RoutePolicy::Direct => sdc::direct(self.dcg, &view, size, &sources, m, self.now),
        };
        let (mut chans, mut links, mut mems) = (Vec::new(), Vec::new(), vec![m]);
        if let Some(r) = &route {
            for hop in &r.hops {
                chans.push(hop.chan);
                links.extend(self.dcg.channel(hop.chan).links.iter().copied());
                mems.push(self.dcg.channel(hop.chan).to);
            }
        }
        for x in &mems {
            let big = &mut self.stamps.biggest[x.index()];
            *big = (*big).max(size);
            let r = &self.sched.residency[x.index()];
            if r.used() + size > r.capacity {
                self.stamps.tight[x.index()] = true;
            }
        }
        let b = self.cache.entry(h).or_default();
        b.push(Cached { key, target: m, size, sdc, route, chans, links, mems, made: self.stamps.epoch });
        b.last().expect("just pushed")
    }

    /// A fast path for the common case of a cached route: only its arrival and what it uses.
    fn cached_arrival(&mut self, d: DataId, m: MemId, policy: RoutePolicy) -> Option<(Seconds, &[ChanId], &[LinkId])> {
        let (h, _) = self.route_hash(d, m, policy);
        let size = self.data.size(d);
        let sdc = policy == RoutePolicy::Sdc;
        let hit =
            self.cache.get(&h).is_some_and(|b| b.len() == 1 && b[0].target == m && b[0].size == size && b[0].sdc == sdc && self.stamps.valid(&b[0]));
        let c = if hit { &self.cache[&h][0] } else { self.lookup(d, m, policy) };
        c.route.as_ref().map(|r| (r.arrival, c.chans.as_slice(), c.links.as_slice()))
    }

    fn route_cached(&mut self, d: DataId, m: MemId, policy: RoutePolicy) -> Option<Route> {
        self.lookup(d, m, policy).route.clone()
    }

    /// Drops cached routes that a change to these channels, links, memories or blocks may
    /// have made wrong. Channel finish times only grow and room only shrinks within a
    /// round, so a cached route that touches none of them is still the best.
    fn invalidate(&mut self, chans: &[ChanId], links: &[LinkId], mems: &[MemId], blocks: &[DataId]) {
        if chans.is_empty() && mems.is_empty() && blocks.is_empty() {
            return;
        }
        let s = &mut self.stamps;
        for x in chans {
            s.chans[x.index()] = s.epoch;
        }
        for x in links {
            s.links[x.index()] = s.epoch;
        }
        // Room in a memory matters to a route only where the route's block does not fit
        // beside what the memory holds (`Residency::plan_room`): a memory where every cached
        // route's block fitted when it was routed, and still does, keeps them.
        for x in mems {
            let r = &self.sched.residency[x.index()];
            if s.tight[x.index()] || r.used() + s.biggest[x.index()] > r.capacity {
                s.mems[x.index()] = s.epoch;
            }
        }
        for &d in blocks {
            s.blocks.insert(d, s.epoch);
        }
        s.epoch += 1;
    }

    fn check_kernel(&self, j: JobId, d: DevId) -> Result<(), PlaceError> {
        let kind = self.jobs.get(j).kind;
        if self.can_run(kind, d) {
            return Ok(());
        }
        let dev = self.dcg.compute(d);
        Err(PlaceError::NoKernel { kind: self.kinds[kind.index()].name.clone(), device: dev.name.clone(), backend: dev.backend.clone() })
    }

    fn check_fit(&self, j: JobId, d: DevId) -> Result<(), PlaceError> {
        if self.fits(j, d) {
            return Ok(());
        }
        let m = self.dcg.memory(self.dcg.compute(d).memory);
        if !self.anchors_allow(j, self.dcg.compute(d).memory) {
            return Err(PlaceError::Anchored { job: j, kind: self.kinds[self.jobs.get(j).kind.index()].name.clone(), memory: m.name.clone() });
        }
        Err(PlaceError::TooBig {
            job: j,
            kind: self.kinds[self.jobs.get(j).kind.index()].name.clone(),
            need: self.memory_need(j),
            memory: m.name.clone(),
            capacity: m.capacity,
        })
    }

    fn sizes(&self, j: JobId) -> Vec<Bytes> {
        let job = self.jobs.get(j);
        match &job.size_hint {
            Some(h) => h.clone(),
            None => job.inputs.iter().map(|&d| self.data.size(d)).collect(),
        }
    }

    /// When every input of job `j` can be in memory `m` (routing missing ones by `policy`),
    /// with the channels and links the routes use. `None` if some input cannot get there.
    pub fn inputs_arrival(&mut self, j: JobId, m: MemId, policy: RoutePolicy) -> Option<(Seconds, Vec<ChanId>, Vec<LinkId>)> {
        let mut t = Seconds::ZERO;
        let (mut chans, mut links) = (Vec::new(), Vec::new());
        for i in 0..self.jobs.get(j).inputs.len() {
            let data = self.jobs.get(j).inputs[i];
            match self.sched.ready_in(data, m) {
                Some(r) => t = t.max(r),
                None => {
                    let (a, c, l) = self.cached_arrival(data, m, policy)?;
                    t = t.max(a);
                    chans.extend_from_slice(c);
                    links.extend_from_slice(l);
                }
            }
        }
        Some((t, chans, links))
    }

    /// The earliest start the `after` dependencies of job `j` allow.
    pub fn after_ready(&self, j: JobId) -> Seconds {
        let mut t = Seconds::ZERO;
        for &a in &self.jobs.get(j).after {
            if let Some(e) = self.jobs.exec_of(a) {
                let ex = &self.sched.execs[e as usize];
                t = t.max(ex.actual.map_or(ex.at.end, |x| x.end));
            }
        }
        t
    }

    /// Planned exec time of job `j` on a device of class `class`, and `T_setup / T_exec`.
    pub fn exec_time(&self, j: JobId, class: crate::dcg::ClassId) -> (Seconds, f64) {
        let job = self.jobs.get(j);
        let p = self.model.exec_params(class, job.kind);
        let t = p.time(&self.sizes(j)) * self.model.data_factor(job.kind, self.data.block_of(&job.inputs));
        (t, if t.0 > 0.0 { p.setup.0 / t.0 } else { 1.0 })
    }

    /// When block `x` could be in memory `m`, routed by `policy` with the channels' planned
    /// load: now where it is there already. `None` where no route can bring it.
    pub fn arrival(&mut self, x: DataId, m: MemId, policy: RoutePolicy) -> Option<Seconds> {
        match self.sched.ready_in(x, m) {
            Some(t) => Some(t),
            None => self.cached_arrival(x, m, policy).map(|(t, _, _)| t),
        }
    }

    /// Plans a copy of replicable block `x` into memory `m` that no job waits for yet (a
    /// replica bought ahead of its work), routed by `policy`. Only where every memory the
    /// route enters has room for it beside what it holds, so that nothing is evicted for it.
    /// Returns its arrival; `None` where it is there or on its way already, or no such route
    /// exists.
    pub fn replicate(&mut self, x: DataId, m: MemId, policy: RoutePolicy) -> Option<Seconds> {
        debug_assert_eq!(self.data.semantics(x), crate::data::Semantics::Replicable);
        let size = self.data.size(x);
        let roomy = |s: &Schedule, at: MemId| {
            let r = &s.residency[at.index()];
            r.contains(x) || r.used() + size <= r.capacity
        };
        if self.sched.ready_in(x, m).is_some() || !roomy(self.sched, m) {
            return None;
        }
        let route = self.route_cached(x, m, policy)?;
        if route.hops.iter().any(|h| !roomy(self.sched, self.dcg.channel(h.chan).to)) {
            return None;
        }
        let (_, arrival) = self.sched.commit_route(self.dcg, self.data, x, &route, self.now);
        let chans: Vec<ChanId> = route.hops.iter().map(|h| h.chan).collect();
        let links: Vec<LinkId> = chans.iter().flat_map(|c| self.dcg.channel(*c).links.iter().copied()).collect();
        let mut mems: Vec<MemId> = chans.iter().map(|c| self.dcg.channel(*c).to).collect();
        mems.push(route.source);
        self.invalidate(&chans, &links, &mems, &[x]);
        self.changed.chans.extend(chans);
        self.changed.links.extend(links);
        self.changed.blocks.push(x);
        Some(arrival)
    }

    /// Places job `j` on device `d`: T-jobs for every missing input (routed by `policy`),
    /// then the E-job. Returns the E-job's index in the schedule.
    pub fn place(&mut self, j: JobId, d: DevId, policy: RoutePolicy) -> Result<u32, PlaceError> {
        self.check_kernel(j, d)?;
        self.check_fit(j, d)?;
        let m = self.dcg.compute(d).memory;
        let job = self.jobs.get(j).clone();
        if !self.admits(j, m) {
            return Err(PlaceError::Unreachable {
                job: j,
                data: job.inputs.first().copied().unwrap_or(DataId(0)),
                memory: self.dcg.memory(m).name.clone(),
            });
        }
        let mut distinct = Vec::new();
        for &x in &job.inputs {
            if !distinct.contains(&x) {
                distinct.push(x);
            }
        }
        // Everything missing must fit at once, next to what is already there, and so must
        // the output's room: a failure found only after the routes are committed would leave
        // their transfers planned.
        let missing: Bytes = distinct.iter().filter(|&&x| !self.sched.residency[m.index()].contains(x)).map(|&x| self.data.size(x)).sum();
        let probe = self.sched.view(self.dcg, self.model, self.now, None);
        let wanted = missing + job.output_estimate;
        if wanted > Bytes::ZERO && crate::route::ChannelState::space_from(&probe, m, wanted).is_none() {
            return Err(PlaceError::Unreachable { job: j, data: distinct[0], memory: self.dcg.memory(m).name.clone() });
        }
        if !job.predicted {
            self.sched.withdraw_trailing_predictions(self.dcg, d);
        }
        let mut deps: Vec<Task> = Vec::new();
        let mut ready = self.device_free(d).max(self.after_ready(j));
        let mut pinned: Vec<(DataId, Seconds)> = Vec::new();
        let far = Seconds(f64::MAX);
        let mut failure = None;
        self.changed = Change::default();
        // Whether an input already here was pinned since routes into `m` were cached: they
        // may make room by evicting it, so they are routed again.
        let mut pinned_here = false;
        for &x in &distinct {
            if let Some(t) = self.sched.ready_in(x, m) {
                pinned_here = true;
                if let Some(task) = self.sched.arrival_task(x, m) {
                    deps.push(task);
                }
                if let Some((owner, _)) = self.sched.owner(x) {
                    deps.push(owner);
                }
                ready = ready.max(t);
            } else {
                if std::mem::take(&mut pinned_here) {
                    self.invalidate(&[], &[], &[m], &[]);
                }
                let Some(route) = self.route_cached(x, m, policy) else {
                    failure = Some(PlaceError::Unreachable { job: j, data: x, memory: self.dcg.memory(m).name.clone() });
                    break;
                };
                let evicted_before = self.sched.evictions.len();
                let (task, arrival) = self.sched.commit_route(self.dcg, self.data, x, &route, self.now);
                let chans: Vec<ChanId> = route.hops.iter().map(|h| h.chan).collect();
                let links: Vec<LinkId> = chans.iter().flat_map(|c| self.dcg.channel(*c).links.iter().copied()).collect();
                let mut mems: Vec<MemId> = chans.iter().map(|c| self.dcg.channel(*c).to).collect();
                mems.push(route.source);
                let mut blocks = vec![x];
                blocks.extend(self.sched.evictions[evicted_before..].iter().map(|e| e.1));
                self.invalidate(&chans, &links, &mems, &blocks);
                self.changed.chans.extend(chans);
                self.changed.links.extend(links);
                self.changed.blocks.extend(blocks);
                deps.extend(task);
                ready = ready.max(arrival);
            }
            let prior = self.sched.residency[m.index()].get(x).map_or(Seconds::ZERO, |c| c.release);
            self.sched.residency[m.index()].pin(x, far);
            pinned.push((x, prior));
        }
        if let Some(e) = failure {
            for (x, prior) in pinned {
                self.sched.residency[m.index()].unpin(x);
                if let Some(c) = self.sched.residency[m.index()].get_mut(x) {
                    c.release = prior;
                }
            }
            return Err(e);
        }
        for &a in &job.after {
            if let Some(e) = self.jobs.exec_of(a)
                && self.sched.execs[e as usize].state != TaskState::Done
            {
                deps.push(Task::Exec(e));
            }
        }
        deps.sort();
        deps.dedup();
        let class = self.dcg.compute(d).class;
        let sizes = self.sizes(j);
        let exec = self.model.exec_time_on(d, class, job.kind, self.data.block_of(&job.inputs), &sizes);
        let mut at = Interval::new(ready, ready + exec);
        // Room for the output, while the inputs are still pinned so it cannot evict them.
        let room = if job.output_estimate > Bytes::ZERO { self.sched.reserve_room(m, job.output_estimate) } else { Some(Seconds::ZERO) };
        // Pins were placeholders until the end was known; the exec pins for real.
        for (x, prior) in pinned {
            let r = &mut self.sched.residency[m.index()];
            r.unpin(x);
            if let Some(c) = r.get_mut(x) {
                c.release = prior;
            }
        }
        let Some(room) = room else {
            return Err(PlaceError::Unreachable { job: j, data: distinct[0], memory: self.dcg.memory(m).name.clone() });
        };
        if room > at.start {
            at = Interval::new(room, room + exec);
        }
        let e = self.sched.commit_exec(
            self.dcg,
            PlannedExec {
                device: d,
                kind: job.kind,
                jobs: vec![j],
                inputs: distinct,
                sizes,
                at,
                deps,
                reserve: job.output_estimate,
                predicted: job.predicted,
                planned_at: self.now,
                state: TaskState::Planned,
                actual: None,
            },
        );
        for &x in &self.sched.execs[e as usize].inputs.clone() {
            if self.data.semantics(x).is_movable() {
                self.sched.set_owner(x, e);
            }
        }
        self.changed.ready = self.jobs.mark_planned(j, e);
        self.changed.ready.retain(|&r| self.pass.is_none_or(|p| self.jobs.get(r).predicted == p));
        self.invalidate(&[], &[], &[m], &[]);
        self.placed.push(e);
        Ok(e)
    }
}
