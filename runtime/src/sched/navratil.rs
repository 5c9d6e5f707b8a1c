//! Navrátil, Childs, Fussell & Lin, "Exploring the spectrum of dynamic scheduling algorithms
//! for scalable distributed-memory ray tracing", IEEE TVCG 20(6), 2014: LoadAnyOnce (the
//! paper's choice for global illumination) and LoadOnce, as the public GraviT code runs
//! them, a bulk-synchronous loop of rounds (`../shared/BASELINES.md`).
//!
//! A process is a compute device with its memory. A round begins when every device has
//! finished what the last round gave it. The coordinator sums the queued rays per domain (a
//! job's replicable input: the scene block it traces) and orders domains by demand, most
//! rays first, ties by block id. LoadAnyOnce rebuilds the assignment from scratch: the i-th
//! process (in device order) gets the i-th domain. LoadOnce keeps a domain still in demand
//! on a process whose memory holds it, and gives the idle processes the most demanded
//! domains held nowhere. Each process then gets every queued job on its domain (its queue
//! moves to it by a direct transfer, as the rays are sent in the paper); domains beyond the
//! processes wait for a later round, as in the paper. No domain goes to two processes in
//! one round. Jobs that read no domain (ray generation, shading, accumulation) run where
//! their inputs are, the most bytes already resident deciding, ties spread in turn; camera
//! rays are thereby spread over processes as evenly as the tiles are.
//!
//! Choices left open, taken the stronger way: a process whose kernels cannot run a domain's
//! jobs is skipped for it (not left idle when another can); jobs without a domain are
//! placed in the same round, not deferred to the next.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::data::{DataId, Semantics};
use crate::dcg::DevId;
use crate::job::JobId;
use crate::route::RoutePolicy;
use crate::units::Bytes;
use std::collections::{BTreeMap, HashSet};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reload {
    /// LoadAnyOnce: reassign from scratch every round.
    Any,
    /// LoadOnce: keep loaded domains where they are.
    Once,
}

#[derive(Debug)]
pub struct Navratil {
    reload: Reload,
    /// The cursor that spreads domain-free jobs over devices in turn.
    next: usize,
}

impl Navratil {
    pub fn new(reload: Reload) -> Navratil {
        Navratil { reload, next: 0 }
    }
}

/// The domain a job traces: its first replicable input.
fn domain(ctx: &PlanCtx<'_>, j: JobId) -> Option<DataId> {
    ctx.jobs.get(j).inputs.iter().copied().find(|&x| ctx.data.semantics(x) == Semantics::Replicable)
}

/// Rays a job brings: the bytes of its inputs that are not the domain.
fn demand(ctx: &PlanCtx<'_>, j: JobId) -> Bytes {
    ctx.jobs.get(j).inputs.iter().filter(|&&x| ctx.data.semantics(x) != Semantics::Replicable).map(|&x| ctx.data.size(x)).sum()
}

fn place(ctx: &mut PlanCtx<'_>, j: JobId, d: DevId) -> Result<(), PlaceError> {
    match ctx.place(j, d, RoutePolicy::Direct) {
        Ok(_) | Err(PlaceError::Unreachable { .. }) => Ok(()),
        Err(e) => Err(e),
    }
}

impl Scheduler for Navratil {
    fn name(&self) -> &str {
        match self.reload {
            Reload::Any => "navratil-loadanyonce",
            Reload::Once => "navratil-loadonce",
        }
    }

    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        // Bulk-synchronous: a round starts only when every process is done.
        if ctx.dcg.dev_ids().any(|d| ctx.device_free(d) > ctx.now) {
            return Ok(());
        }
        let queue = ctx.queue();
        let mut by_domain: BTreeMap<DataId, (Bytes, Vec<JobId>)> = BTreeMap::new();
        let mut free_jobs = Vec::new();
        for &j in &queue {
            match domain(ctx, j) {
                Some(x) => {
                    let e = by_domain.entry(x).or_insert((Bytes::ZERO, Vec::new()));
                    e.0 += demand(ctx, j);
                    e.1.push(j);
                }
                None => free_jobs.push(j),
            }
        }
        let mut order: Vec<DataId> = by_domain.keys().copied().collect();
        order.sort_by(|a, b| by_domain[b].0.cmp(&by_domain[a].0).then(a.cmp(b)));
        let devices: Vec<DevId> = ctx.dcg.dev_ids().collect();
        let runs_all = |ctx: &PlanCtx<'_>, d: DevId, jobs: &[JobId]| jobs.iter().all(|&j| ctx.can_run(ctx.jobs.get(j).kind, d) && ctx.fits(j, d));
        let mut assignment: Vec<(DevId, DataId)> = Vec::new();
        let mut taken: HashSet<DataId> = HashSet::new();
        let mut busy: HashSet<DevId> = HashSet::new();
        if self.reload == Reload::Once {
            for &d in &devices {
                let m = ctx.dcg.compute(d).memory;
                let kept =
                    order.iter().copied().find(|x| !taken.contains(x) && ctx.sched.ready_in(*x, m).is_some() && runs_all(ctx, d, &by_domain[x].1));
                if let Some(x) = kept {
                    taken.insert(x);
                    busy.insert(d);
                    assignment.push((d, x));
                }
            }
        }
        let mut rest: Vec<DataId> = order.iter().copied().filter(|x| !taken.contains(x)).collect();
        for &d in devices.iter().filter(|d| !busy.contains(d)) {
            // The most demanded remaining domain this process can trace.
            if let Some(pos) = rest.iter().position(|x| runs_all(ctx, d, &by_domain[x].1)) {
                assignment.push((d, rest.remove(pos)));
            }
        }
        if assignment.is_empty() && free_jobs.is_empty() {
            if let Some(&j) = queue.first() {
                let name = ctx.kinds[ctx.jobs.get(j).kind.index()].name.clone();
                return Err(PlaceError::Unplaceable { job: j, kind: name, why: "no process can trace its domain's jobs".into() });
            }
            return Ok(());
        }
        for (d, x) in assignment {
            for j in by_domain[&x].1.clone() {
                place(ctx, j, d)?;
            }
        }
        // Jobs without a domain: where most of their input bytes already are.
        let n = devices.len();
        for j in free_jobs {
            let kind = ctx.jobs.get(j).kind;
            let inputs = ctx.jobs.get(j).inputs.clone();
            let mut best: Option<(Bytes, usize, DevId)> = None;
            for (i, &d) in devices.iter().enumerate() {
                if !(ctx.can_run(kind, d) && ctx.fits(j, d)) {
                    continue;
                }
                let m = ctx.dcg.compute(d).memory;
                let local: Bytes = inputs.iter().filter(|&&x| ctx.sched.ready_in(x, m).is_some()).map(|&x| ctx.data.size(x)).sum();
                let turn = (i + n - self.next % n) % n;
                if best.is_none_or(|b| local > b.0 || (local == b.0 && turn < b.1)) {
                    best = Some((local, turn, d));
                }
            }
            match best {
                Some((_, _, d)) => {
                    self.next = d.index() + 1;
                    place(ctx, j, d)?;
                }
                None => {
                    let name = ctx.kinds[kind.index()].name.clone();
                    return Err(PlaceError::Unplaceable { job: j, kind: name, why: "no device has a kernel for it and room for its inputs".into() });
                }
            }
        }
        Ok(())
    }
}
