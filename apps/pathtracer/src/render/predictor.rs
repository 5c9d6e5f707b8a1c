//! The job predictor of Sec. 5.2: how many rays a job will send to which queue.
//!
//! For each kind of ray job and block (`intersect(b)`, `shadow(b)`; `generate` and `shade`
//! read no block) the model keeps, per queue it feeds, the rays it sends there per ray it
//! reads, as a running average of past jobs (the last `1/RATE` of them, after a plain mean
//! over the first ones). Their sums are the paper's parameters: the hit ratio α of a block
//! (rays of `intersect(b)` that end in `shade`), the survival β of shading (bounces per hit)
//! and the shadow-ray ratio. Before a job of some kind and block has been seen, the prior is
//! the paper's: rays leave a block for its neighbours (blocks whose bounds touch it) in
//! proportion to their surface area, and new rays start in any block in proportion to its.
//! Predictions are recursive: the runtime asks again for predicted jobs, to the depth the
//! user sets (`RunOptions::predict_depth`).
//!
//! A real job's queue says more than the averages (on a sample of at most `SAMPLE` rays,
//! scaled up). For `intersect(b)` and `shadow(b)`, each ray knows the next block along it
//! (the walk over block bounds the kernel does when the ray leaves this one), and an
//! intersect ray whose hit is final already is shaded whatever `b` holds; learnt per queue
//! are only the share of rays bound on that go on (not stopped in `b` by a hit or an
//! occluder) and the share of the unsettled that hit in `b`. For `shade`, bounces and shadow
//! rays start in the block each hit lies in, at the learnt rates per hit. Predicted jobs have
//! no rays, so deeper levels use the averages alone, and a queue never seen is not predicted
//! from a real job's.
//!
//! Accuracy, in the report: per finished job that had predictions, the predicted and actual
//! rays per queue; `ray_accuracy` = Σ min(predicted, actual) / Σ max(predicted, actual) over
//! all queues (1: exact; a missed queue and a phantom one both count against it). A job's
//! queue can grow by merging between its prediction and its run; predictions are scaled by
//! that growth first, so the figure measures the model's rates.

use super::kernels::{Kinds, RAY_BYTES};
use super::queues::{Rays, Shadows};
use super::top::TopLevel;
use glam::Vec3;
use kairos_runtime::*;
use parking_lot::Mutex;
use std::collections::HashMap;
use std::sync::Arc;

/// Weight of the newest job in the running averages once past the first `1/RATE` jobs.
const RATE: f64 = 0.1;
/// Queues expected to receive fewer rays than this, or less than `MIN_SHARE` of the job's,
/// are not predicted: a job that small is not worth planning ahead for.
const MIN_RAYS: f64 = 32.0;
const MIN_SHARE: f64 = 0.01;
/// Nor are jobs less likely to happen than not. A right prediction hides one fetch of the
/// block and a wrong one wastes about as much (the fetch and its planning), so a
/// prediction pays where it is right more often than wrong. A queue expected to receive
/// `λ` rays (real ones: a declared ray may stand for many, and the chance that a job happens
/// depends on how many rays could make it) gets at least one with probability at least
/// `1 - e^{-λ}` (independent rays, each going there with some probability: the chance none
/// does is at most `e^{-λ}`), so a queue is predicted where that is at least a half.
const MIN_LIKELIHOOD: f64 = 0.5;
/// Rays of a queue followed to their next block; more are counted as the sample says.
const SAMPLE: usize = 256;
/// The share of rays bound for a next block that go there, before any job has shown it.
const GO_ON_PRIOR: f64 = 0.5;

/// What a real job's queue holds, followed one step: rays per next block, and (for
/// `intersect`) the rays whose hit is final already, bound for shading whatever this block
/// holds.
struct Ahead {
    blocks: Vec<(usize, f64)>,
    settled: f64,
    /// Declared rays per real ray of the queue.
    weight: f64,
}

impl Ahead {
    /// In the units of `rays` (declared rays: a queue of `n` rays may stand for more).
    fn scaled(mut self, k: f64) -> Ahead {
        self.blocks.iter_mut().for_each(|x| x.1 *= k);
        self.settled *= k;
        self.weight = k;
        self
    }
}

