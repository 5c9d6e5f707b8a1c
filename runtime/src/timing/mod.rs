//! The linear timing model of the paper (Eq. 1 and 2):
//! `T_trans(c, w) = lat(c) + |w| / bw(c)` and `T_exec(d, j, W) = setup(d, j) + Σ rate_i(d, j)·|w_i|`.
//!
//! Constants start from the spec (or the job kind's defaults), are refit online by robust
//! least squares from what the executor measured, and every prediction is compared with
//! the measurement it was made for, so a report can say how wrong the model was.
//!
//! Devices of one class share constants (few samples go a long way); each device also
//! carries a factor, the median of its recent measured/predicted ratios, so one device that
//! is slower than its class (throttled, shared, failing) is planned as it really runs.

pub mod fit;

pub use crate::dcg::ChannelParams;
use crate::dcg::Dcg;
use crate::ids::{ChanId, ClassId, DataId, DevId, KindId};
use crate::units::{Bytes, BytesPerSec, Seconds};
use fit::Sample;
use serde::Serialize;
use std::collections::{HashMap, VecDeque};

/// `T_exec = setup + Σ per_byte[i] · |w_i| + Σ per_sqrt_byte[i] · √|w_i|`, in seconds;
/// missing entries count 0.
///
/// The square-root terms are Eq. 2 widened where the data asks for it: a kernel whose
/// working set warms in cache over a batch (a block's BVH under a queue of rays) costs less
/// per byte the more bytes it is given. Calibration fits them only where they explain the
/// measurements clearly better than the line; specs and planners without them are linear.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExecParams {
    pub setup: Seconds,
    pub per_byte: Vec<f64>,
    pub per_sqrt_byte: Vec<f64>,
}

impl ExecParams {
    /// Eq. 2 as the paper has it: a setup and a rate per input.
    pub fn linear(setup: Seconds, per_byte: Vec<f64>) -> ExecParams {
        ExecParams { setup, per_byte, per_sqrt_byte: Vec::new() }
    }

    pub fn time(&self, sizes: &[Bytes]) -> Seconds {
        let var: f64 = self.per_byte.iter().zip(sizes).map(|(k, s)| k * s.as_f64()).sum();
        let sub: f64 = self.per_sqrt_byte.iter().zip(sizes).map(|(k, s)| k * s.as_f64().sqrt()).sum();
        Seconds(self.setup.0 + var + sub)
    }

    /// Whether no square-root term is set (Eq. 2 as the paper has it).
    pub fn is_linear(&self) -> bool {
        self.per_sqrt_byte.iter().all(|&k| k == 0.0)
    }

    /// `[setup, per_byte × dims]`, then `per_sqrt_byte × dims` when `terms` has them: the
    /// coefficients over [`Terms::features`].
    fn coef(&self, dims: usize, terms: Terms) -> Vec<f64> {
        let mut c = vec![self.setup.0];
        c.extend((0..dims).map(|i| self.per_byte.get(i).copied().unwrap_or(0.0)));
        if terms == Terms::WithSqrt {
            c.extend((0..dims).map(|i| self.per_sqrt_byte.get(i).copied().unwrap_or(0.0)));
        }
        c
    }

    /// The inverse of `coef` for `dims` inputs.
    pub(crate) fn from_coef(c: &[f64], dims: usize) -> ExecParams {
        let per_sqrt_byte = if c.len() > dims + 1 { c[dims + 1..].to_vec() } else { Vec::new() };
        ExecParams { setup: Seconds(c[0]), per_byte: c[1..=dims.min(c.len() - 1)].to_vec(), per_sqrt_byte }
    }

    /// Every constant times `k`.
    pub fn scaled(&self, k: f64) -> ExecParams {
        ExecParams {
            setup: self.setup * k,
            per_byte: self.per_byte.iter().map(|v| v * k).collect(),
            per_sqrt_byte: self.per_sqrt_byte.iter().map(|v| v * k).collect(),
        }
    }
}

