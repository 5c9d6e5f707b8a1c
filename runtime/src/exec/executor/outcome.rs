//! What a run leaves: the report, or the error that says why it stalled.

use super::*;

impl Executor<'_> {
    pub(super) fn stalled(&self) -> RunError {
        let mut why = Vec::new();
        for (d, tl) in self.sched.devices.iter().enumerate() {
            if let Some(Task::Exec(e)) = tl.next() {
                let ex = &self.sched.execs[e as usize];
                let waiting: Vec<String> =
                    ex.deps.iter().filter(|&&t| self.sched.task_state(t) != TaskState::Done).map(|t| format!("{t:?}")).collect();
                why.push(format!("{} waits for {}", self.dcg.computes()[d].name, waiting.join(", ")));
            }
        }
        for (c, tl) in self.sched.channels.iter().enumerate() {
            if let Some(Task::Transfer(x)) = tl.next() {
                let t = &self.sched.transfers[x as usize];
                let ch = self.dcg.channel(t.chan);
                let waiting: Vec<String> =
                    t.deps.iter().filter(|&&d| self.sched.task_state(d) != TaskState::Done).map(|d| format!("{d:?}")).collect();
                let to = self.dcg.memory(ch.to);
                let present = self.sched.present[ch.to.index()];
                let room = if present + t.size.0 > to.capacity.0 {
                    format!(
                        ", and {} has {} of {} in use, {} short of room for {}",
                        to.name,
                        Bytes(present),
                        to.capacity,
                        Bytes(present + t.size.0 - to.capacity.0),
                        t.size
                    )
                } else {
                    String::new()
                };
                why.push(format!("{} holds Transfer({x}), waiting for [{}]{room}", self.dcg.channels()[c].name, waiting.join(", ")));
            }
        }
        let queued = self.jobs.queue().len();
        if queued > 0 {
            why.push(format!("{queued} queued jobs the scheduler `{}` placed nowhere", self.scheduler.name()));
        }
        if self.jobs.blocked() > 0 {
            why.push(format!("{} jobs wait for jobs that were never planned", self.jobs.blocked()));
        }
        RunError::Stalled { detail: why.join("; ") }
    }

    pub(super) fn report(&self) -> Report {
        let makespan = self.clock.now().0;
        let mut chans = self.chans.clone();
        for (i, c) in chans.iter_mut().enumerate() {
            let cap = self.dcg.channels()[i].params.bandwidth.0 * makespan;
            c.utilization = if cap > 0.0 { c.bytes as f64 / cap } else { 0.0 };
        }
        let links = self
            .dcg
            .links()
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let cap = l.bandwidth.0 * makespan;
                LinkReport {
                    name: l.name.clone(),
                    bytes: self.link_bytes[i],
                    utilization: if cap > 0.0 { self.link_bytes[i] as f64 / cap } else { 0.0 },
                }
            })
            .collect();
        let memories = self
            .dcg
            .memories()
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let (reads, misses) = self.reads[i];
                MemoryReport {
                    name: m.name.clone(),
                    kind: m.kind.clone(),
                    capacity_bytes: m.capacity.0,
                    peak_bytes: self.sched.peak[i],
                    block_reads: reads,
                    block_misses: misses,
                    hit_rate: if reads > 0 { 1.0 - misses as f64 / reads as f64 } else { 0.0 },
                }
            })
            .collect();
        let (predicted, confirmed, withdrawn) = self.predictions;
        Report {
            clock: self.clock.name().into(),
            scheduler: self.scheduler.name().into(),
            cluster: String::new(),
            makespan_s: makespan,
            jobs_run: self.devs.iter().map(|d| d.jobs).sum(),
            jobs_merged: self.merged,
            jobs_stolen: self.stolen,
            jobs_beyond_estimate: self.beyond_estimate,
            jobs_run_apart: self.run_apart,
            transfers: chans.iter().map(|c| c.transfers).sum(),
            bytes_moved: chans.iter().map(|c| c.bytes).sum(),
            scheduler_s: self.sched_s,
            planning_rounds: self.rounds,
            devices: self.devs.clone(),
            channels: chans,
            links,
            memories,
            prediction: PredictionReport {
                predicted,
                confirmed,
                withdrawn,
                accuracy: if predicted > 0 { confirmed as f64 / predicted as f64 } else { 0.0 },
            },
            model: self.model.error_by_kind(&self.kinds.iter().map(|k| k.name.clone()).collect::<Vec<_>>()),
            peak_rss_bytes: crate::report::peak_rss_bytes(),
            app: Default::default(),
        }
    }
}
