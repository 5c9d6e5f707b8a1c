//! Job prediction: predicted E-jobs planned like real ones, withdrawn when real work could
//! start behind them, scored against what their parents really spawned.

use super::*;

impl Executor<'_> {
    pub(super) fn predict(&mut self) {
        let Some(p) = self.predictor.as_mut() else { return };
        if self.predict_depth == 0 {
            return;
        }
        // Predicted jobs are planned like real ones. While the planner is busy more than
        // half the time it is what real work waits for, and planning predictions would delay
        // it by more than the fetches they could hide (8 nodes, 16 clients, planning
        // charged: 8.64 M weighted rays/s without prediction, 6.97 with it at depth 1).
        let (busy, span, _) = self.planner_load;
        if span > 0.0 && busy / span > 0.5 {
            self.predicted_below = self.jobs.len();
            return;
        }
        let now = self.clock.now();
        // Jobs submitted since the last round and not yet run, and predictions shallower
        // than the depth limit. (Scanning every job each round made a long stream's
        // prediction quadratic in its jobs.)
        let mut frontier: Vec<JobId> = (self.predicted_below..self.jobs.len())
            .map(|i| JobId(i as u64))
            .filter(|&j| matches!(self.jobs.get(j).state, JobState::Queued | JobState::Planned))
            .collect();
        while let Some(j) = frontier.pop() {
            let depth = {
                let mut d = 0;
                let mut cur = self.jobs.get(j);
                while cur.predicted {
                    d += 1;
                    match cur.parent {
                        Some(p) => cur = self.jobs.get(p),
                        None => break,
                    }
                }
                d
            };
            if depth >= self.predict_depth {
                continue;
            }
            let job = self.jobs.get(j).clone();
            let (stores, sched) = (&self.stores, &self.sched);
            let read = |x: DataId| sched.sources(x).first().and_then(|&(m, _)| stores[m.index()].get(x));
            // Where the job's own data (its queue) is: where it will most likely run and
            // create what its children read. A prediction pays for fetching its blocks
            // there, or for the predictions made from it; one of the last level that
            // fetches nothing (no blocks, or all of them there already) would only cost
            // planning.
            let home = job
                .inputs
                .iter()
                .find(|&&x| self.data.semantics(x) != Semantics::Replicable)
                .and_then(|&x| self.sched.sources(x).first().map(|s| s.0));
            let last = depth + 1 >= self.predict_depth;
            for pr in p.predict(&job, &self.data, &read) {
                let there = |x: &DataId| home.is_some_and(|m| self.sched.residency[m.index()].get(*x).is_some());
                if last && pr.inputs.iter().all(there) {
                    continue;
                }
                let spec = JobSpec { kind: pr.kind, inputs: pr.inputs, after: vec![j], output_estimate: Bytes::ZERO, size_hint: Some(pr.sizes) };
                let id = self.jobs.submit(spec, Some(j), true, now);
                self.predicted_children.entry(j).or_default().push(id);
                self.predictions.0 += 1;
                frontier.push(id);
            }
        }
        self.predicted_below = self.jobs.len();
    }

    /// Predicted E-jobs stand in a device's timeline for work not yet spawned (their
    /// transfers are the prefetch) and never run. Real work planned behind them that could
    /// start now does not wait for them: the predictions ahead of it are withdrawn (their
    /// transfers go on) and are still scored when their parent finishes. Without this, at
    /// depth 2 predicted E-jobs held device timelines until their real ancestor finished.
    pub(super) fn yield_predicted(&mut self, d: usize, now: Seconds) {
        let pending = self.sched.devices[d].pending();
        if !pending.first().is_some_and(|&(_, t)| self.is_predicted(t)) {
            return;
        }
        let ready = pending.iter().position(|&(_, t)| {
            let Task::Exec(e) = t else { return false };
            let ex = &self.sched.execs[e as usize];
            !ex.predicted && ex.state == TaskState::Planned && self.deps_done(&ex.deps) && self.not_before.get(&t).is_none_or(|&w| w <= now)
        });
        let Some(ready) = ready else { return };
        let ahead: Vec<JobId> = pending[..ready]
            .iter()
            .filter_map(|&(_, t)| match t {
                Task::Exec(e) if self.sched.execs[e as usize].predicted => Some(self.sched.execs[e as usize].jobs[0]),
                _ => None,
            })
            .collect();
        for j in ahead {
            self.predictions.2 += 1;
            self.drop_prediction(j);
        }
    }

    /// The planner withdrew these predicted E-jobs from device timelines for real work
    /// (`Schedule::withdraw_trailing_predictions`): their claims and holds go, and their jobs
    /// are dropped with the predictions made from them, still scored when their parent ends.
    /// E-jobs from `before` on were planned this round and have no claim yet.
    pub(super) fn finish_withdrawn(&mut self, before: usize) {
        for e in std::mem::take(&mut self.sched.withdrawn) {
            let ex = &self.sched.execs[e as usize];
            let (m, start, job) = (self.dcg.compute(ex.device).memory, ex.at.start, ex.jobs[0]);
            if (e as usize) < before {
                self.claims[m.index()].remove(&(start, Task::Exec(e)));
                self.release_hold(Task::Exec(e));
            }
            self.predictions.2 += 1;
            self.jobs.set_state(job, JobState::Discarded);
            for g in self.live_predictions_of(job) {
                self.drop_prediction(g);
            }
        }
    }

    /// The parent finished: confirm or drop each of its predicted children.
    pub(super) fn check_predictions(&mut self, parent: JobId, shapes: &[Spawned]) {
        // Withdrawn predictions are scored too: withdrawing says nothing of their truth.
        let children = self.predicted_children.remove(&parent).unwrap_or_default();
        if children.is_empty() && self.predictor.is_none() {
            return;
        }
        if let Some(p) = self.predictor.as_mut() {
            let pj = self.jobs.get(parent).clone();
            let predicted: Vec<Prediction> = children
                .iter()
                .map(|&c| {
                    let j = self.jobs.get(c);
                    Prediction { kind: j.kind, inputs: j.inputs.clone(), sizes: j.size_hint.clone().unwrap_or_default() }
                })
                .collect();
            p.observe(&pj, shapes, &predicted, &self.data);
        }
        for c in children {
            let pc = self.jobs.get(c).clone();
            let confirmed = shapes.iter().any(|s| s.kind == pc.kind && pc.inputs.iter().all(|x| s.existing.contains(x)));
            if confirmed {
                self.predictions.1 += 1;
            }
            self.drop_prediction(c);
        }
    }

    /// The not yet dropped predictions made from job `j` (taken out of the index).
    pub(super) fn live_predictions_of(&mut self, j: JobId) -> Vec<JobId> {
        let mut v = self.predicted_children.remove(&j).unwrap_or_default();
        v.retain(|&c| self.jobs.get(c).state != JobState::Discarded);
        v
    }

    pub(super) fn drop_prediction(&mut self, j: JobId) {
        let grandchildren = self.live_predictions_of(j);
        match self.jobs.get(j).state {
            JobState::Queued => self.jobs.discard_queued(j),
            JobState::Planned => {
                if let Some(e) = self.jobs.exec_of(j) {
                    self.cancel_exec(e);
                }
                self.jobs.set_state(j, JobState::Discarded);
            }
            _ => {}
        }
        for g in grandchildren {
            self.drop_prediction(g);
        }
    }

    pub(super) fn cancel_exec(&mut self, e: u32) {
        let ex = self.sched.execs[e as usize].clone();
        if ex.state != TaskState::Planned {
            return;
        }
        self.sched.devices[ex.device.index()].remove(Task::Exec(e));
        self.sched.execs[e as usize].state = TaskState::Cancelled;
        let m = self.dcg.compute(ex.device).memory;
        self.claims[m.index()].remove(&(ex.at.start, Task::Exec(e)));
        for &x in &ex.inputs {
            if self.sched.residency[m.index()].unpin(x) {
                self.drop_payload(m, x);
            }
        }
        if ex.reserve > Bytes::ZERO {
            self.sched.residency[m.index()].unreserve(ex.reserve);
        }
        self.release_hold(Task::Exec(e));
    }
}