/// Which terms an exec fit has: Eq. 2's line, or the line and a square root per input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terms {
    Linear,
    WithSqrt,
}

impl Terms {
    /// The regressors of input sizes `x` for a fit with these terms.
    pub fn features(self, x: &[f64]) -> Vec<f64> {
        let mut f = x.to_vec();
        if self == Terms::WithSqrt {
            f.extend(x.iter().map(|v| v.max(0.0).sqrt()));
        }
        f
    }

    pub(crate) fn of(p: &ExecParams) -> Terms {
        if p.is_linear() { Terms::Linear } else { Terms::WithSqrt }
    }
}

/// How far the model's predictions were from what happened.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ModelError {
    pub samples: usize,
    /// Median of |predicted − measured| / measured.
    pub median_rel_error: f64,
    pub p90_rel_error: f64,
    /// The same per job kind (by name) and for transfers (`"transfer"`).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub by_kind: std::collections::BTreeMap<String, ModelError>,
}

/// Recent relative errors of one set of predictions.
#[derive(Debug, Clone, Default)]
struct Scores {
    rel: VecDeque<f64>,
    observed: usize,
}

impl Scores {
    fn push(&mut self, predicted: Seconds, actual: Seconds) {
        if actual.0 > 0.0 {
            if self.rel.len() == KEEP_ERRORS {
                self.rel.pop_front();
            }
            self.rel.push_back(((predicted.0 - actual.0) / actual.0).abs());
        }
        self.observed += 1;
    }
    fn error(&self) -> ModelError {
        let mut e: Vec<f64> = self.rel.iter().copied().collect();
        let (med, p90) = fit::median_and_p90(&mut e);
        ModelError { samples: self.observed, median_rel_error: med, p90_rel_error: p90, by_kind: Default::default() }
    }
}

/// Recent measured / predicted ratios of one device, or of one kind on one block, and the
/// median of them (what planning multiplies by).
#[derive(Debug, Clone, Default)]
struct Ratios {
    recent: VecDeque<f64>,
    median: Option<f64>,
}

impl Ratios {
    fn push(&mut self, r: f64) -> f64 {
        if self.recent.len() == KEEP_RATIOS {
            self.recent.pop_front();
        }
        self.recent.push_back(r);
        let m = fit::median(&mut self.recent.iter().copied().collect::<Vec<_>>());
        self.median = Some(m);
        m
    }
}

/// One (kind, block)'s recent ratios and the factor planning multiplies by.
#[derive(Debug, Clone)]
struct BlockCost {
    ratios: Ratios,
    factor: f64,
}

impl Default for BlockCost {
    fn default() -> Self {
        BlockCost { ratios: Ratios::default(), factor: 1.0 }
    }
}

impl BlockCost {
    fn push(&mut self, r: f64) {
        let mine = self.ratios.push(r);
        // Until a few jobs have run, and within the dead band, a block runs as its kind
        // does: no evidence, and a factor of 0.999 would only reorder ties the planner had
        // right.
        self.factor = if self.ratios.recent.len() < DATA_MIN_JOBS || mine.ln().abs() < DATA_DEAD_BAND { 1.0 } else { mine.clamp(1e-3, 1e3) };
    }
}

/// How far online refits may move a channel's latency or bandwidth from the spec's.
pub const CHANNEL_BOUND: f64 = 4.0;

/// How far online refits may move an exec constant from its prior (the spec's, or
/// calibration's): wider than [`CHANNEL_BOUND`], since a class's real speed is known less
/// well than a link's rate, and how one device differs from its class is kept apart (its
/// device factor).
pub const EXEC_BOUND: f64 = 16.0;

const KEEP_SAMPLES: usize = 128;
const REFIT_EVERY: usize = 4;
const KEEP_ERRORS: usize = 4096;
const KEEP_RATIOS: usize = 16;
/// Jobs of a kind on a block before its factor counts (one odd job must not set it).
const DATA_MIN_JOBS: usize = 4;
/// |ln factor| under which a block's factor is taken as 1.
const DATA_DEAD_BAND: f64 = 0.05;