/// A running average: a plain mean over the first `1/RATE` values, then the newest weighted
/// by `RATE`.
#[derive(Debug, Default, Clone, Copy)]
struct Running {
    mean: f64,
    n: u64,
}

impl Running {
    fn add(&mut self, x: f64) {
        self.n += 1;
        let w = (1.0 / self.n as f64).max(RATE);
        self.mean = (1.0 - w) * self.mean + w * x;
    }
}

/// A queue: a kind of ray job, and the block it reads (none for `generate` and `shade`).
type Queue = (KindId, Option<usize>);

#[derive(Debug, Default, Clone)]
struct Row {
    per_ray: HashMap<Queue, f64>,
    jobs: u64,
}

#[derive(Debug)]
struct Model {
    kinds: Kinds,
    block_of: HashMap<DataId, usize>,
    block_ids: Vec<DataId>,
    block_bytes: Vec<Bytes>,
    /// Surface-area weights to each block's neighbours, and to all blocks (each sums to 1).
    neighbours: Vec<Vec<(usize, f64)>>,
    everywhere: Vec<(usize, f64)>,
    rows: HashMap<Queue, Row>,
    top: TopLevel,
    /// Per ray queue: the share of its rays bound for a next block that went there.
    go_on: HashMap<Queue, Running>,
    /// Per intersect queue: the share of its rays not settled yet that hit in its block.
    hit_here: HashMap<Queue, Running>,
    /// Each real job's queue when it was predicted from: rays bound for a next block, and
    /// rays settled.
    ahead_at_prediction: HashMap<JobId, (f64, f64)>,
    /// Declared rays per real ray, as the last real queue read showed (1 before any).
    weight: f64,
    /// Rays each job read when it was predicted from: its queue may grow by merging before
    /// it runs, and accuracy compares rates, not the sizes of queues that kept growing.
    read_at_prediction: HashMap<JobId, f64>,
    stats: PredictorReport,
}

/// The prediction accuracy of a run, as the report gives it.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct PredictorReport {
    /// Finished jobs whose predictions were checked.
    pub jobs_checked: u64,
    pub predicted_rays: u64,
    pub actual_rays: u64,
    pub ray_accuracy: f64,
    /// Σ min and Σ max behind `ray_accuracy`.
    #[serde(skip)]
    matched_rays: f64,
    #[serde(skip)]
    union_rays: f64,
    /// The learnt hit ratio α per block (−1: never observed).
    pub alpha: Vec<f64>,
    /// Bounces and shadow rays per shaded hit (β and the shadow ratio).
    pub beta: f64,
    pub shadow_ratio: f64,
}

/// The predictor; clones share one model, so the render can read what the runtime's copy
/// learnt.
#[derive(Debug, Clone)]
pub struct RayFlow(Arc<Mutex<Model>>);

fn area((lo, hi): (Vec3, Vec3)) -> f64 {
    let d = (hi - lo).max(Vec3::ZERO);
    2.0 * (d.x * d.y + d.y * d.z + d.z * d.x) as f64
}

fn normalised(v: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    let total: f64 = v.iter().map(|x| x.1).sum();
    if total <= 0.0 {
        let n = v.len().max(1) as f64;
        return v.into_iter().map(|(i, _)| (i, 1.0 / n)).collect();
    }
    v.into_iter().map(|(i, w)| (i, w / total)).collect()
}

impl RayFlow {
    pub fn new(bounds: &[(Vec3, Vec3)], block_ids: &[DataId], block_bytes: &[Bytes], kinds: Kinds) -> RayFlow {
        let touch = |a: (Vec3, Vec3), b: (Vec3, Vec3)| {
            let pad = (a.1 - a.0).length().max((b.1 - b.0).length()) * 0.01;
            (a.0 - pad).cmple(b.1).all() && (b.0 - pad).cmple(a.1).all()
        };
        let neighbours = (0..bounds.len())
            .map(|b| {
                let n: Vec<(usize, f64)> =
                    (0..bounds.len()).filter(|&j| j != b && touch(bounds[b], bounds[j])).map(|j| (j, area(bounds[j]))).collect();
                normalised(n)
            })
            .collect();
        let everywhere = normalised((0..bounds.len()).map(|j| (j, area(bounds[j]))).collect());
        let model = Model {
            kinds,
            block_of: block_ids.iter().enumerate().map(|(i, &d)| (d, i)).collect(),
            block_ids: block_ids.to_vec(),
            block_bytes: block_bytes.to_vec(),
            neighbours,
            everywhere,
            rows: HashMap::new(),
            top: TopLevel::new(bounds),
            go_on: HashMap::new(),
            hit_here: HashMap::new(),
            ahead_at_prediction: HashMap::new(),
            weight: 1.0,
            read_at_prediction: HashMap::new(),
            stats: PredictorReport::default(),
        };
        RayFlow(Arc::new(Mutex::new(model)))
    }

