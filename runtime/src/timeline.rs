//! Timelines: per compute device, per channel and per shared link, the planned intervals
//! in order.
//!
//! Invariant: intervals are sorted by start and never overlap (`end ≤ next.start`).

use crate::units::Seconds;

/// A half-open interval `[start, end)` on a timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub start: Seconds,
    pub end: Seconds,
}

impl Interval {
    pub fn new(start: Seconds, end: Seconds) -> Interval {
        assert!(start.is_finite() && end.is_finite() && end >= start, "bad interval {start:?}..{end:?}");
        Interval { start, end }
    }
    pub fn len(&self) -> Seconds {
        self.end - self.start
    }
}

/// Something planned: an E-job or a T-job.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Task {
    Exec(u32),
    Transfer(u32),
}

/// `done` counts the leading entries that have finished. Compute-device and channel
/// timelines finish in order; a link's entries (transfers of several channels) may not.
#[derive(Clone, Debug, Default)]
pub struct Timeline {
    entries: Vec<(Interval, Task)>,
    finished: Vec<bool>,
    done: usize,
    /// When the latest finished entry actually ended.
    done_end: Seconds,
}

impl Timeline {
    /// When the timeline is free for a new entry: the planned end of its last entry, or,
    /// when every entry has finished, the moment the last one actually did.
    pub fn end(&self) -> Seconds {
        if self.done == self.entries.len() { self.done_end } else { self.entries.last().map_or(Seconds::ZERO, |e| e.0.end) }
    }

    /// When the latest finished entry actually ended.
    pub fn done_end(&self) -> Seconds {
        self.done_end
    }

    /// Whether every entry has finished.
    pub fn idle(&self) -> bool {
        self.done == self.entries.len()
    }

    /// The next entry to execute.
    pub fn next(&self) -> Option<Task> {
        self.entries.get(self.done).map(|e| e.1)
    }

    /// The unfinished entries, in order.
    pub fn pending(&self) -> &[(Interval, Task)] {
        &self.entries[self.done..]
    }

    /// Marks the next entry finished at `actual_end`. Entries finish in order.
    pub fn finish_next(&mut self, task: Task, actual_end: Seconds) {
        assert_eq!(self.next(), Some(task), "timeline entries finish in order");
        self.finish(task, actual_end);
    }

    /// Marks an entry finished at `actual_end`, in any order.
    pub fn finish(&mut self, task: Task, actual_end: Seconds) {
        let Some(pos) = self.entries[self.done..].iter().position(|e| e.1 == task).map(|p| p + self.done) else {
            panic!("finishing {task:?}, which is not pending on this timeline");
        };
        self.finished[pos] = true;
        while self.done < self.entries.len() && self.finished[self.done] {
            self.done += 1;
        }
        self.done_end = self.done_end.max(actual_end);
    }

    /// Appends at the end. Panics if it would overlap: the caller computed a start from
    /// [`end`](Self::end), so an overlap is a bug.
    pub fn push(&mut self, at: Interval, task: Task) {
        assert!(at.start >= self.end(), "timeline overlap: {at:?} starts before {:?}", self.end());
        self.entries.push((at, task));
        self.finished.push(false);
    }

    /// The earliest start ≥ `ready` of a gap that holds `len` (insertion scheduling, HEFT).
    pub fn earliest_gap(&self, ready: Seconds, len: Seconds) -> Seconds {
        let mut t = ready.max(self.done_end);
        for (iv, _) in &self.entries[self.done..] {
            if iv.end <= t {
                continue;
            }
            if t + len <= iv.start {
                return t;
            }
            t = t.max(iv.end);
        }
        t
    }

    /// Inserts into a gap found by [`earliest_gap`](Self::earliest_gap).
    pub fn insert(&mut self, at: Interval, task: Task) {
        let pos = self.done + self.entries[self.done..].partition_point(|(iv, _)| iv.start <= at.start);
        assert!(at.start >= self.done_end, "inserting before finished work");
        if pos > self.done {
            assert!(self.entries[pos - 1].0.end <= at.start, "timeline overlap inserting {at:?}");
        }
        if pos < self.entries.len() {
            assert!(at.end <= self.entries[pos].0.start, "timeline overlap inserting {at:?}");
        }
        self.entries.insert(pos, (at, task));
        self.finished.insert(pos, false);
    }

    /// Moves pending entry `i` (an index into [`pending`](Self::pending)) to `at`, no later
    /// than it was and after the entry before it: work that finished early brings its
    /// successors forward.
    pub fn move_earlier(&mut self, i: usize, at: Interval) {
        let pos = self.done + i;
        assert!(at.start <= self.entries[pos].0.start && at.start >= self.done_end, "moving {at:?} later or before finished work");
        if pos > self.done {
            assert!(self.entries[pos - 1].0.end <= at.start, "timeline overlap moving to {at:?}");
        }
        self.entries[pos].0 = at;
    }

    /// Removes a task that has not started (cancelled predictions).
    pub fn remove(&mut self, task: Task) -> bool {
        if let Some(pos) = self.entries[self.done..].iter().position(|e| e.1 == task).map(|p| p + self.done) {
            self.entries.remove(pos);
            self.finished.remove(pos);
            while self.done < self.entries.len() && self.finished[self.done] {
                self.done += 1;
            }
            true
        } else {
            false
        }
    }

    pub fn entries(&self) -> &[(Interval, Task)] {
        &self.entries
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Random appends and gap insertions keep a timeline valid.
        #[test]
        fn random_insertions_keep_it_valid(ops in prop::collection::vec((0.0f64..10.0, 0.0f64..2.0, any::<bool>()), 1..60)) {
            let mut tl = Timeline::default();
            for (i, (ready, len, gap)) in ops.into_iter().enumerate() {
                let (ready, len) = (Seconds(ready), Seconds(len));
                if gap {
                    let s = tl.earliest_gap(ready, len);
                    prop_assert!(s >= ready);
                    tl.insert(Interval::new(s, s + len), Task::Exec(i as u32));
                } else {
                    let s = tl.end().max(ready);
                    tl.push(Interval::new(s, s + len), Task::Exec(i as u32));
                }
                for w in tl.entries().windows(2) {
                    prop_assert!(w[0].0.end <= w[1].0.start, "{:?} overlaps {:?}", w[0], w[1]);
                }
            }
        }
    }
}