#[derive(Debug, Clone)]
struct Learned<P> {
    prior: P,
    current: P,
    samples: VecDeque<Sample>,
    since_fit: usize,
}

impl<P: Clone> Learned<P> {
    fn new(p: P) -> Self {
        Learned { prior: p.clone(), current: p, samples: VecDeque::new(), since_fit: 0 }
    }
    fn push(&mut self, s: Sample) -> bool {
        if self.samples.len() == KEEP_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
        self.since_fit += 1;
        if self.since_fit >= REFIT_EVERY || self.samples.len() <= REFIT_EVERY {
            self.since_fit = 0;
            true
        } else {
            false
        }
    }
}

/// Refits `coef` from samples; where they cannot determine every constant, the prior is
/// scaled by the median ratio measured/predicted instead.
fn refit(v: &[Sample], prior: &[f64]) -> Vec<f64> {
    if let Some(c) = fit::robust_fit(v, prior.len() - 1)
        && c.iter().all(|x| x.is_finite())
        && fit::predict(&c, &v[0].x.iter().map(|_| 0.0).collect::<Vec<_>>()) >= 0.0
    {
        // A fit that explains the data worse than the scaled prior is not taken.
        let scaled = scale_prior(v, prior);
        if median_rel_err(v, &c) <= median_rel_err(v, &scaled) * 1.05 {
            return c;
        }
        return scaled;
    }
    scale_prior(v, prior)
}

/// Refits an exec model's coefficients (over [`Terms::features`]) within what the samples
/// support. A term the prior lacks stays out. A term whose feature does not vary by 2× over
/// the samples, or whose share of the time is lost in the setup (under a quarter of it at
/// the largest sample, by the prior), keeps its prior value: it cannot be told apart from
/// the setup there, and a fit would trade one for the other. (Before, the first CPU
/// intersect jobs, all small, fitted a per-ray cost of nearly zero, and a 403 MB queue was
/// planned at 0.6 ms on a CPU thread that then took 8.4 s over it.) Every constant stays
/// within [`EXEC_BOUND`] of its prior either way.
fn refit_exec(samples: &VecDeque<Sample>, prior: &[f64]) -> Vec<f64> {
    let v: Vec<Sample> = samples.iter().cloned().collect();
    let n = prior.len() - 1;
    let free: Vec<usize> = (0..n)
        .filter(|&i| {
            let (lo, hi) = v.iter().map(|s| s.x[i]).fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
            prior[i + 1] > 0.0 && hi >= 2.0 * lo && hi * prior[i + 1] >= 0.25 * prior[0]
        })
        .collect();
    let fixed = |s: &Sample| (0..n).filter(|i| !free.contains(i)).map(|i| prior[i + 1] * s.x[i]).sum::<f64>();
    let reduced: Vec<Sample> = v.iter().map(|s| Sample { x: free.iter().map(|&i| s.x[i]).collect(), y: s.y - fixed(s) }).collect();
    let mut c = prior.to_vec();
    if free.is_empty() {
        c = scale_prior(&v, prior);
    } else {
        let reduced_prior: Vec<f64> = std::iter::once(prior[0]).chain(free.iter().map(|&i| prior[i + 1])).collect();
        let k = refit(&reduced, &reduced_prior);
        c[0] = k[0];
        for (j, &i) in free.iter().enumerate() {
            c[i + 1] = k[j + 1];
        }
    }
    for (ci, &p) in c.iter_mut().zip(prior) {
        if p > 0.0 {
            *ci = ci.clamp(p / EXEC_BOUND, p * EXEC_BOUND);
        }
    }
    c
}

