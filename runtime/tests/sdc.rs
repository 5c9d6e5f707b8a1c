//! SDC against brute force, and the routing cases of the paper's Fig. 5 and Fig. 9.

use kairos_runtime::route::sdc::{self, ChannelState};
use kairos_runtime::*;
use proptest::prelude::*;

/// A schedule snapshot made up for the router: busy-until per channel, room per memory.
#[derive(Debug)]
struct Snapshot {
    busy: Vec<Seconds>,
    params: Vec<ChannelParams>,
    room: Vec<Option<Seconds>>,
}

impl ChannelState for Snapshot {
    fn finish_time(&self, c: ChanId) -> Seconds {
        self.busy[c.index()]
    }
    fn transfer_time(&self, c: ChanId, size: Bytes) -> Seconds {
        self.params[c.index()].time(size)
    }
    fn space_from(&self, m: MemId, _size: Bytes) -> Option<Seconds> {
        self.room[m.index()]
    }
}

/// Earliest arrival over every simple path from every source, by enumeration.
fn brute_force(dcg: &Dcg, s: &Snapshot, size: Bytes, sources: &[(MemId, Seconds)], target: MemId, now: Seconds) -> Option<Seconds> {
    #[allow(clippy::too_many_arguments)]
    fn dfs(dcg: &Dcg, s: &Snapshot, size: Bytes, at: MemId, t: Seconds, target: MemId, seen: &mut Vec<bool>, best: &mut Option<Seconds>) {
        if at == target {
            if best.is_none_or(|b| t < b) {
                *best = Some(t);
            }
            return;
        }
        for c in dcg.out_channels(at).collect::<Vec<_>>() {
            let to = dcg.channel(c).to;
            if seen[to.index()] {
                continue;
            }
            let Some(room) = s.room[to.index()] else { continue };
            let start = t.max(s.finish_time(c)).max(room);
            seen[to.index()] = true;
            dfs(dcg, s, size, to, start + s.transfer_time(c, size), target, seen, best);
            seen[to.index()] = false;
        }
    }
    let mut best = None;
    for &(m, ready) in sources {
        // Paths do not pass through other copies: those memories are sources themselves.
        let mut seen = vec![false; dcg.memories().len()];
        for s in sources {
            seen[s.0.index()] = true;
        }
        dfs(dcg, s, size, m, ready.max(now), target, &mut seen, &mut best);
    }
    best
}