    pub fn report(&self) -> PredictorReport {
        let m = self.0.lock();
        let mut r = m.stats.clone();
        r.ray_accuracy = if r.union_rays > 0.0 { r.matched_rays / r.union_rays } else { 0.0 };
        let k = m.kinds;
        r.alpha = (0..m.block_ids.len())
            .map(|b| m.rows.get(&(k.intersect, Some(b))).map_or(-1.0, |row| row.per_ray.get(&(k.shade, None)).copied().unwrap_or(0.0)))
            .collect();
        if let Some(row) = m.rows.get(&(k.shade, None)) {
            r.beta = row.per_ray.iter().filter(|(q, _)| q.0 == k.intersect).map(|x| x.1).sum();
            r.shadow_ratio = row.per_ray.iter().filter(|(q, _)| q.0 == k.shadow).map(|x| x.1).sum();
        }
        r
    }
}

impl Model {
    /// The queue a job reads, and how many rays it holds (predicted jobs carry their
    /// predicted sizes instead of a queue).
    fn queue_of(&self, job: &Job, data: &DataTable) -> Option<(Queue, f64)> {
        let k = self.kinds;
        let last_size = || match &job.size_hint {
            Some(h) => h.last().copied().unwrap_or(Bytes::ZERO),
            None => job.inputs.last().map_or(Bytes::ZERO, |&x| data.size(x)),
        };
        let rays = |b: Bytes| b.0 as f64 / RAY_BYTES as f64;
        if job.kind == k.generate {
            Some(((k.generate, None), rays(job.output_estimate)))
        } else if job.kind == k.shade {
            Some(((k.shade, None), rays(last_size())))
        } else if job.kind == k.intersect || job.kind == k.shadow {
            let b = *self.block_of.get(job.inputs.first()?)?;
            Some(((job.kind, Some(b)), rays(last_size())))
        } else {
            None
        }
    }

    /// Rays per ray read into each queue, once learnt from a job of the queue: what the
    /// prior alone would say is not worth planning transfers for.
    fn learnt_row(&self, q: Queue) -> HashMap<Queue, f64> {
        self.rows.get(&q).map(|r| r.per_ray.clone()).unwrap_or_default()
    }