fn scale_prior(v: &[Sample], prior: &[f64]) -> Vec<f64> {
    let mut ratios: Vec<f64> = v
        .iter()
        .filter_map(|s| {
            let p = fit::predict(prior, &s.x);
            (p > 0.0 && s.y.is_finite()).then(|| s.y / p)
        })
        .collect();
    if ratios.is_empty() {
        return prior.to_vec();
    }
    let k = fit::median(&mut ratios);
    prior.iter().map(|c| c * k).collect()
}

fn median_rel_err(v: &[Sample], c: &[f64]) -> f64 {
    fit::median(&mut fit::rel_errors(v, c))
}

fn next_stamp() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The planning model: what schedulers believe about times.
#[derive(Debug, Clone)]
pub struct TimingModel {
    exec: HashMap<(ClassId, KindId), Learned<ExecParams>>,
    kind_defaults: Vec<ExecParams>,
    channels: Vec<Learned<ChannelParams>>,
    /// Stamps the channel constants: unique to each state of them across all models, so a
    /// planner may keep what it derived from them while the stamp is the same.
    channel_stamp: u64,
    scores: Scores,
    kind_scores: Vec<Scores>,
    transfer_scores: Scores,
    /// Per compute device: recent measured / class-predicted ratios and their median.
    dev_ratios: Vec<Ratios>,
    dev_factor: Vec<f64>,
    /// Per compute device: recent measured / planned ratios (class, device factor) of jobs
    /// that have a block, what a block's jobs are compared with.
    dev_resid: Vec<Ratios>,
    /// Per (job kind, block): how its jobs ran against the class and device prediction. Jobs
    /// of one size differ by 2–3× between blocks (how a block's geometry meets the rays),
    /// which no function of the input sizes can see; the median ratio of each block's recent
    /// jobs can, each relative to its device's recent jobs.
    blocks: HashMap<(KindId, DataId), BlockCost>,
    /// Whether measurements update the constants (they are always scored).
    pub learn: bool,
}

impl TimingModel {
    /// Channel constants from the DCG; exec constants from the given entries, falling back
    /// to each job kind's defaults (`kind_defaults[kind]`).
    pub fn new(dcg: &Dcg, kind_defaults: Vec<ExecParams>) -> TimingModel {
        TimingModel {
            exec: HashMap::new(),
            kind_scores: vec![Scores::default(); kind_defaults.len()],
            kind_defaults,
            channels: dcg.channels().iter().map(|c| Learned::new(c.params)).collect(),
            channel_stamp: next_stamp(),
            scores: Scores::default(),
            transfer_scores: Scores::default(),
            dev_ratios: vec![Ratios::default(); dcg.computes().len()],
            dev_factor: vec![1.0; dcg.computes().len()],
            dev_resid: vec![Ratios::default(); dcg.computes().len()],
            blocks: HashMap::new(),
            learn: true,
        }
    }

    pub fn set_exec(&mut self, class: ClassId, kind: KindId, p: ExecParams) {
        self.exec.insert((class, kind), Learned::new(p));
    }

    pub fn set_channel(&mut self, c: ChanId, p: ChannelParams) {
        self.channels[c.index()] = Learned::new(p);
        self.channel_stamp = next_stamp();
    }

    pub fn exec_params(&self, class: ClassId, kind: KindId) -> &ExecParams {
        match self.exec.get(&(class, kind)) {
            Some(l) => &l.current,
            None => &self.kind_defaults[kind.index()],
        }
    }

    pub fn exec_time(&self, class: ClassId, kind: KindId, sizes: &[Bytes]) -> Seconds {
        self.exec_params(class, kind).time(sizes)
    }

    /// Planned time on device `d` (of class `class`) of a job on block `data` (its
    /// replicable input, if any): the class's constants times the device's and the block's
    /// factors.
    pub fn exec_time_on(&self, d: DevId, class: ClassId, kind: KindId, data: Option<DataId>, sizes: &[Bytes]) -> Seconds {
        self.exec_time(class, kind, sizes) * (self.dev_factor[d.index()] * self.data_factor(kind, data))
    }

