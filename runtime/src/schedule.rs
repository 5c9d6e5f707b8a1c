//! The schedule: E-jobs on compute-device timelines, T-jobs on channel (and link)
//! timelines, with their dependencies, and residency over time per memory device.
//!
//! Who changes it: schedulers add tasks through their planning context (`sched::PlanCtx`); the
//! executor marks tasks running and finished and cancels mispredicted ones. Nothing else.

use crate::data::{DataId, DataTable, Semantics};
use crate::dcg::{ChanId, Dcg, DevId, MemId};
use crate::job::{JobId, KindId};
use crate::residency::{Copy, Residency};
use crate::route::{ChannelState, Route};
use crate::timeline::{Interval, Task, Timeline};
use crate::timing::TimingModel;
use crate::units::{Bytes, Seconds};
use rustc_hash::FxHashMap as HashMap;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskState {
    Planned,
    Running,
    Done,
    Cancelled,
}

/// An E-job on a device's timeline. `jobs` are the queued jobs it runs: one, or several
/// whose mergeable inputs were coalesced into one batch.
#[derive(Clone, Debug)]
pub struct PlannedExec {
    pub device: DevId,
    pub kind: KindId,
    pub jobs: Vec<JobId>,
    pub inputs: Vec<DataId>,
    /// Input sizes as the timing model saw them (merged inputs summed).
    pub sizes: Vec<Bytes>,
    pub at: Interval,
    pub deps: Vec<Task>,
    pub reserve: Bytes,
    pub predicted: bool,
    pub planned_at: Seconds,
    pub state: TaskState,
    pub actual: Option<Interval>,
}

/// A T-job: one block over one channel.
#[derive(Clone, Debug)]
pub struct PlannedTransfer {
    pub data: DataId,
    pub chan: ChanId,
    pub size: Bytes,
    pub at: Interval,
    pub deps: Vec<Task>,
    /// Whether the block leaves the source (movable and mergeable data).
    pub moves: bool,
    pub planned_at: Seconds,
    pub state: TaskState,
    pub actual: Option<Interval>,
}

#[derive(Debug, Clone)]
pub struct Schedule {
    pub devices: Vec<Timeline>,
    pub channels: Vec<Timeline>,
    pub links: Vec<Timeline>,
    pub execs: Vec<PlannedExec>,
    pub transfers: Vec<PlannedTransfer>,
    pub residency: Vec<Residency>,
    /// The task that brings (or brought) a block into a memory; absent for blocks that were
    /// there from the start or were created there by a finished job.
    arrivals: HashMap<(DataId, MemId), Task>,
    /// Where each block has a live copy (the memories whose residency holds it).
    locs: HashMap<DataId, Vec<MemId>>,
    /// The last E-job planned on a movable block: the next one (or a transfer of the block)
    /// waits for it. A movable block has one owner at a time.
    owners: HashMap<DataId, u32>,
    /// Every way a block got into a memory: at a time outside any task, or by a task.
    deliveries: HashMap<(DataId, MemId), Vec<Delivery>>,
    /// Evictions the executor has to carry out: (memory, block).
    pub evictions: Vec<(MemId, DataId)>,
    /// Predicted E-jobs the planner took off device timelines this round
    /// ([`Schedule::withdraw_trailing_predictions`]), for the executor to finish.
    pub withdrawn: Vec<u32>,
    /// Bytes really held per memory now (payloads present, transfers arriving, running
    /// E-jobs' output reservations), kept by whoever executes the schedule.
    pub present: Vec<u64>,
    /// The most `present` ever was.
    pub peak: Vec<u64>,
    /// Blocks that queued (not yet planned) jobs read, with the bytes of the other inputs
    /// waiting on each (the work a copy would serve), set before each planning round:
    /// eviction takes the least demanded copies first.
    pub demand: rustc_hash::FxHashMap<DataId, u64>,
    /// Room source jobs leave free beyond live data: two of the largest replicable blocks
    /// (see [`JobKind::source`](crate::job::JobKind::source)).
    pub headroom: Bytes,
}