    /// Rays per ray read into each queue: learnt, or the surface-area prior.
    fn row(&self, q: Queue) -> HashMap<Queue, f64> {
        if let Some(r) = self.rows.get(&q) {
            return r.per_ray.clone();
        }
        let k = self.kinds;
        fn spread(kind: KindId, share: f64, over: &[(usize, f64)]) -> impl Iterator<Item = (Queue, f64)> + '_ {
            over.iter().map(move |&(j, w)| ((kind, Some(j)), share * w))
        }
        match q {
            (kind, Some(b)) if kind == k.intersect => {
                let mut row: HashMap<Queue, f64> = spread(k.intersect, 0.5, &self.neighbours[b]).collect();
                row.insert((k.shade, None), 0.5);
                row
            }
            (kind, Some(b)) if kind == k.shadow => spread(k.shadow, 0.5, &self.neighbours[b]).collect(),
            (kind, None) if kind == k.shade => spread(k.intersect, 0.7, &self.everywhere).chain(spread(k.shadow, 0.8, &self.everywhere)).collect(),
            _ => spread(k.intersect, 1.0, &self.everywhere).collect(),
        }
    }

    /// For a real ray job whose queue can be read: rays bound for each next block (of the
    /// same kind), scaled up from a sample; for a real shade job, hits by the block their
    /// point lies in (where the bounce and the shadow ray start).
    fn ahead(&self, job: &Job, data: &DataTable, read: ReadFn<'_>) -> Option<Ahead> {
        let k = self.kinds;
        if job.predicted || !(job.kind == k.intersect || job.kind == k.shadow || job.kind == k.shade) {
            return None;
        }
        let payload = read(*job.inputs.last()?)?;
        let mut count: HashMap<usize, f64> = HashMap::new();
        let mut settled = 0.0;
        let mut read_rays = 0usize;
        // `next(i)`: the block ray `i` goes to if this one does not stop it, or whether its
        // hit is final already.
        let mut tally = |n: usize, next: &dyn Fn(usize) -> Result<u16, bool>| {
            read_rays = n;
            let step = n.div_ceil(SAMPLE).max(1);
            let scale = n as f64 / n.div_ceil(step).max(1) as f64;
            for i in (0..n).step_by(step) {
                match next(i) {
                    Ok(b) => *count.entry(b as usize).or_default() += scale,
                    Err(true) => settled += scale,
                    Err(false) => {}
                }
            }
        };
        if job.kind == k.shade {
            let q = payload.downcast_ref::<Rays>()?;
            tally(q.len(), &|i| {
                let (o, d) = (q.origin[i], q.dir[i]);
                self.top.next(o + d * q.hit_t[i], -d, f32::INFINITY, None).map(|n| n.1).ok_or(false)
            });
        } else if job.kind == k.intersect {
            let q = payload.downcast_ref::<Rays>()?;
            tally(q.len(), &|i| {
                let t = q.hit_t[i];
                self.top.next(q.origin[i], q.dir[i], t, Some((q.at_entry[i], q.at_block[i]))).filter(|n| n.0 < t).map(|n| n.1).ok_or(t.is_finite())
            });
        } else {
            let q = payload.downcast_ref::<Shadows>()?;
            tally(q.len(), &|i| self.top.next(q.origin[i], q.dir[i], q.tmax[i], Some((q.at_entry[i], q.at_block[i]))).map(|n| n.1).ok_or(false));
        }
        let mut blocks: Vec<(usize, f64)> = count.into_iter().collect();
        blocks.sort_by_key(|x| x.0);
        let declared = self.queue_of(job, data)?.1;
        Some(Ahead { blocks, settled, weight: 1.0 }.scaled(if read_rays > 0 { declared / read_rays as f64 } else { 0.0 }))
    }

    fn go_on(&self, q: Queue) -> f64 {
        self.go_on.get(&q).map_or(GO_ON_PRIOR, |x| x.mean)
    }

    /// What `spawned` sent to each queue, in rays.
    fn actual(&self, spawned: &[Spawned]) -> HashMap<Queue, f64> {
        let k = self.kinds;
        let mut out: HashMap<Queue, f64> = HashMap::new();
        for s in spawned {
            let q = if s.kind == k.shade {
                (k.shade, None)
            } else if s.kind == k.intersect || s.kind == k.shadow {
                match s.existing.first().and_then(|d| self.block_of.get(d)) {
                    Some(&b) => (s.kind, Some(b)),
                    None => continue,
                }
            } else {
                continue;
            };
            *out.entry(q).or_default() += s.sizes.last().map_or(0.0, |b| b.0 as f64 / RAY_BYTES as f64);
        }
        out
    }

    fn prediction(&self, q: Queue, rays: f64) -> Prediction {
        let bytes = Bytes((rays * RAY_BYTES as f64).round() as u64);
        match q.1 {
            Some(b) => Prediction { kind: q.0, inputs: vec![self.block_ids[b]], sizes: vec![self.block_bytes[b], bytes] },
            None => Prediction { kind: q.0, inputs: vec![], sizes: vec![bytes] },
        }
    }

    /// The queue a prediction names and its predicted rays.
    fn predicted_queue(&self, p: &Prediction) -> Option<(Queue, f64)> {
        let rays = p.sizes.last()?.0 as f64 / RAY_BYTES as f64;
        match p.inputs.first() {
            Some(d) => Some(((p.kind, Some(*self.block_of.get(d)?)), rays)),
            None => Some(((p.kind, None), rays)),
        }
    }
}