fn arb_case() -> impl Strategy<Value = (Dcg, Snapshot, Vec<(MemId, Seconds)>, MemId, Bytes)> {
    (3usize..7)
        .prop_flat_map(|n| {
            let edges = prop::collection::vec((any::<bool>(), 0.0f64..0.01, 1e6f64..1e9, 0.0f64..2.0), n * n);
            let room = prop::collection::vec(prop::option::weighted(0.85, 0.0f64..1.0), n);
            let sources = prop::collection::vec((0..n, 0.0f64..1.0), 1..4);
            (Just(n), edges, room, sources, 0..n, 1u64..50_000_000)
        })
        .prop_map(|(n, edges, room, sources, target, size)| {
            let mut b = DcgBuilder::default();
            let mems: Vec<MemId> = (0..n).map(|i| b.memory(&format!("m{i}"), "host", Bytes(1 << 40))).collect();
            let (mut busy, mut params) = (Vec::new(), Vec::new());
            for i in 0..n {
                for j in 0..n {
                    let (on, lat, bw, busy_until) = edges[i * n + j];
                    if i != j && on {
                        b.channel(mems[i], mems[j], Seconds(lat), BytesPerSec(bw));
                        busy.push(Seconds(busy_until));
                        params.push(ChannelParams { latency: Seconds(lat), bandwidth: BytesPerSec(bw) });
                    }
                }
            }
            b.compute("d", "cpu", "core", mems[target]);
            let room = room.into_iter().map(|r| r.map(Seconds)).collect();
            let sources = sources.into_iter().map(|(m, t)| (mems[m], Seconds(t))).collect();
            (b.build(), Snapshot { busy, params, room }, sources, mems[target], Bytes(size))
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    /// SDC's arrival equals the best over all simple paths, and its hops are a real chain.
    #[test]
    fn sdc_finds_the_earliest_arrival((dcg, snap, sources, target, size) in arb_case(), now in 0.0f64..0.5) {
        let now = Seconds(now);
        // The target itself must have room for any route to end there, except when a source is the target.
        let got = sdc::route(&dcg, &snap, size, &sources, target, now);
        let want = brute_force(&dcg, &snap, size, &sources, target, now);
        match (&got, want) {
            (None, None) => {}
            (Some(r), Some(w)) => {
                prop_assert!((r.arrival.0 - w.0).abs() <= 1e-9 * w.0.max(1.0), "sdc {:?} vs brute force {:?}", r.arrival, w);
                let mut at = r.source;
                let mut t = sources.iter().filter(|s| s.0 == r.source).map(|s| s.1.max(now)).min().unwrap();
                for h in &r.hops {
                    let c = dcg.channel(h.chan);
                    prop_assert_eq!(c.from, at);
                    prop_assert!(h.start >= t && h.start >= snap.busy[h.chan.index()]);
                    prop_assert!((h.end.0 - (h.start + snap.transfer_time(h.chan, size)).0).abs() < 1e-12);
                    at = c.to;
                    t = h.end;
                }
                prop_assert_eq!(at, target);
                prop_assert!((t.0 - r.arrival.0).abs() < 1e-12);
            }
            (g, w) => prop_assert!(false, "sdc {:?} but brute force {:?}", g, w),
        }
    }
}

fn tri() -> (Dcg, [MemId; 3], [ChanId; 3]) {
    let mut b = DcgBuilder::default();
    let m1 = b.memory("m1", "host", Bytes(1 << 30));
    let m2 = b.memory("m2", "host", Bytes(1 << 30));
    let m3 = b.memory("m3", "host", Bytes(1 << 30));
    let bw = BytesPerSec(100e6);
    let direct = b.channel(m3, m2, Seconds(1e-3), bw);
    let a = b.channel(m3, m1, Seconds(1e-3), bw);
    let c = b.channel(m1, m2, Seconds(1e-3), bw);
    b.compute("d2", "cpu", "core", m2);
    (b.build(), [m1, m2, m3], [direct, a, c])
}

/// Fig. 5: the direct channel m3→m2 is busy; SDC goes round through m1, the load-blind
/// direct route waits for it.
#[test]
fn sdc_routes_around_a_busy_direct_channel() {
    let (dcg, [m1, m2, m3], [direct, _, _]) = tri();
    let size = Bytes(10_000_000); // 0.1 s per hop
    let mut busy = vec![Seconds::ZERO; 3];
    busy[direct.index()] = Seconds(1.0);
    let snap = Snapshot { busy, params: dcg.channels().iter().map(|c| c.params).collect(), room: vec![Some(Seconds::ZERO); 3] };
    let r = sdc::route(&dcg, &snap, size, &[(m3, Seconds::ZERO)], m2, Seconds::ZERO).unwrap();
    let path: Vec<(MemId, MemId)> = r.hops.iter().map(|h| (dcg.channel(h.chan).from, dcg.channel(h.chan).to)).collect();
    assert_eq!(path, vec![(m3, m1), (m1, m2)]);
    assert!((r.arrival.0 - 0.202).abs() < 1e-9, "{:?}", r.arrival);
    let d = sdc::direct(&dcg, &snap, size, &[(m3, Seconds::ZERO)], m2, Seconds::ZERO).unwrap();
    assert_eq!(d.hops.len(), 1);
    assert!((d.arrival.0 - 1.101).abs() < 1e-9, "{:?}", d.arrival);
}

/// The same, through a real schedule: a T-job already planned on the direct channel makes
/// SDC take the detour, and committing it leaves a valid schedule.
#[test]
fn planned_load_is_what_sdc_routes_around() {
    let (dcg, [_m1, m2, m3], [direct, _, _]) = tri();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
    let big = data.add(DataInfo { name: "big".into(), class, size: Bytes(100_000_000), merge_key: 0, tag: None });
    let w = data.add(DataInfo { name: "w".into(), class, size: Bytes(10_000_000), merge_key: 0, tag: None });
    let model = TimingModel::new(&dcg, vec![]);
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(m3, big, data.size(big), false, Seconds::ZERO).unwrap();
    sched.place_initial(m3, w, data.size(w), false, Seconds::ZERO).unwrap();
    // Occupy m3→m2 for a second with `big`.
    let view = sched.view(&dcg, &model, Seconds::ZERO, Some(big));
    let r = sdc::direct(&dcg, &view, data.size(big), &sched.sources(big), m2, Seconds::ZERO).unwrap();
    assert_eq!(r.hops[0].chan, direct);
    sched.commit_route(&dcg, &data, big, &r, Seconds::ZERO);
    let view = sched.view(&dcg, &model, Seconds::ZERO, Some(w));
    let r = sdc::route(&dcg, &view, data.size(w), &sched.sources(w), m2, Seconds::ZERO).unwrap();
    assert_eq!(r.hops.len(), 2, "{r:?}");
    assert!(r.hops.iter().all(|h| h.chan != direct));
    sched.commit_route(&dcg, &data, w, &r, Seconds::ZERO);
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// Fig. 9: the master's NIC is busy sending; a slave that already caches the block serves
/// another slave instead.
#[test]
fn a_slave_fetches_from_another_slave_when_the_master_is_busy() {
    let text = r#"
        [node_types.N]
        nic = "11.5 MB/s"
        memory = [ { name = "ram", kind = "host", capacity = "8 GiB" } ]
        compute = [ { name = "cpu", backend = "cpu", class = "core", memory = "ram" } ]
        [[node]]
        name = "master"
        type = "N"
        holds = { ram = ["scene"] }
        [[node]]
        name = "s1"
        type = "N"
        [[node]]
        name = "s2"
        type = "N"
        [[node]]
        name = "s3"
        type = "N"
        [[network]]
        name = "lan"
        attach = "ram"
        kind = "tcp"
        latency = "0.3 ms"
    "#;
    let mut reg = Registry::new();
    reg.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    reg.add_known(Role::Channel, "tcp", "test").unwrap();
    let spec = ClusterSpec::parse(text, "fig9.toml".as_ref(), &reg).unwrap();
    let dcg = Dcg::from_spec(&spec);
    let [master, s1, s2, s3] = ["master.ram", "s1.ram", "s2.ram", "s3.ram"].map(|n| dcg.find_memory(n).unwrap());
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
    let a = data.add(DataInfo { name: "a".into(), class, size: Bytes(50_000_000), merge_key: 0, tag: None });
    let b = data.add(DataInfo { name: "b".into(), class, size: Bytes(20_000_000), merge_key: 0, tag: None });
    let model = TimingModel::new(&dcg, vec![]);
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(master, a, data.size(a), false, Seconds::ZERO).unwrap();
    sched.place_initial(master, b, data.size(b), false, Seconds::ZERO).unwrap();
    // s1 already caches b; the master is busy sending a to s3 for ~4 s.
    sched.place_initial(s1, b, data.size(b), true, Seconds::ZERO).unwrap();
    let view = sched.view(&dcg, &model, Seconds::ZERO, Some(a));
    let ra = sdc::route(&dcg, &view, data.size(a), &sched.sources(a), s3, Seconds::ZERO).unwrap();
    sched.commit_route(&dcg, &data, a, &ra, Seconds::ZERO);
    let view = sched.view(&dcg, &model, Seconds::ZERO, Some(b));
    let rb = sdc::route(&dcg, &view, data.size(b), &sched.sources(b), s2, Seconds::ZERO).unwrap();
    assert_eq!(rb.source, s1, "{rb:?}");
    assert_eq!(rb.hops.len(), 1);
    assert_eq!(dcg.channel(rb.hops[0].chan).from, s1);
    // Load-blind: straight from the master, after its NIC frees up.
    let d = sdc::direct(&dcg, &view, data.size(b), &[(master, Seconds::ZERO)], s2, Seconds::ZERO).unwrap();
    assert!(d.arrival > rb.arrival + Seconds(3.0), "{:?} vs {:?}", d.arrival, rb.arrival);
    sched.commit_route(&dcg, &data, b, &rb, Seconds::ZERO);
    sched.validate(&dcg, &|_, _| true).unwrap();
}