/// A violated schedule invariant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("{timeline}: {a:?} and {b:?} overlap")]
    Overlap { timeline: String, a: Task, b: Task },
    #[error("{task:?} starts at {start:?}, before its dependency {dep:?} ends at {end:?}")]
    Dependency { task: Task, dep: Task, start: Seconds, end: Seconds },
    #[error("E-job {exec} on {device} starts before input {data:?} is in {memory}")]
    InputNotResident { exec: u32, device: String, data: DataId, memory: String },
    #[error("{memory} holds {used:?} at {at:?}, over its capacity {capacity:?}")]
    OverCapacity { memory: String, used: Bytes, capacity: Bytes, at: Seconds },
    #[error("job {job:?} placed on {device}, whose backend `{backend}` has no kernel for it")]
    NoKernel { job: JobId, device: String, backend: String },
}

const EPS: f64 = 1e-9;

#[derive(Clone, Copy, Debug)]
enum Delivery {
    At(Seconds),
    By(Task),
}

impl Schedule {
    pub fn new(dcg: &Dcg) -> Schedule {
        Schedule {
            devices: vec![Timeline::default(); dcg.computes().len()],
            channels: vec![Timeline::default(); dcg.channels().len()],
            links: vec![Timeline::default(); dcg.links().len()],
            execs: Vec::new(),
            transfers: Vec::new(),
            residency: dcg.memories().iter().map(|m| Residency::new(m.capacity)).collect(),
            arrivals: HashMap::default(),
            locs: HashMap::default(),
            owners: HashMap::default(),
            deliveries: HashMap::default(),
            evictions: Vec::new(),
            withdrawn: Vec::new(),
            present: vec![0; dcg.memories().len()],
            peak: vec![0; dcg.memories().len()],
            demand: Default::default(),
            headroom: Bytes::ZERO,
        }
    }

    /// Places a block that exists at the start, or that a finished job created, in `m`,
    /// at once: only copies no planned task reads make room for it. Home copies are never
    /// evicted. Fails with the shortfall if it does not fit.
    pub fn place_initial(&mut self, m: MemId, d: DataId, size: Bytes, evictable: bool, now: Seconds) -> Result<(), Bytes> {
        if self.residency[m.index()].contains(d) {
            return Ok(());
        }
        self.make_room(m, size, Some(d), true).ok_or_else(|| {
            let r = &self.residency[m.index()];
            (r.used() + size).saturating_sub(r.capacity)
        })?;
        self.put_copy(m, d, Copy { size, ready: now, pins: 0, release: now, evictable });
        self.deliveries.entry((d, m)).or_default().push(Delivery::At(now));
        Ok(())
    }

    /// Makes room for `size` bytes in `m` (keeping `keep`): evicts victims, records when
    /// their bytes leave, and queues their payloads for the executor to drop. Returns when
    /// the room is there.
    fn make_room(&mut self, m: MemId, size: Bytes, keep: Option<DataId>, now_only: bool) -> Option<Seconds> {
        let (t, victims) = self.residency[m.index()].plan_room(size, keep, now_only, &self.demand)?;
        for v in victims {
            let c = self.take_copy(m, v).expect("victim is resident");
            if c.pins == 0 {
                self.evictions.push((m, v));
            }
        }
        Some(t)
    }

    pub fn device_free(&self, d: DevId, now: Seconds) -> Seconds {
        self.devices[d.index()].end().max(now)
    }

    /// When device `d` is free for real work: predicted E-jobs planned after all its real
    /// work give way to it ([`Schedule::withdraw_trailing_predictions`]).
    pub fn device_free_for_real(&self, d: DevId, now: Seconds) -> Seconds {
        let tl = &self.devices[d.index()];
        let pending = tl.pending();
        let real = pending.iter().rposition(
            |&(_, t)| !matches!(t, Task::Exec(e) if self.execs[e as usize].predicted && self.execs[e as usize].state == TaskState::Planned),
        );
        match real {
            Some(i) if i + 1 == pending.len() => tl.end().max(now),
            Some(i) => pending[i].0.end.max(now),
            None if pending.is_empty() => tl.end().max(now),
            // Only predictions are pending: free once the last finished work ended.
            None => tl.done_end().max(now),
        }
    }

