//! Schedulers: the policy that turns queued jobs into planned E-jobs and T-jobs.
//!
//! ## The `Scheduler` trait: order of calls and ownership
//! 1. The executor calls [`Scheduler::plan`] at the start of a run, and again whenever
//!    something changed and a compute device has no planned work left (or, for a scheduler
//!    that [plans ahead](Scheduler::plans_ahead), less than a round takes) while the queue is not
//!    empty. A device that a round left without work (the scheduler declined it, or gave
//!    every queued job to others) does not call for another round until it finishes a job:
//!    new work waits, and merges, until a device runs dry, as it would were the device not
//!    there. The next round, called for by another device, considers it again. `ctx.now` is
//!    the moment of the call.
//! 2. During `plan`, the queued jobs in `ctx.queue()` are owned by the queue. A scheduler
//!    takes jobs out only through [`PlanCtx::place`], which routes their inputs (chained
//!    T-jobs), appends the E-job to the device's timeline and moves the jobs to `Planned`.
//!    From then on the executor owns them; a scheduler never sees a placed job again except
//!    through [`Scheduler::on_finish`].
//! 3. After each E-job finishes, the executor calls [`Scheduler::on_finish`] with what it
//!    measured (schedulers with their own bookkeeping, such as the baselines' rounds).
//!
//! The scheduler's own CPU time inside `plan` is measured by the executor and, on the
//! virtual clock, charged to the simulated time, as the paper's scheduling overhead.

mod budge;
mod ctx;
mod gmb;
mod heft;
mod navratil;
mod round_robin;

pub use budge::Budge;
pub use ctx::{Change, PlaceError, PlanCtx};
pub use gmb::{Gmb, GmbConfig};
pub use heft::Heft;
pub use navratil::{Navratil, Reload};
pub use round_robin::{RandomAssign, RoundRobin};

use crate::dcg::DevId;
use crate::job::JobId;
use crate::units::Seconds;

/// What the executor tells a scheduler about a finished E-job.
#[derive(Debug, Clone)]
pub struct Finished<'a> {
    pub device: DevId,
    pub jobs: &'a [JobId],
    pub started: Seconds,
    pub ended: Seconds,
}

/// A scheduling policy. See the module docs for the order of calls.
pub trait Scheduler: Send {
    /// The name it is chosen by (`--scheduler NAME`).
    fn name(&self) -> &str;
    /// Plans queued jobs onto the schedule.
    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError>;
    /// An E-job finished.
    fn on_finish(&mut self, _done: &Finished<'_>) {}
    /// Plan ahead: the executor calls [`Scheduler::plan`] when a device's planned work ends
    /// sooner than planning takes (twice the recent rounds' cost, as charged), so the next
    /// plan is there before the device runs dry, rather than when it is idle (Sec. 4.2).
    /// Planning further ahead than that would place jobs early, before the work that
    /// arrives for their blocks could join them.
    fn plans_ahead(&self) -> bool {
        false
    }
    /// Where new work for a block arrives while a job for that block is planned on a device
    /// of the same memory and not started: whether the executor merges the work into that
    /// job where merging pays (`true`; the executor's `merge_pays`) or queues it as a new job
    /// for the next round (`false`, the default). The executor always merges while the
    /// job's block is still being fetched. A planner that plans far ahead of its devices
    /// would have merged work swell the jobs it placed first.
    fn merges_into_planned(&self) -> bool {
        false
    }
    /// Where new work for a block arrives while a queued job for it waits: whether it
    /// becomes a job of its own when the queued one is already large (its setup a tenth of
    /// its run or less) and another device of the memory idles (`true`; the executor's
    /// `split_pays`), or always joins it (`false`, the default: the prior methods take a
    /// block's queue whole).
    fn runs_new_work_apart(&self) -> bool {
        false
    }
}

/// Options every scheduler factory receives.
#[derive(Clone, Debug)]
pub struct SchedOptions {
    /// The planning horizon `k` (Sec. 4.2).
    pub horizon: Seconds,
    pub seed: u64,
    /// GMB's batch factor ([`GmbConfig::batch`]).
    pub batch: f64,
}

impl Default for SchedOptions {
    fn default() -> Self {
        SchedOptions { horizon: Seconds(2.0), seed: 1, batch: GmbConfig::default().batch }
    }
}

/// Builds a scheduler by name.
pub type SchedulerFactory = fn(&SchedOptions) -> Box<dyn Scheduler>;

/// This crate's schedulers: name, description and factory of each, in the order
/// `--scheduler help` lists them.
pub fn builtins() -> Vec<(&'static str, &'static str, SchedulerFactory)> {
    vec![
        ("gmb", "Greedy Makespan Balancing with SDC routing (Son & Yoon, HPG 2017), each chosen job on the device that finishes it first", |o| {
            Box::new(Gmb::new(GmbConfig { horizon: o.horizon, batch: o.batch, ..GmbConfig::default() }))
        }),
        ("gmb-unbatched", "gmb without the batch rule: every fetch is planned when its job is", |o| {
            Box::new(Gmb::new(GmbConfig { horizon: o.horizon, batch: 0.0, ..GmbConfig::default() }))
        }),
        ("gmb-paper", "GMB as Sec. 4.2-4.3 write it: the first free device takes the job that starts first, no batch rule", |o| {
            Box::new(Gmb::new(GmbConfig {
                horizon: o.horizon,
                batch: 0.0,
                finish_guard: false,
                plan_ahead: false,
                merge_planned: false,
                replicate: false,
                ..GmbConfig::default()
            }))
        }),
        ("budge", "image-space decomposition over nodes, queue priority by fill and residency (Budge et al., CGF 2009)", |o| {
            Box::new(Budge::new(o.horizon))
        }),
        ("heft", "HEFT list scheduling by upward rank, earliest finish time (Topcuoglu et al., TPDS 2002)", |o| Box::new(Heft::new(o.horizon))),
        ("navratil-loadanyonce", "bulk-synchronous rounds, each device the next most demanded domain (Navratil et al., TVCG 2014)", |_| {
            Box::new(Navratil::new(Reload::Any))
        }),
        ("navratil-loadonce", "as navratil-loadanyonce, loaded domains stay where they are (Navratil et al., TVCG 2014)", |_| {
            Box::new(Navratil::new(Reload::Once))
        }),
        ("round-robin", "floor: jobs to devices in turn, direct fetches", |_| Box::new(RoundRobin::default())),
        ("random", "floor: jobs to random devices, direct fetches", |o| Box::new(RandomAssign::new(o.seed))),
    ]
}
