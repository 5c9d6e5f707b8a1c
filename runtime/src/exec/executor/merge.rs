//! Merging: new work joining a queued or planned job that reads the same mergeable block,
//! when that pays, and when new work runs apart instead.

use super::*;

impl Executor<'_> {
    /// Where a spawn's mergeable input, just created here, can join the same block of a
    /// queued job, merges the payloads and returns that job.
    pub(super) fn try_merge(
        &mut self,
        req: &crate::job::SpawnReq,
        created: &[(crate::data::DataInfo, Payload)],
        payloads: &mut [Option<Payload>],
        m: MemId,
        from: DevId,
        budget: &mut Bytes,
    ) -> Option<JobId> {
        let (pos, ci) = req.inputs.iter().enumerate().find_map(|(p, r)| match *r {
            DataRef::Created(i) if self.data.class(created[i].0.class).semantics == Semantics::Mergeable => Some((p, i)),
            _ => None,
        })?;
        let others: Option<Vec<DataId>> = req
            .inputs
            .iter()
            .enumerate()
            .filter(|(p, _)| *p != pos)
            .map(|(_, r)| if let DataRef::Existing(x) = *r { Some(x) } else { None })
            .collect();
        let info = &created[ci].0;
        let key: MergeKey = (req.kind, others?, pos, info.class.0, info.merge_key, m);
        let target = *self.merge_index.get(&key)?;
        let tj = self.jobs.get(target);
        // A job planned on a device of this memory, not started, takes new work too while its
        // block is still on its way (rays that arrive during a fetch join the fetch's batch),
        // and, where the scheduler asks for it, when merging pays (`merge_pays`). Otherwise
        // the new work makes a new job, which a device that falls idle sooner may take.
        let now = self.clock.now();
        // A queued job large enough that its setup is a small part of its run is not made
        // larger while another device of its memory idles: the new work becomes a job of its
        // own, which that device can take, rather than waiting behind the whole queue (one
        // job per block otherwise serialises a block's work, and closed-loop clients whose
        // rays share such jobs fall into step).
        if tj.state == JobState::Queued
            && self.scheduler.runs_new_work_apart()
            && self.split_pays(target, m, from, now, info.size + req.output_estimate)
        {
            self.merge_index.remove(&key);
            self.run_apart += 1;
            return None;
        }
        let planned = match tj.state {
            JobState::Queued => None,
            JobState::Planned => self.jobs.exec_of(target).filter(|&e| {
                let ex = &self.sched.execs[e as usize];
                if ex.state != TaskState::Planned || ex.predicted || ex.jobs.len() != 1 || self.dcg.compute(ex.device).memory != m {
                    return false;
                }
                let fetching = ex.inputs.iter().any(|&x| {
                    self.data.semantics(x) == Semantics::Replicable && self.sched.residency[m.index()].get(x).is_some_and(|c| c.ready > now)
                });
                fetching || (self.scheduler.merges_into_planned() && self.merge_pays(e, tj.inputs[pos], info.size, now))
            }),
            _ => None,
        };
        if tj.predicted || (tj.state != JobState::Queued && planned.is_none()) {
            self.merge_index.remove(&key);
            return None;
        }
        let into = tj.inputs[pos];
        if !self.sched.residency[m.index()].contains(into) {
            self.merge_index.remove(&key);
            return None;
        }
        // A merged job must still fit where it is, with a block's room to spare.
        let others: u64 = tj.inputs.iter().filter(|&&x| x != into).map(|&x| self.data.size(x).0).sum();
        let need = others + self.data.size(into).0 + info.size.0 + tj.output_estimate.0 + req.output_estimate.0;
        if need + self.sched.headroom.0 / 2 > self.dcg.memory(m).capacity.0 {
            return None;
        }
        // A planned job's reservation grows by the spawn's estimate: that must fit now.
        let extra = if planned.is_some() { req.output_estimate } else { Bytes::ZERO };
        let r = &self.sched.residency[m.index()];
        if planned.is_some() && r.used() + info.size + extra > r.capacity {
            return None;
        }
        // Out of the store while merging, so the merge function may own the payload.
        let old = self.stores[m.index()].remove(into)?;
        let add = payloads[ci].clone()?;
        let new_size = self.data.size(into) + info.size;
        if !self.sched.resize(m, into, new_size, *budget) {
            let old_size = self.data.size(into);
            self.stores[m.index()].put(into, old, old_size).ok()?;
            return None;
        }
        self.jobs.get_mut(target).output_estimate += req.output_estimate;
        if info.size <= *budget {
            *budget -= info.size;
        }
        if let Some(e) = planned {
            self.sched.residency[m.index()].reserve(extra);
            let ex = &mut self.sched.execs[e as usize];
            ex.reserve += extra;
            if let Some(k) = ex.inputs.iter().position(|&x| x == into) {
                ex.sizes[k] = new_size;
            }
        }
        let merge = self.data.class(info.class).merge.clone().expect("mergeable class has a merge function");
        let merged = merge(vec![old, add]);
        self.stores[m.index()].put(into, merged, new_size).ok()?;
        self.add_used(m, info.size.0 as i64);
        self.data.set_size(into, new_size);
        payloads[ci] = None;
        Some(target)
    }

    /// Whether queued job `j` in memory `m` is worth running apart from new work for it, a
    /// job that needs `apart` bytes of its own: `m` would be at most half full with that,
    /// what it holds and the headroom source jobs leave (jobs apart each need room of their
    /// own, and in a tight memory several that each wait for room can stall where one
    /// merged job would not: `tests/blocks.rs` stalled at some planning costs with only
    /// room beside what it holds asked for, at none without the rule); a device of `m` other than `from` that has a kernel for it is idle;
    /// and there its setup would be at most a tenth of its run (so running the new work
    /// apart costs little).
    pub(super) fn split_pays(&self, j: JobId, m: MemId, from: DevId, now: Seconds, apart: Bytes) -> bool {
        let r = &self.sched.residency[m.index()];
        if 2 * (r.used().0 + apart.0 + self.sched.headroom.0) > r.capacity.0 {
            return false;
        }
        let job = self.jobs.get(j);
        let ok = self.kernels_ok();
        let sizes: Vec<Bytes> = job.inputs.iter().map(|&x| self.data.size(x)).collect();
        let factor = self.model.data_factor(job.kind, self.data.block_of(&job.inputs));
        self.dcg.devices_at(m).iter().any(|&o| {
            let c = self.dcg.compute(o);
            if o == from || !ok(job.kind, o) || self.running_dev[o.index()].is_some() || self.sched.device_free(o, now) > now {
                return false;
            }
            let p = self.model.exec_params(c.class, job.kind);
            p.setup.0 <= 0.1 * (p.time(&sizes) * factor).0
        })
    }

    /// Whether `add` more bytes of planned, unstarted E-job `e`'s input `into` should join it
    /// (merging into planned jobs, for schedulers that ask for it). All of:
    /// - a round comes before it starts (some device's planned work ends sooner): left
    ///   queued, the new bytes would be placed by that round as a job of their own, apart
    ///   from what arrives for the block after it;
    /// - no device that could take them at once runs them faster (by a tenth): devices of its
    ///   memory, or of a memory one channel away that holds its blocks;
    /// - they finish sooner in it than as a job of their own on any such device, each
    ///   starting when its planned work ends (the new bytes sent there first), by the
    ///   planning model.
    pub(super) fn merge_pays(&self, e: u32, into: DataId, add: Bytes, now: Seconds) -> bool {
        let ex = &self.sched.execs[e as usize];
        if !self.dcg.dev_ids().any(|d| self.sched.device_free(d, now) < ex.at.start) {
            return false;
        }
        let Some(k) = ex.inputs.iter().position(|&x| x == into) else { return false };
        let m = self.dcg.compute(ex.device).memory;
        let factor = self.model.data_factor(ex.kind, self.data.block_of(&ex.inputs));
        let time = |d: DevId, sizes: &[Bytes]| self.model.exec_params(self.dcg.compute(d).class, ex.kind).time(sizes) * factor;
        let mut grown = ex.sizes.clone();
        grown[k] += add;
        let merged_end = ex.at.end.max(now) + (time(ex.device, &grown) - time(ex.device, &ex.sizes));
        let mut own = ex.sizes.clone();
        own[k] = add;
        let mine = time(ex.device, &own);
        let ok = self.kernels_ok();
        let better = |md: MemId, arrive: Seconds| {
            self.dcg.devices_at(md).iter().any(|&d| {
                let t = time(d, &own);
                ok(ex.kind, d) && (t.0 < 0.9 * mine.0 || self.sched.device_free(d, now).max(arrive) + t < merged_end)
            })
        };
        if better(m, now) {
            return false;
        }
        let r = &self.sched.residency;
        !self.dcg.out_channels(m).any(|c| {
            let to = self.dcg.channel(c).to;
            let holds = ex.inputs.iter().all(|&x| x == into || self.data.semantics(x) != Semantics::Replicable || r[to.index()].contains(x));
            holds && better(to, now + self.model.transfer_time(c, add))
        })
    }

    pub(super) fn index_for_merge(&mut self, j: JobId) {
        let job = self.jobs.get(j);
        if job.predicted {
            return;
        }
        let Some(pos) = job.inputs.iter().position(|&x| self.data.semantics(x) == Semantics::Mergeable) else { return };
        let x = job.inputs[pos];
        let Some((m, _)) = self.sched.sources(x).first().copied() else { return };
        let others: Vec<DataId> = job.inputs.iter().enumerate().filter(|(p, _)| *p != pos).map(|(_, &d)| d).collect();
        let info = self.data.info(x);
        self.merge_index.insert((job.kind, others, pos, info.class.0, info.merge_key, m), j);
    }
}