    /// The unfinished E-job that owns movable block `d`, and when it is planned to end.
    pub fn owner(&self, d: DataId) -> Option<(Task, Seconds)> {
        let &e = self.owners.get(&d)?;
        let ex = &self.execs[e as usize];
        matches!(ex.state, TaskState::Planned | TaskState::Running).then_some((Task::Exec(e), ex.at.end))
    }

    /// Makes exec `e` the owner of movable block `d`.
    pub fn set_owner(&mut self, d: DataId, e: u32) {
        self.owners.insert(d, e);
    }

    fn owned_ready(&self, d: DataId, ready: Seconds) -> Seconds {
        self.owner(d).map_or(ready, |(_, end)| ready.max(end))
    }

    /// Copies of `d` that can serve as sources, with their ready times (for a movable
    /// block, not before its owner is done with it).
    pub fn sources(&self, d: DataId) -> Vec<(MemId, Seconds)> {
        let mut v: Vec<(MemId, Seconds)> = self
            .locs
            .get(&d)
            .map(|l| l.iter().filter_map(|&m| self.residency[m.index()].get(d).map(|c| (m, self.owned_ready(d, c.ready)))).collect())
            .unwrap_or_default();
        v.sort_by_key(|s| s.0);
        v
    }

    /// Calls `f` with each memory holding a copy of `d` and when that copy is ready.
    pub fn for_each_source(&self, d: DataId, mut f: impl FnMut(MemId, Seconds)) {
        for &m in self.locs.get(&d).map_or(&[][..], |v| v.as_slice()) {
            if let Some(c) = self.residency[m.index()].get(d) {
                f(m, self.owned_ready(d, c.ready));
            }
        }
    }

    /// Feeds where `d`'s copies are, and from when, to a hasher (in memory order).
    pub fn hash_sources(&self, d: DataId, h: &mut impl std::hash::Hasher) {
        use std::hash::Hash;
        let mut ms: [u32; 32] = [u32::MAX; 32];
        let l = self.locs.get(&d).map_or(&[][..], |v| v.as_slice());
        let n = l.len().min(32);
        for (i, m) in l.iter().take(n).enumerate() {
            ms[i] = m.0;
        }
        ms[..n].sort_unstable();
        for &m in &ms[..n] {
            m.hash(h);
            self.residency[m as usize].get(d).map_or(0, |c| self.owned_ready(d, c.ready).0.to_bits()).hash(h);
        }
        if l.len() > 32 {
            for m in &l[32..] {
                m.0.hash(h);
            }
        }
    }

    /// When `d` is (or will be) readable in `m` without a new transfer.
    pub fn ready_in(&self, d: DataId, m: MemId) -> Option<Seconds> {
        self.residency[m.index()].get(d).map(|c| self.owned_ready(d, c.ready))
    }

    /// The unfinished T-job a reader of `d` in `m` must wait for, if any.
    pub fn arrival_task(&self, d: DataId, m: MemId) -> Option<Task> {
        self.arrivals.get(&(d, m)).copied().filter(|t| self.task_state(*t) != TaskState::Done)
    }

    /// Adds (or replaces) the copy of `d` in `m`.
    fn put_copy(&mut self, m: MemId, d: DataId, c: Copy) {
        self.residency[m.index()].insert(d, c);
        let l = self.locs.entry(d).or_default();
        if !l.contains(&m) {
            l.push(m);
        }
    }

    /// Removes the copy of `d` in `m` from the plan (it may stay doomed until its readers
    /// are done). Returns it.
    pub fn take_copy(&mut self, m: MemId, d: DataId) -> Option<Copy> {
        let c = self.residency[m.index()].remove(d)?;
        if let Some(l) = self.locs.get_mut(&d) {
            l.retain(|&x| x != m);
            if l.is_empty() {
                self.locs.remove(&d);
            }
        }
        Some(c)
    }

    /// Makes room in `m` for an E-job's output reservation; returns from when it is there.
    pub fn reserve_room(&mut self, m: MemId, size: Bytes) -> Option<Seconds> {
        self.make_room(m, size, None, false)
    }

    pub fn task_state(&self, t: Task) -> TaskState {
        match t {
            Task::Exec(i) => self.execs[i as usize].state,
            Task::Transfer(i) => self.transfers[i as usize].state,
        }
    }