impl Predictor for RayFlow {
    fn predict(&mut self, job: &Job, data: &DataTable, read: ReadFn<'_>) -> Vec<Prediction> {
        let mut m = self.0.lock();
        let Some((q, rays)) = m.queue_of(job, data) else { return Vec::new() };
        if !job.predicted {
            m.read_at_prediction.insert(job.id, rays);
        }
        let ahead = m.ahead(job, data, read);
        if let Some(a) = ahead.as_ref().filter(|a| a.weight > 0.0) {
            m.weight = a.weight;
        }
        let mut flow: Vec<(Queue, f64)> = match ahead {
            Some(Ahead { blocks: ahead, .. }) if q.0 == m.kinds.shade => {
                // Bounces and shadow rays per hit as learnt, placed where the hits are.
                let row = m.learnt_row(q);
                let per = |kind: KindId| row.iter().filter(|(c, _)| c.0 == kind).map(|x| x.1).sum::<f64>();
                let (k, total) = (m.kinds, ahead.iter().map(|x| x.1).sum::<f64>().max(1.0));
                let (bounce, shadow) = (per(k.intersect) * rays / total, per(k.shadow) * rays / total);
                let mut f: Vec<(Queue, f64)> =
                    row.into_iter().filter(|(c, _)| c.0 != k.intersect && c.0 != k.shadow).map(|(c, p)| (c, p * rays)).collect();
                for (b, n) in ahead {
                    f.push(((k.intersect, Some(b)), bounce * n));
                    f.push(((k.shadow, Some(b)), shadow * n));
                }
                f
            }
            Some(Ahead { blocks, settled, .. }) => {
                m.ahead_at_prediction.insert(job.id, (blocks.iter().map(|x| x.1).sum(), settled));
                let go = m.go_on(q);
                let k = m.kinds;
                let mut f: Vec<(Queue, f64)> = Vec::new();
                if q.0 == k.intersect {
                    // Settled hits are shaded for sure; of the others, the learnt share.
                    let open = (rays - settled).max(0.0);
                    f.push(((k.shade, None), settled + m.hit_here.get(&q).map_or(0.0, |x| x.mean) * open));
                }
                f.extend(blocks.into_iter().map(|(b, n)| ((q.0, Some(b)), go * n)));
                f
            }
            None => m.row(q).into_iter().map(|(c, per)| (c, per * rays)).collect(),
        };
        let weight = m.weight.max(1.0);
        flow.retain(|&(_, r)| r >= MIN_RAYS && r >= MIN_SHARE * rays && 1.0 - (-r / weight).exp() >= MIN_LIKELIHOOD);
        flow.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        flow.into_iter().map(|(c, r)| m.prediction(c, r)).collect()
    }

