//! Per place (memory, device class), the groups a device there could take, kept across the
//! round's device visits so that a visit costs what changed since the last one, not the
//! number of groups.
//!
//! Each entry holds a group's keys as of one version of the group ([`super::Group::ver`]);
//! a change to the group (its first member, where its inputs are) bumps the version and
//! logs the group, and a visit first files every logged group anew. Entries of an older
//! version are dropped when they surface. Between bumps a group's start can only grow
//! (channels fill up, room shrinks), so an entry's `lo` stays a lower bound; a visit that
//! finds a larger one files it again with that.

use crate::units::Seconds;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A young group at one version: a lower bound on when it can start in the place's memory
/// (its inputs there and its `after` met; the device's free time not included).
#[derive(Clone, Copy, Debug)]
pub(super) struct Entry {
    pub lo: Seconds,
    pub not_source: bool,
    pub ratio: f64,
    pub gi: usize,
    pub ver: u32,
}

impl Entry {
    /// GMB's order among jobs that start together: source jobs first, then the smallest
    /// `T_setup / T_exec`; the group index makes it total.
    fn rank(&self, o: &Self) -> Ordering {
        self.not_source.cmp(&o.not_source).then(self.ratio.total_cmp(&o.ratio)).then(self.gi.cmp(&o.gi))
    }
}

/// Least `lo` first (a min-heap through reversal), ties by rank.
#[derive(Clone, Copy, Debug)]
struct ByLo(Entry);

impl Ord for ByLo {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.lo.cmp(&self.0.lo).then_with(|| o.0.rank(&self.0))
    }
}
impl PartialOrd for ByLo {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl PartialEq for ByLo {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for ByLo {}

/// Best rank first: entries that can start when the device is free.
#[derive(Clone, Copy, Debug)]
struct ByRank(Entry);

impl Ord for ByRank {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.rank(&self.0)
    }
}
impl PartialOrd for ByRank {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl PartialEq for ByRank {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for ByRank {}

/// An aged group (oldest first) or a small one under the batch rule (most worthwhile
/// first): `key` orders them, least first; the group index makes it total.
#[derive(Clone, Copy, Debug)]
pub(super) struct Keyed {
    pub key: f64,
    pub gi: usize,
    pub ver: u32,
}

impl Ord for Keyed {
    fn cmp(&self, o: &Self) -> Ordering {
        o.key.total_cmp(&self.key).then(o.gi.cmp(&self.gi))
    }
}
impl PartialOrd for Keyed {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl PartialEq for Keyed {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Keyed {}

/// One place's candidates for the round.
#[derive(Debug, Default)]
pub(super) struct PlaceQueue {
    /// Entries that may start after the device is free, least `lo` first.
    waiting: BinaryHeap<ByLo>,
    /// Entries with `lo` at most `released`: they start when the device is free.
    ready: BinaryHeap<ByRank>,
    released: Option<Seconds>,
    pub aged: BinaryHeap<Keyed>,
    /// Small groups by their worth, negated (the heap gives the least key first).
    pub small: BinaryHeap<Keyed>,
    /// Per group: 1 + the version last filed here (0: never).
    filed: Vec<u32>,
    /// How much of the round's change log this place has filed.
    pub cursor: usize,
}

impl PlaceQueue {
    /// Whether group `gi` at version `ver` still needs filing here; marks it filed.
    pub fn file(&mut self, gi: usize, ver: u32) -> bool {
        if self.filed.len() <= gi {
            self.filed.resize(gi + 1, 0);
        }
        let fresh = self.filed[gi] != ver + 1;
        self.filed[gi] = ver + 1;
        fresh
    }

    pub fn push(&mut self, e: Entry) {
        match self.released {
            Some(r) if e.lo.0 <= r.0 + 1e-9 => self.ready.push(ByRank(e)),
            _ => self.waiting.push(ByLo(e)),
        }
    }

    /// Makes every entry with `lo` at most `free` (float noise aside) ready. A visit with
    /// an earlier free time than the last one first returns the ready ones to waiting.
    pub fn release(&mut self, free: Seconds) {
        if self.released.is_some_and(|r| free < r) {
            for ByRank(e) in self.ready.drain() {
                self.waiting.push(ByLo(e));
            }
        }
        self.released = Some(free);
        while let Some(ByLo(e)) = self.waiting.peek().copied() {
            if e.lo.0 > free.0 + 1e-9 {
                break;
            }
            self.waiting.pop();
            self.ready.push(ByRank(e));
        }
    }

    /// The next entry to look at: the best-ranked ready one, else the least `lo`.
    pub fn pop(&mut self) -> Option<Entry> {
        self.ready.pop().map(|ByRank(e)| e).or_else(|| self.waiting.pop().map(|ByLo(e)| e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(lo: f64, not_source: bool, ratio: f64, gi: usize) -> Entry {
        Entry { lo: Seconds(lo), not_source, ratio, gi, ver: 0 }
    }

    #[test]
    fn ready_entries_come_by_rank_then_waiting_ones_by_their_bound() {
        let mut q = PlaceQueue::default();
        q.push(e(0.5, true, 0.1, 0));
        q.push(e(0.1, true, 0.3, 1));
        q.push(e(0.2, false, 0.9, 2));
        q.push(e(0.9, true, 0.0, 3));
        q.push(e(0.7, true, 0.2, 4));
        q.release(Seconds(0.5));
        let order: Vec<usize> = std::iter::from_fn(|| q.pop()).map(|e| e.gi).collect();
        // Ready at 0.5: the source job, then by ratio; then by bound.
        assert_eq!(order, vec![2, 0, 1, 4, 3]);
    }

    #[test]
    fn an_earlier_visit_returns_ready_entries_to_waiting() {
        let mut q = PlaceQueue::default();
        q.push(e(0.4, true, 0.1, 0));
        q.push(e(0.2, true, 0.5, 1));
        q.release(Seconds(0.5));
        q.release(Seconds(0.3));
        assert_eq!(q.pop().map(|e| e.gi), Some(1));
        assert_eq!(q.pop().map(|e| e.gi), Some(0));
        assert!(q.pop().is_none());
    }

    #[test]
    fn a_group_is_filed_once_per_version() {
        let mut q = PlaceQueue::default();
        assert!(q.file(3, 0));
        assert!(!q.file(3, 0));
        assert!(q.file(3, 1));
        assert!(q.file(1, 0));
    }
}
