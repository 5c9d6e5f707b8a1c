//! Residency in the plan: per memory device, which blocks are there (or will be), from when,
//! who still needs them, and how many bytes that takes.
//!
//! ## Eviction policy
//! When a block must come in and the memory is full, replicable copies are chosen as victims
//! in order of the queued work that reads them (none first: evicting a block that waiting
//! rays need only brings it back later, and LRU over a cyclic working set larger than the
//! memory misses every time; then the least demanded, by the bytes of the other inputs
//! waiting on it), then in order of their release time (the planned end of their last planned reader; least
//! recently needed first). A victim leaves the plan at once — nothing new is planned to read
//! it here — and leaves the memory when its last planned reader has finished. The block that
//! is coming in waits for that moment. Never evicted: a home copy (where a data set starts,
//! or where a job created the block), movable or mergeable data (it would be lost), and the
//! block being brought in.
//!
//! ## Invariant
//! `used` = bytes of live copies (present or planned to arrive) + reservations: the memory
//! as the plan leaves it. `doomed_bytes` = victims still present until their readers finish.
//! Room for a block is there once `used + doomed + size ≤ capacity` after the releases it
//! waits for; the plan never exceeds the capacity at any instant (`Schedule::validate`).

use crate::data::DataId;
use crate::units::{Bytes, Seconds};
use rustc_hash::FxHashMap as HashMap;

#[derive(Clone, Debug)]
pub struct Copy {
    pub size: Bytes,
    /// When the copy can be read or sent from here.
    pub ready: Seconds,
    /// Planned tasks that still read this copy.
    pub pins: u32,
    /// Planned end of the last of them.
    pub release: Seconds,
    /// Whether the copy may be evicted (replicable and not a home copy).
    pub evictable: bool,
}

#[derive(Clone, Debug)]
pub struct Residency {
    pub capacity: Bytes,
    copies: HashMap<DataId, Copy>,
    /// Victims still pinned by planned readers.
    doomed: HashMap<DataId, Copy>,
    used: Bytes,
    doomed_bytes: Bytes,
    /// Bytes of evictable copies (kept by `insert` and `remove`; `get_mut` callers change
    /// only `ready` and `release`).
    cached: Bytes,
}

impl Residency {
    pub fn new(capacity: Bytes) -> Residency {
        Residency {
            capacity,
            copies: HashMap::default(),
            doomed: HashMap::default(),
            used: Bytes::ZERO,
            doomed_bytes: Bytes::ZERO,
            cached: Bytes::ZERO,
        }
    }

    pub fn get(&self, d: DataId) -> Option<&Copy> {
        self.copies.get(&d)
    }
    pub fn get_mut(&mut self, d: DataId) -> Option<&mut Copy> {
        self.copies.get_mut(&d)
    }
    pub fn contains(&self, d: DataId) -> bool {
        self.copies.contains_key(&d)
    }
    /// Bytes held or promised, victims on their way out included.
    pub fn used(&self) -> Bytes {
        self.used + self.doomed_bytes
    }
    pub fn copies(&self) -> impl Iterator<Item = (&DataId, &Copy)> {
        self.copies.iter()
    }

    /// Adds a copy; the caller made room first. Through `Schedule`, which indexes copies.
    pub(crate) fn insert(&mut self, d: DataId, copy: Copy) {
        let (size, evictable) = (copy.size, copy.evictable);
        if let Some(old) = self.copies.insert(d, copy) {
            self.used -= old.size;
            if old.evictable {
                self.cached -= old.size;
            }
        }
        self.used += size;
        if evictable {
            self.cached += size;
        }
    }

    /// Removes a copy now (moved away, merged, retired). Returns it. Through `Schedule`.
    pub(crate) fn remove(&mut self, d: DataId) -> Option<Copy> {
        let c = self.copies.remove(&d)?;
        self.used -= c.size;
        if c.evictable {
            self.cached -= c.size;
        }
        if c.pins > 0 {
            assert!(!self.doomed.contains_key(&d), "block {d:?} doomed twice in one memory");
            self.doomed_bytes += c.size;
            self.doomed.insert(d, c.clone());
        }
        Some(c)
    }

    /// A planned reader of `d` here, ending at `end`.
    pub fn pin(&mut self, d: DataId, end: Seconds) {
        let c = self.copies.get_mut(&d).expect("pinning a block that is not planned here");
        c.pins += 1;
        c.release = c.release.max(end);
    }

    /// A planned reader finished (or was cancelled). Returns true when a doomed copy is now
    /// free to leave: the executor drops its payload.
    pub fn unpin(&mut self, d: DataId) -> bool {
        if let Some(c) = self.copies.get_mut(&d) {
            c.pins = c.pins.saturating_sub(1);
            return false;
        }
        if let Some(c) = self.doomed.get_mut(&d) {
            c.pins = c.pins.saturating_sub(1);
            if c.pins == 0 {
                let c = self.doomed.remove(&d).expect("present");
                self.doomed_bytes -= c.size;
                return true;
            }
        }
        false
    }