    /// A view for routing at time `now` with the planning model.
    pub fn view<'a>(&'a self, dcg: &'a Dcg, model: &'a TimingModel, now: Seconds, keep: Option<DataId>) -> PlanView<'a> {
        PlanView { sched: self, dcg, model, now, keep }
    }

    /// Commits a route for block `d` as chained T-jobs. Returns the task the reader waits
    /// for (the last hop, or the arrival task already there), and the arrival time.
    pub fn commit_route(&mut self, dcg: &Dcg, data: &DataTable, d: DataId, route: &Route, now: Seconds) -> (Option<Task>, Seconds) {
        let size = data.size(d);
        let moves = data.semantics(d) != Semantics::Replicable;
        let mut prev: Option<Task> = self.arrival_task(d, route.source);
        if route.hops.is_empty() {
            return (prev, route.arrival);
        }
        let owner = self.owner(d).map(|o| o.0);
        for (i, hop) in route.hops.iter().enumerate() {
            let ch = dcg.channel(hop.chan);
            let (from, to) = (ch.from, ch.to);
            let task = Task::Transfer(self.transfers.len() as u32);
            let room_at = self.make_room(to, size, Some(d), false).expect("the router only enters memories with room");
            debug_assert!(
                room_at.0 <= hop.start.0 + EPS,
                "hop {i} of {route:?} into {} starts at {:?}, before its room is free at {room_at:?}",
                dcg.memory(to).name,
                hop.start
            );
            let at = Interval::new(hop.start, hop.end);
            self.channels[hop.chan.index()].push(at, task);
            for l in &ch.links {
                self.links[l.index()].push(at, task);
            }
            let mut deps: Vec<Task> = prev.into_iter().collect();
            if i == 0 {
                deps.extend(owner);
            }
            self.transfers.push(PlannedTransfer {
                data: d,
                chan: hop.chan,
                size,
                at,
                deps,
                moves,
                planned_at: now,
                state: TaskState::Planned,
                actual: None,
            });
            if self.residency[from.index()].contains(d) {
                self.residency[from.index()].pin(d, hop.end);
                if moves {
                    self.take_copy(from, d);
                    self.arrivals.remove(&(d, from));
                }
            }
            // Pinned by its own arrival: a copy still on its way is no victim.
            self.put_copy(to, d, Copy { size, ready: hop.end, pins: 1, release: hop.end, evictable: !moves });
            self.arrivals.insert((d, to), task);
            self.deliveries.entry((d, to)).or_default().push(Delivery::By(task));
            prev = Some(task);
        }
        (prev, route.arrival)
    }

    /// Commits an E-job. `deps` must include the tasks that bring its inputs; its inputs
    /// must be planned in the device's memory by then.
    #[allow(clippy::too_many_arguments)]
    /// Takes the predicted E-jobs planned last on device `d`, after all its real work, off
    /// its timeline, so that real work placed now starts where the real work ends: a
    /// placeholder never runs, and real work planned behind it would wait for nothing. Their
    /// inputs are unpinned (copies doomed and free to leave go to `evictions`) and their
    /// reservations returned; the executor finishes the job (`withdrawn`).
    pub fn withdraw_trailing_predictions(&mut self, dcg: &Dcg, d: DevId) {
        let m = dcg.compute(d).memory;
        while let Some(&(_, Task::Exec(e))) = self.devices[d.index()].pending().last() {
            let ex = &self.execs[e as usize];
            if !ex.predicted || ex.state != TaskState::Planned {
                break;
            }
            self.devices[d.index()].remove(Task::Exec(e));
            let ex = &mut self.execs[e as usize];
            ex.state = TaskState::Cancelled;
            let (inputs, reserve) = (ex.inputs.clone(), ex.reserve);
            for x in inputs {
                if self.residency[m.index()].unpin(x) {
                    self.evictions.push((m, x));
                }
            }
            if reserve > Bytes::ZERO {
                self.residency[m.index()].unreserve(reserve);
            }
            self.withdrawn.push(e);
        }
    }

    pub fn commit_exec(&mut self, dcg: &Dcg, e: PlannedExec) -> u32 {
        let id = self.execs.len() as u32;
        let m = dcg.compute(e.device).memory;
        for &d in &e.inputs {
            self.residency[m.index()].pin(d, e.at.end);
        }
        if e.reserve > Bytes::ZERO {
            self.residency[m.index()].reserve(e.reserve);
        }
        self.devices[e.device.index()].push(e.at, Task::Exec(id));
        self.execs.push(e);
        id
    }

    /// Effective end of a dependency as seen by a task planned at `planned_at`.
    pub(crate) fn dep_end(&self, dep: Task, planned_at: Seconds) -> Seconds {
        let (at, actual) = match dep {
            Task::Exec(i) => (self.execs[i as usize].at, self.execs[i as usize].actual),
            Task::Transfer(i) => (self.transfers[i as usize].at, self.transfers[i as usize].actual),
        };
        match actual {
            Some(a) if a.end.0 <= planned_at.0 + EPS => a.end,
            _ => at.end,
        }
    }

    fn task_info(&self, t: Task) -> (Interval, Seconds, TaskState, &[Task]) {
        match t {
            Task::Exec(i) => {
                let e = &self.execs[i as usize];
                (e.at, e.planned_at, e.state, &e.deps)
            }
            Task::Transfer(i) => {
                let x = &self.transfers[i as usize];
                (x.at, x.planned_at, x.state, &x.deps)
            }
        }
    }

    /// Checks every invariant of the plan: timelines without overlaps, dependencies
    /// respected, inputs resident before E-jobs start, no memory over capacity, no job on a
    /// device without a kernel. Cancelled tasks are ignored.
    pub fn validate(&self, dcg: &Dcg, kernels: &dyn Fn(KindId, DevId) -> bool) -> Result<(), Violation> {
        // Links are shared: transfers on one may overlap in fact (they share its bandwidth), so
        // only their plan must not.
        let check_tl = |name: &str, tl: &Timeline, exclusive: bool| -> Result<(), Violation> {
            let live: Vec<&(Interval, Task)> = tl.entries().iter().filter(|e| self.task_state(e.1) != TaskState::Cancelled).collect();
            for w in live.windows(2) {
                let (_, planned_at, _, _) = self.task_info(w[1].1);
                let prev_end = self.dep_end(w[0].1, planned_at);
                if prev_end.0 > w[1].0.start.0 + EPS {
                    return Err(Violation::Overlap { timeline: name.to_owned(), a: w[0].1, b: w[1].1 });
                }
            }
            if !exclusive {
                return Ok(());
            }
            // What happened must not overlap either.
            let mut actual: Vec<(Interval, Task)> = live
                .iter()
                .filter_map(|e| match e.1 {
                    Task::Exec(i) => self.execs[i as usize].actual.map(|a| (a, e.1)),
                    Task::Transfer(i) => self.transfers[i as usize].actual.map(|a| (a, e.1)),
                })
                .collect();
            actual.sort_by_key(|a| a.0.start);
            for w in actual.windows(2) {
                if w[0].0.end.0 > w[1].0.start.0 + EPS {
                    return Err(Violation::Overlap { timeline: format!("{name} (actual)"), a: w[0].1, b: w[1].1 });
                }
            }
            Ok(())
        };
        for (i, tl) in self.devices.iter().enumerate() {
            check_tl(&dcg.computes()[i].name, tl, true)?;
        }
        for (i, tl) in self.channels.iter().enumerate() {
            check_tl(&dcg.channels()[i].name, tl, true)?;
        }
        for (i, tl) in self.links.iter().enumerate() {
            check_tl(&dcg.links()[i].name, tl, false)?;
        }
        let all_tasks = (0..self.execs.len() as u32).map(Task::Exec).chain((0..self.transfers.len() as u32).map(Task::Transfer));
        for t in all_tasks {
            let (at, planned_at, state, deps) = self.task_info(t);
            if state == TaskState::Cancelled {
                continue;
            }
            for &dep in deps {
                if self.task_state(dep) == TaskState::Cancelled {
                    return Err(Violation::Dependency { task: t, dep, start: at.start, end: Seconds::INFINITY });
                }
                let end = self.dep_end(dep, planned_at);
                if end.0 > at.start.0 + EPS {
                    return Err(Violation::Dependency { task: t, dep, start: at.start, end });
                }
            }
        }
        for (i, e) in self.execs.iter().enumerate() {
            if e.state == TaskState::Cancelled {
                continue;
            }
            let dev = dcg.compute(e.device);
            if !kernels(e.kind, e.device) {
                return Err(Violation::NoKernel { job: e.jobs[0], device: dev.name.clone(), backend: dev.backend.clone() });
            }
            for &d in &e.inputs {
                // Resident: brought in or produced there by a task that ends before the
                // exec starts, or placed there (at the start or by a finished job) before.
                let resident = self.deliveries.get(&(d, dev.memory)).is_some_and(|ds| {
                    ds.iter().any(|del| match *del {
                        Delivery::At(t) => t.0 <= e.at.start.0 + EPS,
                        Delivery::By(t) => self.task_state(t) != TaskState::Cancelled && self.dep_end(t, e.planned_at).0 <= e.at.start.0 + EPS,
                    })
                });
                if !resident {
                    return Err(Violation::InputNotResident {
                        exec: i as u32,
                        device: dev.name.clone(),
                        data: d,
                        memory: dcg.memory(dev.memory).name.clone(),
                    });
                }
            }
        }
        self.check_capacity(dcg)
    }

    /// From what each memory holds now, the plan's remaining arrivals and departures never
    /// take it over its capacity. Departures: doomed copies at their release, moved blocks
    /// when their T-job ends. Output reservations count from their E-job's start until it
    /// has finished (what the job creates takes their place).
    fn check_capacity(&self, dcg: &Dcg) -> Result<(), Violation> {
        let n = dcg.memories().len();
        let mut events: Vec<Vec<(Seconds, i64)>> = vec![Vec::new(); n];
        for x in &self.transfers {
            let ch = dcg.channel(x.chan);
            if x.state == TaskState::Planned {
                events[ch.to.index()].push((x.at.start, x.size.0 as i64));
            }
            if x.moves && matches!(x.state, TaskState::Planned | TaskState::Running) {
                events[ch.from.index()].push((x.at.end, -(x.size.0 as i64)));
            }
        }
        for e in &self.execs {
            if e.state == TaskState::Planned && e.reserve > Bytes::ZERO {
                events[dcg.compute(e.device).memory.index()].push((e.at.start, e.reserve.0 as i64));
            }
        }
        for (i, r) in self.residency.iter().enumerate() {
            for (t, size) in r.leaving() {
                events[i].push((t, -(size.0 as i64)));
            }
        }
        for (i, mut evs) in events.into_iter().enumerate() {
            // At equal times departures come before arrivals.
            evs.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(&b.1)));
            let cap = dcg.memories()[i].capacity.0 as i64;
            let mut used = self.present[i] as i64;
            if used > cap {
                return Err(Violation::OverCapacity {
                    memory: dcg.memories()[i].name.clone(),
                    used: Bytes(used as u64),
                    capacity: Bytes(cap as u64),
                    at: Seconds::ZERO,
                });
            }
            for (at, delta) in evs {
                used += delta;
                if used > cap {
                    return Err(Violation::OverCapacity {
                        memory: dcg.memories()[i].name.clone(),
                        used: Bytes(used as u64),
                        capacity: Bytes(cap as u64),
                        at,
                    });
                }
            }
        }
        Ok(())
    }

    /// Turns `size` bytes of an E-job's output reservation in `m` into block `d`, created
    /// by that job: the plan already holds the room.
    pub fn place_reserved(&mut self, m: MemId, d: DataId, size: Bytes, now: Seconds) {
        self.residency[m.index()].unreserve(size);
        self.put_copy(m, d, Copy { size, ready: now, pins: 0, release: now, evictable: false });
        self.deliveries.entry((d, m)).or_default().push(Delivery::At(now));
    }

    /// Grows (or shrinks) block `d` in `m` to `size`, as when a queue absorbs another,
    /// taking up to `from_reserve` bytes of growth out of an E-job's output reservation.
    /// Returns false, changing nothing, if the growth does not fit.
    pub fn resize(&mut self, m: MemId, d: DataId, size: Bytes, from_reserve: Bytes) -> bool {
        let Some(old) = self.residency[m.index()].get(d).map(|c| c.size) else { return false };
        if size > old {
            let grow = size - old;
            let covered = if grow <= from_reserve { grow } else { Bytes::ZERO };
            if covered == Bytes::ZERO && self.make_room(m, grow, Some(d), true).is_none() {
                return false;
            }
            self.residency[m.index()].unreserve(covered);
        }
        let r = &mut self.residency[m.index()];
        let mut c = r.get(d).cloned().expect("present");
        c.size = size;
        r.insert(d, c);
        true
    }

    /// Changes what memory `m` really holds by `delta` bytes (the executor's bookkeeping).
    pub fn add_present(&mut self, m: MemId, delta: i64) {
        let p = &mut self.present[m.index()];
        *p = (*p as i64 + delta).max(0) as u64;
        self.peak[m.index()] = self.peak[m.index()].max(*p);
    }
}