    fn observe(&mut self, job: &Job, spawned: &[Spawned], predicted: &[Prediction], data: &DataTable) {
        let mut m = self.0.lock();
        let Some((q, rays)) = m.queue_of(job, data) else { return };
        if rays <= 0.0 {
            return;
        }
        let actual = m.actual(spawned);
        let then = m.read_at_prediction.remove(&job.id);
        if let Some((ahead, settled)) = m.ahead_at_prediction.remove(&job.id) {
            // The queue may have grown by merging since: compare shares, not counts.
            let growth = then.filter(|&t| t > 0.0).map_or(1.0, |t| rays / t);
            let open = (rays - settled * growth).max(0.0);
            if q.0 == m.kinds.intersect && open > 0.0 {
                let shaded = actual.get(&(m.kinds.shade, None)).copied().unwrap_or(0.0);
                m.hit_here.entry(q).or_default().add(((shaded - settled * growth) / open).clamp(0.0, 1.0));
            }
            let grown = ahead * growth;
            if grown > 0.0 {
                let went: f64 = actual.iter().filter(|(c, _)| c.0 == q.0).map(|x| x.1).sum();
                m.go_on.entry(q).or_default().add((went / grown).min(1.0));
            }
        }
        if !predicted.is_empty() {
            let scale = then.filter(|&t| t > 0.0).map_or(1.0, |t| rays / t);
            let mut p: HashMap<Queue, f64> = HashMap::new();
            for pr in predicted {
                if let Some((pq, r)) = m.predicted_queue(pr) {
                    *p.entry(pq).or_default() += r * scale;
                }
            }
            let s = &mut m.stats;
            s.jobs_checked += 1;
            s.predicted_rays += p.values().sum::<f64>().round() as u64;
            s.actual_rays += actual.values().sum::<f64>().round() as u64;
            for (k, &a) in &actual {
                let pk = p.get(k).copied().unwrap_or(0.0);
                s.matched_rays += pk.min(a);
                s.union_rays += pk.max(a);
            }
            for (k, &pk) in &p {
                if !actual.contains_key(k) {
                    s.union_rays += pk;
                }
            }
        }
        let row = m.rows.entry(q).or_default();
        row.jobs += 1;
        let w = (1.0 / row.jobs as f64).max(RATE);
        for v in row.per_ray.values_mut() {
            *v *= 1.0 - w;
        }
        for (k, a) in actual {
            *row.per_ray.entry(k).or_default() += w * a / rays;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds() -> Kinds {
        Kinds {
            image_request: KindId(0),
            generate: KindId(1),
            intersect: KindId(2),
            shade: KindId(3),
            shadow: KindId(4),
            accumulate: KindId(5),
            flush: KindId(6),
            compose: KindId(7),
            path: KindId(8),
        }
    }

    /// Three unit blocks in a row along x; the middle one touches both others.
    fn flow() -> RayFlow {
        let b = |x: f32| (Vec3::new(x, 0.0, 0.0), Vec3::new(x + 1.0, 1.0, 1.0));
        RayFlow::new(&[b(0.0), b(1.0), b(2.0)], &[DataId(10), DataId(11), DataId(12)], &[Bytes(1000); 3], kinds())
    }

    fn job(kind: KindId, block: Option<u32>, rays: u64) -> Job {
        Job {
            id: JobId(0),
            kind,
            inputs: block.map(|b| vec![DataId(10 + b)]).unwrap_or_default(),
            after: vec![],
            output_estimate: Bytes::ZERO,
            size_hint: Some(vec![Bytes(rays * RAY_BYTES)]),
            parent: None,
            predicted: true,
            enqueued: Seconds::ZERO,
            state: kairos_runtime::job::JobState::Queued,
        }
    }

    fn spawned(kind: KindId, block: Option<u32>, rays: u64) -> Spawned {
        Spawned { kind, existing: block.map(|b| vec![DataId(10 + b)]).unwrap_or_default(), sizes: vec![Bytes(rays * RAY_BYTES)] }
    }

    fn rays_to(p: &[Prediction], kind: KindId, block: Option<u32>) -> f64 {
        p.iter()
            .filter(|x| x.kind == kind && x.inputs.first().copied() == block.map(|b| DataId(10 + b)))
            .map(|x| x.sizes.last().unwrap().0 as f64 / RAY_BYTES as f64)
            .sum()
    }

    #[test]
    fn the_prior_sends_rays_to_neighbours_by_surface_area() {
        let (mut f, k, data) = (flow(), kinds(), DataTable::default());
        let p = f.predict(&job(k.intersect, Some(1), 1000), &data, &|_| None);
        assert_eq!(rays_to(&p, k.shade, None), 500.0);
        assert_eq!(rays_to(&p, k.intersect, Some(0)), 250.0);
        assert_eq!(rays_to(&p, k.intersect, Some(2)), 250.0);
        assert_eq!(rays_to(&p, k.intersect, Some(1)), 0.0, "rays leaving a block do not re-enter it");
    }

    #[test]
    fn a_steady_flow_is_learnt_exactly_and_scored() {
        let (mut f, k, data) = (flow(), kinds(), DataTable::default());
        let real = [spawned(k.shade, None, 600), spawned(k.intersect, Some(1), 400), spawned(k.accumulate, None, 3)];
        for _ in 0..5 {
            let predicted = f.predict(&job(k.intersect, Some(0), 1000), &data, &|_| None);
            f.observe(&job(k.intersect, Some(0), 1000), &real, &predicted, &data);
        }
        let p = f.predict(&job(k.intersect, Some(0), 2000), &data, &|_| None);
        assert!((rays_to(&p, k.shade, None) - 1200.0).abs() < 1e-6);
        assert!((rays_to(&p, k.intersect, Some(1)) - 800.0).abs() < 1e-6);
        let r = f.report();
        assert_eq!(r.jobs_checked, 5);
        assert!((r.alpha[0] - 0.6).abs() < 1e-9 && r.alpha[1] == -1.0, "{:?}", r.alpha);
        // The first check used the prior (500 to shade, all 500 others to block 1): 900 of
        // 1100; the four after it were exact.
        let want = (900.0 + 4.0 * 1000.0) / (1100.0 + 4.0 * 1000.0);
        assert!((r.ray_accuracy - want).abs() < 1e-9, "{} vs {want}", r.ray_accuracy);
    }

    fn ray(x: f32, hit_t: f32) -> crate::render::queues::PathRay {
        crate::render::queues::PathRay {
            client: 0,
            pixel: 0,
            sample: 0,
            depth: 1,
            origin: Vec3::new(x, 0.5, 0.5),
            dir: Vec3::X,
            throughput: Vec3::ONE,
            bsdf_pdf: 0.0,
            at_entry: 0.0,
            at_block: 0,
            hit_t,
            hit_normal: Vec3::Z,
            hit_material: 0,
            tokens: 1,
        }
    }

    /// An intersect job in block 0 whose six rays stand for 600: `bound` of them head
    /// along +x for block 1, the others' hits are final.
    fn heading_on(bound: usize) -> (Job, impl Fn(DataId) -> Option<Payload>) {
        let k = kinds();
        let mut q = Rays::with_capacity(6);
        for i in 0..6 {
            q.push(ray(0.5, if i < bound { f32::INFINITY } else { 0.2 }));
        }
        let queue: Payload = Arc::new(q);
        let read = move |x: DataId| (x == DataId(20)).then(|| queue.clone());
        let mut real = job(k.intersect, Some(0), 600);
        real.inputs.push(DataId(20));
        real.size_hint = Some(vec![Bytes(1000), Bytes(600 * RAY_BYTES)]);
        real.predicted = false;
        (real, read)
    }

    #[test]
    fn a_job_less_likely_to_happen_than_not_is_not_predicted() {
        let (k, data) = (kinds(), DataTable::default());
        // One real ray bound on, going on with the prior's even chance: 50 declared rays
        // expected, enough work, but half a real ray, so block 1 gets none with
        // probability e^-0.5 > 1/2.
        let (real, read) = heading_on(1);
        let p = flow().predict(&real, &data, &read);
        assert_eq!(rays_to(&p, k.intersect, Some(1)), 0.0, "{p:?}");
        assert_eq!(rays_to(&p, k.shade, None), 500.0, "settled hits are shaded for sure");
        // Two bound on: one real ray expected, so block 1 gets one with probability 1 - e^-1.
        let (real, read) = heading_on(2);
        let p = flow().predict(&real, &data, &read);
        assert_eq!(rays_to(&p, k.intersect, Some(1)), GO_ON_PRIOR * 200.0, "{p:?}");
    }

    #[test]
    fn a_real_queue_is_followed_to_the_blocks_its_rays_go_to() {
        let (mut f, k, data) = (flow(), kinds(), DataTable::default());
        // In block 0: four rays bound along +x for block 1, two whose hit is final here.
        let (real, read) = heading_on(4);
        let p = f.predict(&real, &data, &read);
        assert_eq!(rays_to(&p, k.intersect, Some(1)), GO_ON_PRIOR * 400.0);
        assert_eq!(rays_to(&p, k.intersect, Some(2)), 0.0, "no ray of the queue is bound for block 2");
        assert_eq!(rays_to(&p, k.shade, None), 200.0, "the settled hits, and nothing learnt of the others yet");
        // Three in four of the rays bound on went on; one in four hit here.
        let spawned = [spawned(k.intersect, Some(1), 300), spawned(k.shade, None, 300)];
        f.observe(&real, &spawned, &p, &data);
        let p = f.predict(&real, &data, &read);
        assert!((rays_to(&p, k.intersect, Some(1)) - 300.0).abs() < 1e-9, "{p:?}");
        assert!((rays_to(&p, k.shade, None) - 300.0).abs() < 1e-9, "{p:?}");
    }
}