    /// Victims still present, with when they leave.
    pub fn leaving(&self) -> impl Iterator<Item = (Seconds, Bytes)> + '_ {
        self.doomed.values().map(|c| (c.release, c.size))
    }

    /// Whether `d` is leaving (doomed, still pinned).
    pub fn is_doomed(&self, d: DataId) -> bool {
        self.doomed.contains_key(&d)
    }

    /// Bytes that cannot be made room from by eviction: sole copies, reservations and
    /// copies on their way out.
    pub fn live(&self) -> Bytes {
        debug_assert_eq!(self.cached, self.copies.values().filter(|c| c.evictable).map(|c| c.size).sum::<Bytes>());
        self.used() - self.cached
    }

    pub fn reserve(&mut self, b: Bytes) {
        self.used += b;
    }
    pub fn unreserve(&mut self, b: Bytes) {
        self.used -= b;
    }

    /// Victims that make room for `size` more bytes (never `keep`), and from when the room
    /// is there; `None` if evicting every evictable copy is not enough. With `now_only`,
    /// only copies no planned task reads are victims: the room is there at once.
    /// `demand` holds the blocks queued jobs read, with the work waiting on each.
    pub fn plan_room(&self, size: Bytes, keep: Option<DataId>, now_only: bool, demand: &HashMap<DataId, u64>) -> Option<(Seconds, Vec<DataId>)> {
        let total = self.used + self.doomed_bytes;
        if total + size <= self.capacity {
            return Some((Seconds::ZERO, Vec::new()));
        }
        if size > self.capacity {
            return None;
        }
        let mut need = (total + size) - self.capacity;
        let mut t = Seconds::ZERO;
        if !now_only {
            // Victims already leaving free their bytes first, as their readers finish.
            let mut leaving: Vec<&Copy> = self.doomed.values().collect();
            leaving.sort_by_key(|a| a.release);
            for c in leaving {
                t = t.max(c.release);
                if c.size >= need {
                    return Some((t, Vec::new()));
                }
                need -= c.size;
            }
        }
        // A release time that is not finite belongs to a reader still being planned.
        let mut cands: Vec<(&DataId, &Copy)> =
            self.copies.iter().filter(|(d, c)| c.evictable && c.release.0 < f64::MAX && Some(**d) != keep && (!now_only || c.pins == 0)).collect();
        let wanted = |d: &DataId| demand.get(d).copied().unwrap_or(0);
        cands.sort_by(|a, b| wanted(a.0).cmp(&wanted(b.0)).then(a.1.release.cmp(&b.1.release)).then(a.0.cmp(b.0)));
        let mut victims = Vec::new();
        for (d, c) in cands {
            victims.push(*d);
            t = t.max(c.release);
            if c.size >= need {
                return Some((t, victims));
            }
            need -= c.size;
        }
        None
    }

    /// From when `size` more bytes fit, without changing anything.
    pub fn space_from(&self, size: Bytes, keep: Option<DataId>, demand: &HashMap<DataId, u64>) -> Option<Seconds> {
        self.plan_room(size, keep, false, demand).map(|(t, _)| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn copy(release: f64) -> Copy {
        Copy { size: Bytes(10), ready: Seconds::ZERO, pins: 0, release: Seconds(release), evictable: true }
    }

    #[test]
    fn victims_spare_blocks_queued_jobs_read() {
        let mut r = Residency::new(Bytes(30));
        r.insert(DataId(1), copy(1.0));
        r.insert(DataId(2), copy(2.0));
        r.insert(DataId(3), copy(3.0));
        let none = HashMap::default();
        assert_eq!(r.plan_room(Bytes(10), None, false, &none).unwrap().1, vec![DataId(1)], "least recently needed first");
        let demand: HashMap<DataId, u64> = [(DataId(1), 5), (DataId(2), 9)].into_iter().collect();
        assert_eq!(r.plan_room(Bytes(10), None, false, &demand).unwrap().1, vec![DataId(3)], "an undemanded copy first");
        let all: HashMap<DataId, u64> = [(DataId(1), 7), (DataId(2), 7), (DataId(3), 7)].into_iter().collect();
        assert_eq!(r.plan_room(Bytes(20), None, false, &all).unwrap().1, vec![DataId(1), DataId(2)], "equal demand: by release");
        let most_wanted_first: HashMap<DataId, u64> = [(DataId(1), 90), (DataId(2), 3), (DataId(3), 40)].into_iter().collect();
        assert_eq!(r.plan_room(Bytes(20), None, false, &most_wanted_first).unwrap().1, vec![DataId(2), DataId(3)], "the least demanded first");
    }
}