    /// How much slower (>1) or faster than its class device `d` has been running.
    pub fn device_factor(&self, d: DevId) -> f64 {
        self.dev_factor[d.index()]
    }

    /// How much slower (>1) or faster than the kind's median block jobs of `kind` on block
    /// `data` have been running (1 where none has been measured).
    pub fn data_factor(&self, kind: KindId, data: Option<DataId>) -> f64 {
        data.and_then(|x| self.blocks.get(&(kind, x))).map_or(1.0, |b| b.factor)
    }

    pub fn channel(&self, c: ChanId) -> ChannelParams {
        self.channels[c.index()].current
    }

    pub fn transfer_time(&self, c: ChanId, size: Bytes) -> Seconds {
        self.channels[c.index()].current.time(size)
    }

    fn score(&mut self, kind: Option<KindId>, predicted: Seconds, actual: Seconds) {
        self.scores.push(predicted, actual);
        match kind {
            Some(k) => {
                if self.kind_scores.len() <= k.index() {
                    self.kind_scores.resize(k.index() + 1, Scores::default());
                }
                self.kind_scores[k.index()].push(predicted, actual)
            }
            None => self.transfer_scores.push(predicted, actual),
        }
    }

    /// Records an E-job of `kind` on block `data` (its replicable input, if any) measured on
    /// device `d`, predicted as `exec_time_on` plans it, and, when learning, updates
    /// the device's and the block's factors and refits the class from the measurement with
    /// both taken out.
    pub fn observe_exec_on(&mut self, d: DevId, class: ClassId, kind: KindId, data: Option<DataId>, sizes: &[Bytes], actual: Seconds) {
        let class_pred = self.exec_time(class, kind, sizes);
        let data_f = self.data_factor(kind, data);
        let predicted = class_pred * (self.dev_factor[d.index()] * data_f);
        self.score(Some(kind), predicted, actual);
        if !self.learn {
            return;
        }
        if class_pred.0 > 0.0 && actual.0 > 0.0 {
            // The class fit absorbs what all its devices share; the factor keeps only how
            // this device differs from the class's median device. Blocks likewise.
            let mine = self.dev_ratios[d.index()].push(actual.0 / (class_pred.0 * data_f));
            let mut all: Vec<f64> = self.dev_ratios.iter().filter_map(|r| r.median).collect();
            let typical = fit::median(&mut all).max(f64::MIN_POSITIVE);
            self.dev_factor[d.index()] = (mine / typical).clamp(1e-3, 1e3);
            if let Some(x) = data {
                // Against what this device's other recent jobs did, so neither a class refit
                // still moving nor a device changing speed shows up as a block's own cost.
                let ratio = actual.0 / (class_pred.0 * self.dev_factor[d.index()]);
                let typical = self.dev_resid[d.index()].push(ratio).max(f64::MIN_POSITIVE);
                self.blocks.entry((kind, x)).or_default().push(ratio / typical);
            }
        }
        let normalised = actual * (1.0 / (self.dev_factor[d.index()] * self.data_factor(kind, data)));
        self.learn_exec(class, kind, sizes, normalised);
    }

    /// Records a measured E-job of a class and, when learning, refits that (class, kind).
    pub fn observe_exec(&mut self, class: ClassId, kind: KindId, sizes: &[Bytes], actual: Seconds) {
        let predicted = self.exec_time(class, kind, sizes);
        self.score(Some(kind), predicted, actual);
        if self.learn {
            self.learn_exec(class, kind, sizes, actual);
        }
    }

