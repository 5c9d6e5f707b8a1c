//! Memory room: claims granted in order of planned start, what each memory holds, and the
//! payloads dropped when blocks leave.

use super::*;

impl Executor<'_> {
    /// Whether `claim` is the earliest pending claim on `m` and `size` more bytes fit now.
    pub(super) fn room_granted(&self, m: MemId, claim: (Seconds, Task), size: Bytes) -> bool {
        self.claims[m.index()].first() == Some(&claim) && self.sched.present[m.index()] + size.0 <= self.dcg.memory(m).capacity.0
    }

    /// Whether planned transfer `x` may start now: its dependencies are done, no planning
    /// charge holds it, and room is there for it, first in line or (passing earlier claims)
    /// beside everything the earlier claims on its destination will need.
    pub(super) fn transfer_can_start(&self, x: u32, now: Seconds) -> bool {
        let t = &self.sched.transfers[x as usize];
        if !self.deps_done(&t.deps) || self.not_before.get(&Task::Transfer(x)).is_some_and(|&w| w > now) {
            return false;
        }
        self.room_beside_earlier(self.dcg.channel(t.chan).to, (t.at.start, Task::Transfer(x)), t.size)
    }

    /// Whether `claim` on `m` may take `size` bytes now: first in line with room for it, or
    /// (passing earlier claims, whose tasks run late) with room beside everything the earlier
    /// claims will need. Planned order is kept where memory is short, and only there; except
    /// that when nothing runs and nothing could start (`unjam`), a claim that fits in the room
    /// left passes a first in line that finds none. Claims can wait on each other across
    /// memories: round-robin on four memories stalled with two crossing block transfers,
    /// each short of room that jobs behind small ray transfers queued after them would free.
    pub(super) fn room_beside_earlier(&self, m: MemId, claim: (Seconds, Task), size: Bytes) -> bool {
        if self.room_granted(m, claim, size) {
            return true;
        }
        let claims = &self.claims[m.index()];
        if !claims.contains(&claim) {
            return false;
        }
        let need = |task: Task| match task {
            Task::Exec(e) => self.sched.execs[e as usize].reserve.0,
            Task::Transfer(y) => self.sched.transfers[y as usize].size.0,
        };
        let (present, capacity) = (self.sched.present[m.index()], self.dcg.memory(m).capacity.0);
        let earlier: u64 = claims.range(..claim).map(|&(_, task)| need(task)).sum();
        if present + earlier + size.0 <= capacity {
            return true;
        }
        let first_waits = claims.first().is_some_and(|&(_, task)| present + need(task) > capacity);
        self.unjam && first_waits && present + size.0 <= capacity
    }

    pub(super) fn add_used(&mut self, m: MemId, delta: i64) {
        self.sched.add_present(m, delta);
    }

    /// Device time since the last event: busy, waiting for inputs, or idle.
    pub(super) fn account(&mut self, now: Seconds) {
        let dt = (now - self.last_t).0;
        if dt <= 0.0 {
            return;
        }
        for d in 0..self.devs.len() {
            if self.running_dev[d].is_some() {
                continue;
            }
            if self.sched.devices[d].pending().iter().any(|e| !self.is_predicted(e.1)) {
                self.devs[d].fetch_s += dt;
            } else {
                self.devs[d].idle_s += dt;
            }
        }
        self.last_t = now;
    }

    pub(super) fn drop_payload(&mut self, m: MemId, d: DataId) {
        if let Some(_p) = self.stores[m.index()].remove(d) {
            let size = self.data.size(d).0 as i64;
            self.add_used(m, -size);
        }
    }

    pub(super) fn drain_evictions(&mut self) {
        let ev = std::mem::take(&mut self.sched.evictions);
        for (m, d) in ev {
            self.drop_payload(m, d);
        }
    }
}