/// The schedule as the router sees it at one moment.
#[derive(Debug)]
pub struct PlanView<'a> {
    sched: &'a Schedule,
    dcg: &'a Dcg,
    model: &'a TimingModel,
    now: Seconds,
    keep: Option<DataId>,
}

impl ChannelState for PlanView<'_> {
    fn finish_time(&self, c: ChanId) -> Seconds {
        let mut t = self.sched.channels[c.index()].end().max(self.now);
        for l in &self.dcg.channel(c).links {
            t = t.max(self.sched.links[l.index()].end());
        }
        t
    }
    fn transfer_time(&self, c: ChanId, size: Bytes) -> Seconds {
        self.model.transfer_time(c, size)
    }
    fn space_from(&self, m: MemId, size: Bytes) -> Option<Seconds> {
        let r = &self.sched.residency[m.index()];
        if let Some(k) = self.keep {
            if r.contains(k) {
                return Some(Seconds::ZERO);
            }
            // A copy on its way out still holds the block's place in that memory (one payload
            // per block per memory): the block may come back once the copy is gone.
            if r.is_doomed(k) {
                return None;
            }
        }
        r.space_from(size, self.keep, &self.sched.demand)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dcg::DcgBuilder;

    fn exec(d: DevId, start: f64, end: f64, predicted: bool) -> PlannedExec {
        PlannedExec {
            device: d,
            kind: KindId(0),
            jobs: vec![JobId(0)],
            inputs: vec![],
            sizes: vec![],
            at: Interval::new(Seconds(start), Seconds(end)),
            deps: vec![],
            reserve: Bytes(100),
            predicted,
            planned_at: Seconds::ZERO,
            state: TaskState::Planned,
            actual: None,
        }
    }

    /// Predicted E-jobs after a device's real work give way to real work: the device is free
    /// for it where the real work ends, and withdrawing them frees their time and room.
    #[test]
    fn trailing_predictions_give_way_to_real_work() {
        let mut b = DcgBuilder::default();
        let ram = b.memory("ram", "host", Bytes(1 << 20));
        let d = b.compute("cpu0", "cpu", "core", ram);
        let dcg = b.build();
        let mut s = Schedule::new(&dcg);
        let real = s.commit_exec(&dcg, exec(d, 0.0, 1.0, false));
        let p1 = s.commit_exec(&dcg, exec(d, 1.0, 2.0, true));
        let p2 = s.commit_exec(&dcg, exec(d, 2.0, 3.0, true));
        assert_eq!(s.device_free(d, Seconds::ZERO), Seconds(3.0));
        assert_eq!(s.device_free_for_real(d, Seconds::ZERO), Seconds(1.0));
        let live = s.residency[ram.index()].live();
        s.withdraw_trailing_predictions(&dcg, d);
        assert_eq!(s.withdrawn, vec![p2, p1]);
        assert_eq!(s.device_free(d, Seconds::ZERO), Seconds(1.0));
        assert_eq!(s.residency[ram.index()].live(), live - Bytes(200));
        assert!([p1, p2].iter().all(|&e| s.execs[e as usize].state == TaskState::Cancelled));
        assert_eq!(s.execs[real as usize].state, TaskState::Planned);
        // Only predictions left: free once the finished work ended.
        let mut s = Schedule::new(&dcg);
        s.commit_exec(&dcg, exec(d, 0.5, 1.5, true));
        assert_eq!(s.device_free_for_real(d, Seconds(0.2)), Seconds(0.2));
    }
}
