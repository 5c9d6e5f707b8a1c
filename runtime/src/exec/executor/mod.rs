//! The executor: follows every timeline in order, starts a task once its dependencies have
//! finished (and, for a T-job, once its target memory really has room), feeds measured
//! times to the model, places what jobs create, merges mergeable blocks, checks predictions
//! and asks the scheduler for more when a device runs out of planned work.

mod claims;
mod merge;
mod outcome;
mod prediction;

use super::clock::{Clock, Done};
use crate::backend::{MemoryStore, TransferWork, Work};
use crate::data::{DataId, DataTable, Payload, Semantics};
use crate::dcg::{Dcg, DevId, MemId};
use crate::error::RunError;
use crate::job::{DataRef, JobCtx, JobId, JobKind, JobSpec, JobState, JobTable, KindId};
use crate::kernel::KernelFormat;
use crate::predict::{Prediction, Predictor, Spawned};
use crate::report::{ChannelReport, DeviceReport, LinkReport, MemoryReport, PredictionReport, Report};
use crate::sched::{Finished, PlanCtx, Scheduler};
use crate::schedule::{Schedule, TaskState};
use crate::timeline::{Interval, Task};
use crate::timing::TimingModel;
use crate::units::{Bytes, Seconds};
use std::collections::{HashMap, HashSet};
use std::time::Instant;

/// Queued jobs that a new mergeable block may join: same kind, same other inputs, the
/// mergeable input of the same class and key in the same memory.
type MergeKey = (KindId, Vec<DataId>, usize, u16, u64, MemId);

/// How far down a channel's planned transfers the executor looks for one that is ready
/// when the first is not (see `start_ready`).
const CHANNEL_LOOKAHEAD: usize = 8;

/// Per round, the weight the planner's load keeps of what it was (about the last ten
/// rounds count).
const PLANNER_DECAY: f64 = 0.9;

pub(crate) struct Executor<'a> {
    pub dcg: &'a Dcg,
    pub kinds: &'a [JobKind],
    pub data: DataTable,
    pub jobs: JobTable,
    pub sched: Schedule,
    pub model: TimingModel,
    pub stores: Vec<Box<dyn MemoryStore>>,
    pub clock: Box<dyn Clock + 'a>,
    pub scheduler: Box<dyn Scheduler>,
    pub predictor: Option<Box<dyn Predictor>>,
    pub predict_depth: usize,
    /// `[kind][device]`: the kernel format the device runs the kind in, if any.
    kernels: Vec<Vec<Option<KernelFormat>>>,
    pub runnable: Vec<Vec<bool>>,
    pub validate: bool,
    pub faults: Vec<(Seconds, crate::exec::truth::Fault)>,
    running_dev: Vec<Option<u32>>,
    running_chan: Vec<Option<u32>>,
    not_before: HashMap<Task, Seconds>,
    /// The times in `not_before`, counted: the next wake-up without a scan.
    wakes: std::collections::BTreeMap<Seconds, u32>,
    /// Per memory, tasks that will take room there (T-jobs into it, E-jobs reserving output),
    /// by planned start. Room is granted in that order, so a task planned later never takes
    /// the room the plan gave an earlier one.
    claims: Vec<std::collections::BTreeSet<(Seconds, Task)>>,
    devs: Vec<DeviceReport>,
    chans: Vec<ChannelReport>,
    link_bytes: Vec<u64>,
    last_t: Seconds,
    sched_s: f64,
    rounds: u64,
    merged: u64,
    merge_index: HashMap<MergeKey, JobId>,
    /// Jobs below this id have had their predictions made: every job is `Queued` when
    /// submitted and a round predicts first, so the next round sees each new job once.
    predicted_below: usize,
    /// Predicted jobs by the job they were predicted from.
    predicted_children: HashMap<JobId, Vec<JobId>>,
    /// Made, confirmed, withdrawn to let real work pass.
    predictions: (u64, u64, u64),
    /// Set while a stalled run looks for a claim that may pass the first in line.
    unjam: bool,
    /// Replicable copies that arrived by transfer and no job has read yet: the next read of
    /// one is a cache miss of its memory.
    fetched: HashSet<(MemId, DataId)>,
    /// Per memory, E-job reads of replicable blocks, and those that were misses.
    reads: Vec<(u64, u64)>,
    dirty: bool,
    /// Devices the last round left without work: they do not call for a round until they
    /// finish a job (see the scheduler module's docs).
    declined: Vec<bool>,
    /// Planned E-jobs a device took from a twin's backlog (`steal_for`).
    stolen: u64,
    /// Jobs that created more than their output estimate.
    beyond_estimate: u64,
    /// Spawns that did not join a queued job because `split_pays`.
    run_apart: u64,
    /// When the planner is free for the round that something is waiting for.
    plan_wake: Option<Seconds>,
    /// What a planning round costs, a moving average of the recent rounds as charged.
    round_cost: Seconds,
    /// The planner's recent busy time and the span it was busy in (each decayed by
    /// `PLANNER_DECAY` a round), and when the last round's charge ended.
    planner_load: (f64, f64, Seconds),
}