    fn learn_exec(&mut self, class: ClassId, kind: KindId, sizes: &[Bytes], actual: Seconds) {
        let default = self.kind_defaults[kind.index()].clone();
        let l = self.exec.entry((class, kind)).or_insert_with(|| Learned::new(default));
        let x: Vec<f64> = sizes.iter().map(|s| s.as_f64()).collect();
        let dims = x.len();
        // The refit keeps the terms its prior has: the spec (or calibration) chose them.
        let terms = Terms::of(&l.prior);
        if l.push(Sample { x: terms.features(&x), y: actual.0 }) {
            let c = refit_exec(&l.samples, &l.prior.coef(dims, terms));
            l.current = ExecParams::from_coef(&c, dims);
        }
    }

    /// Records a measured T-job and, when learning, refits that channel.
    ///
    /// The refit stays within what the evidence supports: latency and bandwidth are fitted
    /// apart only when the samples' sizes differ enough and their size term is not lost in
    /// the latency (else the prior is scaled as a whole), and neither ever leaves
    /// [`CHANNEL_BOUND`] times the spec's figure either way, so a few small early transfers
    /// cannot make a 100 Mb link look a hundred times faster than it is.
    pub fn observe_transfer(&mut self, c: ChanId, size: Bytes, actual: Seconds) {
        let predicted = self.transfer_time(c, size);
        self.score(None, predicted, actual);
        if !self.learn {
            return;
        }
        let l = &mut self.channels[c.index()];
        if l.push(Sample { x: vec![size.as_f64()], y: actual.0 }) {
            let (lat0, bw0) = (l.prior.latency.0, l.prior.bandwidth.0);
            let prior = [lat0, 1.0 / bw0];
            let sizes = l.samples.iter().map(|s| s.x[0]);
            let (lo, hi) = sizes.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
            let identifiable = hi >= 2.0 * lo && hi / bw0 >= 0.25 * lat0;
            let v: Vec<Sample> = l.samples.iter().cloned().collect();
            let k = if identifiable { refit(&v, &prior) } else { scale_prior(&v, &prior) };
            let bw = if k[1] > 0.0 { 1.0 / k[1] } else { bw0 };
            let fitted = ChannelParams {
                latency: Seconds(k[0].clamp(lat0 / CHANNEL_BOUND, lat0 * CHANNEL_BOUND)),
                bandwidth: BytesPerSec(bw.clamp(bw0 / CHANNEL_BOUND, bw0 * CHANNEL_BOUND)),
            };
            if fitted != l.current {
                l.current = fitted;
                self.channel_stamp = next_stamp();
            }
        }
    }

    /// All predictions scored so far; `by_kind` is filled by [`TimingModel::error_by_kind`].
    pub fn error(&self) -> ModelError {
        self.scores.error()
    }

    /// [`TimingModel::error`] with each kind's (named by `names[kind]`) and the transfers'.
    pub fn error_by_kind(&self, names: &[String]) -> ModelError {
        let mut e = self.scores.error();
        for (k, s) in self.kind_scores.iter().enumerate() {
            if s.observed > 0 {
                e.by_kind.insert(names.get(k).cloned().unwrap_or_else(|| format!("kind {k}")), s.error());
            }
        }
        if self.transfer_scores.observed > 0 {
            e.by_kind.insert("transfer".into(), self.transfer_scores.error());
        }
        e
    }

    /// A copy whose every constant is multiplied by `k`: how far off a planning model is
    /// allowed to be in the stability experiments.
    pub fn scaled(&self, k: f64) -> TimingModel {
        let mut m = self.clone();
        for l in m.exec.values_mut() {
            l.current = l.current.scaled(k);
            l.prior = l.prior.scaled(k);
        }
        m.kind_defaults = m.kind_defaults.iter().map(|p| p.scaled(k)).collect();
        for l in &mut m.channels {
            let p = ChannelParams { latency: l.current.latency * k, bandwidth: BytesPerSec(l.current.bandwidth.0 / k) };
            *l = Learned::new(p);
        }
        m.channel_stamp = next_stamp();
        m
    }

    /// The stamp of the channel constants: while it is the same, so are they.
    pub fn channel_stamp(&self) -> u64 {
        self.channel_stamp
    }
}
