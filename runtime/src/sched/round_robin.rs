//! The floors: jobs, oldest first, to devices in turn (round-robin) or at random, inputs
//! fetched on demand over the direct path. They show what any scheduling buys at all.

use super::{PlaceError, PlanCtx, Scheduler};
use crate::dcg::DevId;
use crate::job::JobId;
use crate::route::RoutePolicy;
use crate::units::Seconds;

/// Places queued jobs until every device is planned `horizon` ahead.
fn assign(ctx: &mut PlanCtx<'_>, horizon: Seconds, mut pick: impl FnMut(&PlanCtx<'_>, JobId, &[DevId]) -> Option<DevId>) -> Result<(), PlaceError> {
    let limit = ctx.now + horizon;
    for j in ctx.queue() {
        let open: Vec<DevId> = ctx.dcg.dev_ids().filter(|&d| ctx.device_free(d) < limit).collect();
        if open.is_empty() {
            break;
        }
        let kind = ctx.jobs.get(j).kind;
        let candidates: Vec<DevId> = open.into_iter().filter(|&d| ctx.can_run(kind, d) && ctx.fits(j, d)).collect();
        if candidates.is_empty() {
            if !ctx.dcg.dev_ids().any(|d| ctx.can_run(kind, d) && ctx.fits(j, d)) {
                let name = ctx.kinds[kind.index()].name.clone();
                return Err(PlaceError::Unplaceable { job: j, kind: name, why: "no device has a kernel for it and room for its inputs".into() });
            }
            continue;
        }
        let Some(d) = pick(ctx, j, &candidates) else { continue };
        match ctx.place(j, d, RoutePolicy::Direct) {
            Ok(_) | Err(PlaceError::Unreachable { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

#[derive(Debug)]
pub struct RoundRobin {
    next: usize,
    horizon: Seconds,
}

impl Default for RoundRobin {
    fn default() -> Self {
        RoundRobin { next: 0, horizon: Seconds(2.0) }
    }
}

impl Scheduler for RoundRobin {
    fn name(&self) -> &str {
        "round-robin"
    }
    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let n = ctx.dcg.computes().len();
        let next = &mut self.next;
        assign(ctx, self.horizon, |_, _, cands| {
            // The first candidate at or after the cursor, cyclically.
            let d = (0..n).map(|i| DevId(((*next + i) % n) as u32)).find(|d| cands.contains(d))?;
            *next = d.index() + 1;
            Some(d)
        })
    }
}

/// Uniformly random device per job (SplitMix64, seeded: runs are reproducible).
#[derive(Debug)]
pub struct RandomAssign {
    state: u64,
    horizon: Seconds,
}

impl RandomAssign {
    pub fn new(seed: u64) -> RandomAssign {
        RandomAssign { state: seed ^ 0x9E37_79B9_7F4A_7C15, horizon: Seconds(2.0) }
    }
}

impl Scheduler for RandomAssign {
    fn name(&self) -> &str {
        "random"
    }
    fn plan(&mut self, ctx: &mut PlanCtx<'_>) -> Result<(), PlaceError> {
        let state = &mut self.state;
        assign(ctx, self.horizon, |_, _, cands| {
            let r = crate::rng::splitmix64(state);
            Some(cands[(r % cands.len() as u64) as usize])
        })
    }
}