impl<'a> Executor<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dcg: &'a Dcg,
        kinds: &'a [JobKind],
        kernels: Vec<Vec<Option<KernelFormat>>>,
        data: DataTable,
        jobs: JobTable,
        sched: Schedule,
        model: TimingModel,
        stores: Vec<Box<dyn MemoryStore>>,
        clock: Box<dyn Clock + 'a>,
        scheduler: Box<dyn Scheduler>,
    ) -> Executor<'a> {
        let runnable = kernels.iter().map(|k| k.iter().map(Option::is_some).collect()).collect();
        let mut sched = sched;
        let largest = (0..data.len() as u32).map(DataId).filter(|&d| data.semantics(d) == Semantics::Replicable).map(|d| data.size(d)).max();
        sched.headroom = largest.map_or(Bytes::ZERO, |b| Bytes(2 * b.0));
        for (i, st) in stores.iter().enumerate() {
            let b = st.bytes().0 as i64;
            sched.add_present(MemId(i as u32), b);
        }
        Executor {
            dcg,
            kinds,
            data,
            jobs,
            sched,
            model,
            stores,
            clock,
            scheduler,
            predictor: None,
            predict_depth: 0,
            kernels,
            runnable,
            validate: cfg!(debug_assertions),
            faults: Vec::new(),
            running_dev: vec![None; dcg.computes().len()],
            running_chan: vec![None; dcg.channels().len()],
            not_before: HashMap::new(),
            wakes: Default::default(),
            claims: vec![Default::default(); dcg.memories().len()],
            devs: dcg
                .computes()
                .iter()
                .map(|d| DeviceReport {
                    name: d.name.clone(),
                    class: dcg.class_name(d.class).into(),
                    backend: d.backend.clone(),
                    ..Default::default()
                })
                .collect(),
            chans: dcg.channels().iter().map(|c| ChannelReport { name: c.name.clone(), kind: c.kind.clone(), ..Default::default() }).collect(),
            link_bytes: vec![0; dcg.links().len()],
            last_t: Seconds::ZERO,
            sched_s: 0.0,
            rounds: 0,
            merged: 0,
            merge_index: HashMap::new(),
            predicted_below: 0,
            predicted_children: HashMap::new(),
            predictions: (0, 0, 0),
            unjam: false,
            fetched: HashSet::new(),
            reads: vec![(0, 0); dcg.memories().len()],
            dirty: true,
            declined: vec![false; dcg.computes().len()],
            stolen: 0,
            beyond_estimate: 0,
            run_apart: 0,
            plan_wake: None,
            round_cost: Seconds::ZERO,
            planner_load: (0.0, 0.0, Seconds::ZERO),
        }
    }

    fn kernels_ok(&self) -> impl Fn(KindId, DevId) -> bool + '_ {
        move |k: KindId, d: DevId| self.runnable[k.index()][d.index()]
    }

    /// Runs until no work is left. Returns the report.
    pub fn run(&mut self) -> Result<Report, RunError> {
        for j in self.jobs.queue().iter().copied().collect::<Vec<_>>() {
            self.index_for_merge(j);
        }
        self.faults.sort_by_key(|a| a.0);
        loop {
            self.apply_faults();
            // One planner: a round starts when the previous one's charge has ended, and
            // then plans everything that changed meanwhile.
            if self.dirty && self.wants_plan() {
                if self.clock.planner_free() > self.clock.now() {
                    self.plan_wake = Some(self.clock.planner_free());
                } else {
                    self.plan_wake = None;
                    self.plan_round()?;
                }
            }
            self.start_ready()?;
            if self.finished() {
                break;
            }
            let busy = self.running_dev.iter().any(|r| r.is_some()) || self.running_chan.iter().any(|r| r.is_some());
            let wake = self.next_wake();
            if !busy && wake.is_none() {
                // Nothing runs and nothing can start: plan, or report why not.
                self.plan_round()?;
                self.start_ready()?;
                let busy = self.running_dev.iter().any(|r| r.is_some()) || self.running_chan.iter().any(|r| r.is_some());
                if !busy && self.next_wake().is_none() {
                    // Claims in planned order can wait on each other across memories: break
                    // the cycle by letting what fits in the room left pass the first in line.
                    self.unjam = true;
                    self.start_ready()?;
                    self.unjam = false;
                    let busy = self.running_dev.iter().any(|r| r.is_some()) || self.running_chan.iter().any(|r| r.is_some());
                    if !busy {
                        return Err(self.stalled());
                    }
                    tracing::debug!("memory claims jammed; one passed the first in line");
                }
                continue;
            }
            let done = self.clock.wait(wake).map_err(|m| RunError::Backend { message: m })?;
            self.account(self.clock.now());
            for d in done {
                match d {
                    Done::Exec { exec, ctx, result, started, ended } => self.exec_done(exec, ctx, result, started, ended)?,
                    Done::Transfer { transfer, payload, io_bytes, started, ended } => {
                        self.transfer_done(transfer, payload, io_bytes, started, ended)?
                    }
                    Done::Wake => {}
                }
            }
        }
        if self.validate {
            self.sched.validate(self.dcg, &self.kernels_ok()).map_err(RunError::Invalid)?;
        }
        Ok(self.report())
    }

    fn apply_faults(&mut self) {
        let now = self.clock.now();
        while self.faults.first().is_some_and(|f| f.0 <= now) {
            let (_, f) = self.faults.remove(0);
            tracing::info!(?f, "fault injected");
            self.clock.inject(self.dcg, &f);
        }
    }

    fn wants_plan(&self) -> bool {
        !self.jobs.queue().is_empty() && (0..self.sched.devices.len()).any(|i| !self.declined[i] && self.hungry(i))
    }

    /// Device `i` has no planned work left, or, for a scheduler that plans ahead, less than
    /// two rounds of planning take. Predicted E-jobs are not work: they never run, and a
    /// device whose timeline holds only them would otherwise wait for no round (at depth 2,
    /// rounds fell tenfold and throughput by 72%).
    fn hungry(&self, i: usize) -> bool {
        let real_end = self.sched.devices[i].pending().iter().rev().find(|e| !self.is_predicted(e.1)).map(|e| e.0.end);
        if self.scheduler.plans_ahead() {
            real_end.is_none_or(|end| end < self.clock.now() + self.round_cost * 2.0)
        } else {
            real_end.is_none() && self.running_dev[i].is_none()
        }
    }

    fn finished(&self) -> bool {
        self.jobs.queue().iter().all(|&j| self.jobs.get(j).predicted)
            && self.jobs.blocked() == 0
            && self.running_dev.iter().all(|r| r.is_none())
            && self.running_chan.iter().all(|r| r.is_none())
            && self.sched.devices.iter().all(|t| t.pending().iter().all(|e| self.is_predicted(e.1)))
            && self.sched.channels.iter().all(|t| t.idle())
    }

    fn is_predicted(&self, t: Task) -> bool {
        matches!(t, Task::Exec(e) if self.sched.execs[e as usize].predicted)
    }

    /// Task `t` may not start before `at` (the planning that made it was charged until then).
    fn hold_until(&mut self, t: Task, at: Seconds) {
        if let Some(old) = self.not_before.insert(t, at) {
            self.drop_wake(old);
        }
        *self.wakes.entry(at).or_default() += 1;
    }

    fn release_hold(&mut self, t: Task) {
        if let Some(old) = self.not_before.remove(&t) {
            self.drop_wake(old);
        }
    }

    fn drop_wake(&mut self, at: Seconds) {
        if let Some(n) = self.wakes.get_mut(&at) {
            *n -= 1;
            if *n == 0 {
                self.wakes.remove(&at);
            }
        }
    }

    fn next_wake(&self) -> Option<Seconds> {
        let now = self.clock.now();
        let fault = self.faults.first().map(|f| f.0).filter(|&t| t > now);
        let planned = self.wakes.range((std::ops::Bound::Excluded(now), std::ops::Bound::Unbounded)).next().map(|(t, _)| *t);
        let plan = self.plan_wake.filter(|&t| t > now);
        planned.into_iter().chain(fault).chain(plan).min()
    }

    fn plan_round(&mut self) -> Result<(), RunError> {
        self.dirty = false;
        self.predict();
        let now = self.clock.now();
        let t0 = Instant::now();
        // Part of planning (and charged as such): the blocks queued jobs read, for eviction.
        self.sched.demand.clear();
        for &j in self.jobs.queue() {
            let job = self.jobs.get(j);
            let total: u64 = job.inputs.iter().map(|&x| self.data.size(x).0).sum();
            for &x in &job.inputs {
                *self.sched.demand.entry(x).or_default() += (total - self.data.size(x).0).max(1);
            }
        }
        let before = self.sched.execs.len();
        let before_x = self.sched.transfers.len();
        let placed = {
            let mut ctx = PlanCtx::new(now, self.dcg, &self.model, self.kinds, &self.data, &mut self.jobs, &mut self.sched, &self.runnable);
            // Predicted jobs become ready as their parents are placed: with prediction on,
            // real work is planned first, then the predictions ready by then.
            let predicting = self.predictor.is_some() && self.predict_depth > 0;
            if predicting {
                ctx.set_pass(false);
            }
            self.scheduler.plan(&mut ctx).map_err(RunError::Place)?;
            if predicting && ctx.jobs.queue().iter().any(|&j| ctx.jobs.get(j).predicted) {
                ctx.set_pass(true);
                self.scheduler.plan(&mut ctx).map_err(RunError::Place)?;
            }
            ctx.placed.len()
        };
        let wall = t0.elapsed();
        self.sched_s += wall.as_secs_f64();
        self.finish_withdrawn(before);
        for e in before..self.sched.execs.len() {
            let ex = &self.sched.execs[e];
            if ex.reserve > Bytes::ZERO && ex.state == TaskState::Planned {
                let m = self.dcg.compute(ex.device).memory;
                self.claims[m.index()].insert((ex.at.start, Task::Exec(e as u32)));
            }
        }
        for x in before_x..self.sched.transfers.len() {
            let t = &self.sched.transfers[x];
            self.claims[self.dcg.channel(t.chan).to.index()].insert((t.at.start, Task::Transfer(x as u32)));
        }
        self.rounds += 1;
        self.round_cost = self.round_cost * 0.7 + self.clock.planning_cost(wall) * 0.3;
        for i in 0..self.declined.len() {
            self.declined[i] = self.hungry(i);
        }
        let ready_at = self.clock.charge(wall);
        let (busy, span, last) = self.planner_load;
        let (cost, end) = (self.clock.planning_cost(wall).0, ready_at.max(self.clock.now()));
        self.planner_load = (busy * PLANNER_DECAY + cost, span * PLANNER_DECAY + (end - last).0.max(cost), end);
        if ready_at > now {
            let planned: Vec<usize> = (before..self.sched.execs.len()).filter(|&e| self.sched.execs[e].state == TaskState::Planned).collect();
            for e in planned {
                self.hold_until(Task::Exec(e as u32), ready_at);
            }
            for x in before_x..self.sched.transfers.len() {
                self.hold_until(Task::Transfer(x as u32), ready_at);
            }
        }
        self.drain_evictions();
        if self.validate {
            self.sched.validate(self.dcg, &self.kernels_ok()).map_err(RunError::Invalid)?;
        }
        tracing::debug!(placed, rounds = self.rounds, "planning round");
        Ok(())
    }

    fn start_ready(&mut self) -> Result<(), RunError> {
        let now = self.clock.now();
        // Work to take only exists where a device has planned work behind what it runs next.
        let backlog = (0..self.dcg.computes().len()).any(|o| self.sched.devices[o].pending().len() > usize::from(self.running_dev[o].is_none()));
        for d in 0..self.dcg.computes().len() {
            if self.running_dev[d].is_some() {
                continue;
            }
            if backlog && self.sched.devices[d].idle() {
                self.steal_for(d, now);
            }
            self.yield_predicted(d, now);
            let Some(Task::Exec(e)) = self.sched.devices[d].next() else { continue };
            let ex = &self.sched.execs[e as usize];
            if ex.predicted || !self.deps_done(&ex.deps) || self.not_before.get(&Task::Exec(e)).is_some_and(|&t| t > now) {
                continue;
            }
            let m = self.dcg.compute(DevId(d as u32)).memory;
            if ex.reserve > Bytes::ZERO && !self.room_beside_earlier(m, (ex.at.start, Task::Exec(e)), ex.reserve) {
                continue;
            }
            let ex = ex.clone();
            self.claims[m.index()].remove(&(ex.at.start, Task::Exec(e)));
            let mut inputs = Vec::with_capacity(ex.inputs.len());
            for &x in &ex.inputs {
                let Some(p) = self.stores[m.index()].get(x) else {
                    return Err(RunError::Internal(format!(
                        "E-job {e} on {} started without input {x:?} in {}",
                        self.dcg.computes()[d].name,
                        self.dcg.memory(m).name
                    )));
                };
                inputs.push(p);
                if self.data.semantics(x) == Semantics::Replicable {
                    let r = &mut self.reads[m.index()];
                    r.0 += 1;
                    r.1 += self.fetched.remove(&(m, x)) as u64;
                }
            }
            self.add_used(m, ex.reserve.0 as i64);
            let job = ex.jobs[0];
            for &j in &ex.jobs {
                self.jobs.set_state(j, JobState::Running);
            }
            self.sched.execs[e as usize].state = TaskState::Running;
            self.running_dev[d] = Some(e);
            let mut ctx = JobCtx::new(job, ex.kind, &self.dcg.computes()[d], ex.inputs.clone(), inputs);
            ctx.started = now;
            let format = self.kernels[ex.kind.index()][d].clone().expect("planned only where the device has a kernel for the kind");
            let kernel = self.kinds[ex.kind.index()].kernels.get(&format).expect("chosen from the kind's kernels").clone();
            self.clock.start_exec(DevId(d as u32), Work { exec: e, ctx, format, kernel }, &ex.sizes);
        }
        for c in 0..self.dcg.channels().len() {
            if self.running_chan[c].is_some() {
                continue;
            }
            // A channel carries its planned transfers in order, except that one whose inputs
            // are late (an earlier hop still under way, a block not yet written) does not hold
            // up those behind it that are ready: it is passed, within a short look-ahead,
            // when they fit beside the room every earlier claim keeps.
            let Some(x) = self.sched.channels[c]
                .pending()
                .iter()
                .take(CHANNEL_LOOKAHEAD)
                .filter_map(|e| if let Task::Transfer(x) = e.1 { Some(x) } else { None })
                .filter(|&x| self.sched.transfers[x as usize].state == TaskState::Planned)
                .find(|&x| self.transfer_can_start(x, now))
            else {
                continue;
            };
            let t = &self.sched.transfers[x as usize];
            let ch = self.dcg.channel(t.chan);
            let claim = (t.at.start, Task::Transfer(x));
            self.claims[ch.to.index()].remove(&claim);
            let Some(payload) = self.stores[ch.from.index()].get(t.data) else {
                return Err(RunError::Internal(format!("T-job {x} on {} started without {:?} at its source", ch.name, t.data)));
            };
            let (to, size, data) = (ch.to, t.size, t.data);
            self.add_used(to, size.0 as i64);
            self.sched.transfers[x as usize].state = TaskState::Running;
            self.running_chan[c] = Some(x);
            self.clock.start_transfer(crate::dcg::ChanId(c as u32), TransferWork { transfer: x, data, size, payload });
        }
        Ok(())
    }

    /// Device `d` ran dry while a device of its class in its memory has planned work it has
    /// not started: `d` takes the last of it that it has a kernel for, whose inputs are there
    /// already. Plans are only as good as the model; where it underestimated one device's
    /// work, the twin that ran dry would otherwise idle until the next round while the
    /// other's backlog runs late.
    fn steal_for(&mut self, d: usize, now: Seconds) {
        let dev = &self.dcg.computes()[d];
        let (m, class) = (dev.memory, dev.class);
        // Its new interval could end later than planned: nothing planned may wait on it.
        let waited_on = |e: u32| {
            let waits = |t: &(Interval, Task)| match t.1 {
                Task::Exec(x) => self.sched.execs[x as usize].deps.contains(&Task::Exec(e)),
                Task::Transfer(x) => self.sched.transfers[x as usize].deps.contains(&Task::Exec(e)),
            };
            self.sched.devices.iter().chain(&self.sched.channels).any(|tl| tl.pending().iter().any(waits))
        };
        let best = {
            let kernels_ok = self.kernels_ok();
            let mut best: Option<(Seconds, usize, u32)> = None;
            for (o, other) in self.dcg.computes().iter().enumerate() {
                if o == d || other.memory != m || other.class != class {
                    continue;
                }
                let pending = self.sched.devices[o].pending();
                // Its next task it starts itself, unless it is busy with another.
                let skip = usize::from(self.running_dev[o].is_none());
                let last = pending.iter().skip(skip).rev().find_map(|&(at, t)| {
                    let Task::Exec(e) = t else { return None };
                    let ex = &self.sched.execs[e as usize];
                    let movable = ex.state == TaskState::Planned
                        && !ex.predicted
                        && self.deps_done(&ex.deps)
                        && self.not_before.get(&t).is_none_or(|&w| w <= now)
                        && kernels_ok(ex.kind, DevId(d as u32))
                        && !waited_on(e);
                    movable.then_some((at.end, e))
                });
                if let Some((end, e)) = last
                    && best.is_none_or(|b| end > b.0)
                {
                    best = Some((end, o, e));
                }
            }
            best
        };
        let Some((_, o, e)) = best else { return };
        let ex = &mut self.sched.execs[e as usize];
        let old = ex.at;
        ex.at = Interval::new(now, now + old.len());
        ex.planned_at = now;
        ex.device = DevId(d as u32);
        let (at, reserve) = (ex.at, ex.reserve);
        self.sched.devices[o].remove(Task::Exec(e));
        self.sched.devices[d].push(at, Task::Exec(e));
        if reserve > Bytes::ZERO && self.claims[m.index()].remove(&(old.start, Task::Exec(e))) {
            self.claims[m.index()].insert((at.start, Task::Exec(e)));
        }
        self.stolen += 1;
    }

    /// Device `d`'s work ended early at `now`: its planned E-jobs move as early as the device
    /// and their dependencies (as known now) allow, so that rounds see when it is really
    /// free. Nothing moves later: what depends on a moved job still finds it done in time.
    fn bring_forward(&mut self, d: usize, now: Seconds) {
        let m = self.dcg.computes()[d].memory;
        let mut free = now;
        for i in 0..self.sched.devices[d].pending().len() {
            let (at, t) = self.sched.devices[d].pending()[i];
            let Task::Exec(e) = t else { unreachable!("device timelines hold E-jobs") };
            let ex = &self.sched.execs[e as usize];
            if ex.state != TaskState::Planned {
                free = at.end;
                continue;
            }
            let deps = ex.deps.iter().map(|&dep| self.sched.dep_end(dep, now));
            let hold = self.not_before.get(&t).copied().unwrap_or(Seconds::ZERO);
            let start = deps.fold(free.max(hold), Seconds::max);
            if start.0 >= at.start.0 - 1e-9 {
                free = at.end;
                continue;
            }
            let moved = Interval::new(start, start + at.len());
            let ex = &mut self.sched.execs[e as usize];
            ex.at = moved;
            ex.planned_at = now;
            let reserve = ex.reserve;
            self.sched.devices[d].move_earlier(i, moved);
            if reserve > Bytes::ZERO && self.claims[m.index()].remove(&(at.start, t)) {
                self.claims[m.index()].insert((moved.start, t));
            }
            free = moved.end;
        }
    }

    fn deps_done(&self, deps: &[Task]) -> bool {
        deps.iter().all(|&t| self.sched.task_state(t) == TaskState::Done)
    }

    fn exec_done(&mut self, e: u32, mut ctx: JobCtx, result: Result<(), String>, started: Seconds, ended: Seconds) -> Result<(), RunError> {
        let ex = self.sched.execs[e as usize].clone();
        let d = ex.device;
        let dev = self.dcg.compute(d);
        let m = dev.memory;
        if let Err(message) = result {
            return Err(RunError::Kernel { job: ex.jobs[0], kind: self.kinds[ex.kind.index()].name.clone(), device: dev.name.clone(), message });
        }
        self.running_dev[d.index()] = None;
        // Its state changed: it may call for a round again.
        self.declined[d.index()] = false;
        self.sched.execs[e as usize].state = TaskState::Done;
        self.sched.execs[e as usize].actual = Some(Interval::new(started, ended));
        self.sched.devices[d.index()].finish_next(Task::Exec(e), ended);
        if ended < ex.at.end {
            self.bring_forward(d.index(), ended);
        }
        let dur = ended - started;
        let setup = self.model.exec_params(dev.class, ex.kind).setup;
        self.devs[d.index()].busy_s += dur.0;
        self.devs[d.index()].setup_s += setup.0.min(dur.0);
        self.devs[d.index()].jobs += 1;
        let format = self.kernels[ex.kind.index()][d.index()].as_ref().map_or("none", |f| f.name());
        *self.devs[d.index()].jobs_by_kind.entry(format!("{} ({format})", self.kinds[ex.kind.index()].name)).or_default() += 1;
        let block = self.data.block_of(&ex.inputs);
        self.model.observe_exec_on(d, dev.class, ex.kind, block, &ex.sizes, dur);

        // What the job creates comes out of its reservation first; the rest is released.
        let mut budget = ex.reserve;
        self.add_used(m, -(ex.reserve.0 as i64));
        for &x in &ex.inputs {
            if self.sched.residency[m.index()].unpin(x) {
                self.drop_payload(m, x);
            }
        }
        for (i, payload) in std::mem::take(&mut ctx.replaced) {
            let x = ex.inputs[i];
            if !self.data.semantics(x).is_movable() {
                return Err(RunError::Internal(format!(
                    "job kind `{}` replaced input {x:?}, which is not movable",
                    self.kinds[ex.kind.index()].name
                )));
            }
            let size = self.data.size(x);
            self.stores[m.index()].put(x, payload, size).map_err(|e| RunError::Backend { message: e.to_string() })?;
        }
        for &i in &ctx.consumed {
            let x = ex.inputs[i];
            if self.data.semantics(x) == Semantics::Replicable {
                return Err(RunError::Internal(format!("job kind `{}` consumed replicable input {x:?}", self.kinds[ex.kind.index()].name)));
            }
            self.sched.take_copy(m, x);
            self.drop_payload(m, x);
            self.data.retire(x);
        }

        // Created blocks: merge into a queued job's block where one waits here, else place.
        let created = std::mem::take(&mut ctx.created);
        let spawned = std::mem::take(&mut ctx.spawned);
        let mut ids: Vec<Option<DataId>> = vec![None; created.len()];
        let mut absorbed: Vec<bool> = vec![false; spawned.len()];
        let mut payloads: Vec<Option<Payload>> = created.iter().map(|c| Some(c.1.clone())).collect();
        if created.iter().map(|c| c.0.size.0).sum::<u64>() > budget.0 {
            self.beyond_estimate += 1;
        }
        for (si, req) in spawned.iter().enumerate() {
            if let Some(target) = self.try_merge(req, &created, &mut payloads, m, d, &mut budget) {
                absorbed[si] = true;
                tracing::trace!(?target, "merged into queued job");
            }
        }
        for (ci, (info, _)) in created.iter().enumerate() {
            let Some(p) = payloads[ci].take() else { continue };
            let id = self.data.add(info.clone());
            if info.size <= budget {
                budget -= info.size;
                self.sched.place_reserved(m, id, info.size, ended);
            } else {
                self.sched.place_initial(m, id, info.size, false, ended).map_err(|over| RunError::Capacity {
                    memory: self.dcg.memory(m).name.clone(),
                    over,
                    what: format!(
                        "job kind `{}` created {} beyond its output estimate, and more than fits",
                        self.kinds[ex.kind.index()].name,
                        info.size
                    ),
                })?;
            }
            self.drain_evictions();
            self.stores[m.index()].put(id, p, info.size).map_err(|e| RunError::Backend { message: e.to_string() })?;
            self.add_used(m, info.size.0 as i64);
            let present = self.sched.present[m.index()];
            if present > self.dcg.memory(m).capacity.0 {
                return Err(RunError::Capacity {
                    memory: self.dcg.memory(m).name.clone(),
                    over: Bytes(present - self.dcg.memory(m).capacity.0),
                    what: "blocks created by jobs".into(),
                });
            }
            ids[ci] = Some(id);
        }
        self.sched.residency[m.index()].unreserve(budget);
        let parent = ex.jobs[0];
        // What each spawn asked for, merged or not: the shapes predictions are checked against.
        let mut shapes: Vec<Spawned> = Vec::new();
        for (si, req) in spawned.into_iter().enumerate() {
            let existing = req.inputs.iter().filter_map(|r| if let DataRef::Existing(x) = *r { Some(x) } else { None }).collect();
            let sizes = req
                .inputs
                .iter()
                .map(|r| match *r {
                    DataRef::Existing(x) => self.data.size(x),
                    DataRef::Created(i) => created.get(i).map_or(Bytes::ZERO, |c| c.0.size),
                })
                .collect();
            shapes.push(Spawned { kind: req.kind, existing, sizes });
            if absorbed[si] {
                self.merged += 1;
                continue;
            }
            let inputs = req
                .inputs
                .iter()
                .map(|r| match *r {
                    DataRef::Existing(x) => Ok(x),
                    DataRef::Created(i) => ids
                        .get(i)
                        .copied()
                        .flatten()
                        .ok_or_else(|| RunError::Internal(format!("spawn refers to created block {i}, which was not created"))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            let spec = JobSpec { kind: req.kind, inputs, after: req.after, output_estimate: req.output_estimate, size_hint: None };
            let id = self.jobs.submit(spec, Some(parent), false, ended);
            self.index_for_merge(id);
        }
        for &j in &ex.jobs {
            self.jobs.set_state(j, JobState::Done);
        }
        self.check_predictions(parent, &shapes);
        self.scheduler.on_finish(&Finished { device: d, jobs: &ex.jobs, started, ended });
        self.dirty = true;
        Ok(())
    }

    fn transfer_done(&mut self, x: u32, payload: Result<Payload, String>, io_bytes: u64, started: Seconds, ended: Seconds) -> Result<(), RunError> {
        let t = self.sched.transfers[x as usize].clone();
        let ch = self.dcg.channel(t.chan);
        let payload = payload.map_err(|m| RunError::Backend { message: format!("{}: {m}", ch.name) })?;
        self.running_chan[t.chan.index()] = None;
        self.sched.transfers[x as usize].state = TaskState::Done;
        self.sched.transfers[x as usize].actual = Some(Interval::new(started, ended));
        self.sched.channels[t.chan.index()].finish(Task::Transfer(x), ended);
        for l in &ch.links {
            self.sched.links[l.index()].finish(Task::Transfer(x), ended);
            self.link_bytes[l.index()] += t.size.0;
        }
        self.model.observe_transfer(t.chan, t.size, ended - started);
        let cs = &mut self.chans[t.chan.index()];
        cs.transfers += 1;
        cs.bytes += t.size.0;
        cs.io_bytes += io_bytes;
        cs.busy_s += (ended - started).0;
        if self.data.semantics(t.data) == Semantics::Replicable {
            self.fetched.insert((ch.to, t.data));
        }
        self.stores[ch.to.index()].put(t.data, payload, t.size).map_err(|e| RunError::Backend { message: e.to_string() })?;
        if let Some(c) = self.sched.residency[ch.to.index()].get_mut(t.data) {
            c.ready = c.ready.min(ended);
        }
        // The copy's arrival pin (see `Schedule::commit_route`).
        if self.sched.residency[ch.to.index()].unpin(t.data) {
            self.drop_payload(ch.to, t.data);
        }
        let released = self.sched.residency[ch.from.index()].unpin(t.data);
        if t.moves || released {
            self.drop_payload(ch.from, t.data);
        }
        self.release_hold(Task::Transfer(x));
        self.dirty = true;
        Ok(())
    }
}
