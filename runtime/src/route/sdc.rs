//! Smallest Datapath Contention (Sec. 4.4): Dijkstra from a virtual source whose edges carry
//! the time each copy of the block is ready, relaxing with Eq. 3,
//! `l_q = max(l_p, FinishTime(c_pq)) + T_trans(c_pq, w)`.
//!
//! Three refinements of Eq. 3 keep the plan feasible: a hop cannot start before the
//! receiving memory has room for the block (`space_from`), nor before `now`; and no path
//! enters a memory that already has (or is already getting) a copy, since that memory is a
//! source in its own right. All keep arrival times non-decreasing in `l_p`, so Dijkstra
//! stays exact.

use crate::dcg::{ChanId, Dcg, MemId};
use crate::units::{Bytes, Seconds};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// What the router needs to know of the current schedule.
pub trait ChannelState {
    /// When channel `c` (and every link it uses) is free for a new transfer.
    fn finish_time(&self, c: ChanId) -> Seconds;
    /// Planned duration of moving `size` over `c`.
    fn transfer_time(&self, c: ChanId, size: Bytes) -> Seconds;
    /// From when memory `m` has room for `size` more bytes; `None` if it never will.
    fn space_from(&self, m: MemId, size: Bytes) -> Option<Seconds>;
}

/// One hop of a route: a T-job on a channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hop {
    pub chan: ChanId,
    pub start: Seconds,
    pub end: Seconds,
}

/// A transfer path with its planned times. `hops` is empty when the block is at the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    pub source: MemId,
    pub arrival: Seconds,
    pub hops: Vec<Hop>,
}

/// The earliest-arrival path of a block of `size` bytes from any of `sources` (memory and
/// the time its copy is ready to be sent) to `target`, starting no earlier than `now`.
pub fn route(dcg: &Dcg, state: &impl ChannelState, size: Bytes, sources: &[(MemId, Seconds)], target: MemId, now: Seconds) -> Option<Route> {
    SCRATCH.with(|s| route_in(&mut s.borrow_mut(), dcg, state, size, sources, target, now))
}

/// The router's working arrays, kept between calls: planning routes thousands of blocks a
/// round, and allocating them each time showed in profiles.
#[derive(Default)]
struct Scratch {
    dist: Vec<Seconds>,
    via: Vec<Option<(ChanId, Seconds)>>,
    origin: Vec<MemId>,
    holds: Vec<bool>,
    space: Vec<Option<Option<Seconds>>>,
    heap: BinaryHeap<Reverse<(Seconds, u32)>>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

fn reset<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    v.clear();
    v.resize(n, x);
}

fn route_in(
    sc: &mut Scratch,
    dcg: &Dcg,
    state: &impl ChannelState,
    size: Bytes,
    sources: &[(MemId, Seconds)],
    target: MemId,
    now: Seconds,
) -> Option<Route> {
    let n = dcg.memories().len();
    let Scratch { dist, via, origin, holds, space: space_cache, heap } = sc;
    reset(dist, n, Seconds::INFINITY);
    reset(via, n, None);
    reset(origin, n, MemId(u32::MAX));
    reset(holds, n, false);
    reset(space_cache, n, None);
    heap.clear();
    for &(m, _) in sources {
        holds[m.index()] = true;
    }
    for &(m, ready) in sources {
        let t = ready.max(now);
        if t < dist[m.index()] {
            dist[m.index()] = t;
            origin[m.index()] = m;
            via[m.index()] = None;
            heap.push(Reverse((t, m.0)));
        }
    }
    while let Some(Reverse((t, u))) = heap.pop() {
        let u = MemId(u);
        if t > dist[u.index()] {
            continue;
        }
        if u == target {
            break;
        }
        for c in dcg.out_channels(u) {
            let v = dcg.channel(c).to;
            if holds[v.index()] {
                continue;
            }
            let space = *space_cache[v.index()].get_or_insert_with(|| state.space_from(v, size));
            let Some(space) = space else { continue };
            let start = t.max(state.finish_time(c)).max(space);
            let arr = start + state.transfer_time(c, size);
            if arr < dist[v.index()] {
                dist[v.index()] = arr;
                via[v.index()] = Some((c, start));
                origin[v.index()] = origin[u.index()];
                heap.push(Reverse((arr, v.0)));
            }
        }
    }
    if !dist[target.index()].is_finite() {
        return None;
    }
    let mut hops = Vec::new();
    let mut v = target;
    while let Some((c, start)) = via[v.index()] {
        hops.push(Hop { chan: c, start, end: dist[v.index()] });
        v = dcg.channel(c).from;
    }
    hops.reverse();
    Some(Route { source: origin[target.index()], arrival: dist[target.index()], hops })
}

/// The direct route only: a single hop from the best source with a channel to `target`
/// (schedulers that know no multi-hop paths: Budge, Navrátil, HEFT, the floors). Falls back
/// to the fewest-hop path where no source has a direct channel.
pub fn direct(dcg: &Dcg, state: &impl ChannelState, size: Bytes, sources: &[(MemId, Seconds)], target: MemId, now: Seconds) -> Option<Route> {
    let mut best: Option<Route> = None;
    for &(m, ready) in sources {
        let ready = ready.max(now);
        if m == target {
            let r = Route { source: m, arrival: ready, hops: vec![] };
            if best.as_ref().is_none_or(|b| r.arrival < b.arrival) {
                best = Some(r);
            }
            continue;
        }
        let Some(c) = dcg.find_channel(m, target) else { continue };
        let Some(space) = state.space_from(target, size) else { continue };
        let start = ready.max(state.finish_time(c)).max(space);
        let end = start + state.transfer_time(c, size);
        if best.as_ref().is_none_or(|b| end < b.arrival) {
            best = Some(Route { source: m, arrival: end, hops: vec![Hop { chan: c, start, end }] });
        }
    }
    best.or_else(|| fewest_hops(dcg, state, size, sources, target, now))
}

/// Breadth-first fewest-hop path, timed like SDC but chosen without regard to load.
fn fewest_hops(dcg: &Dcg, state: &impl ChannelState, size: Bytes, sources: &[(MemId, Seconds)], target: MemId, now: Seconds) -> Option<Route> {
    let n = dcg.memories().len();
    let mut prev: Vec<Option<ChanId>> = vec![None; n];
    let mut seen = vec![false; n];
    let mut q = std::collections::VecDeque::new();
    for &(m, _) in sources {
        seen[m.index()] = true;
        q.push_back(m);
    }
    while let Some(u) = q.pop_front() {
        if u == target {
            break;
        }
        for c in dcg.out_channels(u) {
            let v = dcg.channel(c).to;
            if !seen[v.index()] && state.space_from(v, size).is_some() {
                seen[v.index()] = true;
                prev[v.index()] = Some(c);
                q.push_back(v);
            }
        }
    }
    if !seen[target.index()] {
        return None;
    }
    let mut chans = Vec::new();
    let mut v = target;
    while let Some(c) = prev[v.index()] {
        chans.push(c);
        v = dcg.channel(c).from;
    }
    chans.reverse();
    let source = v;
    let mut t = sources.iter().find(|s| s.0 == source).map_or(now, |s| s.1.max(now));
    let mut hops = Vec::new();
    for c in chans {
        let to = dcg.channel(c).to;
        let start = t.max(state.finish_time(c)).max(state.space_from(to, size).unwrap_or(Seconds::ZERO));
        t = start + state.transfer_time(c, size);
        hops.push(Hop { chan: c, start, end: t });
    }
    Some(Route { source, arrival: t, hops })
}
