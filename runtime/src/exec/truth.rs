//! The ground-truth hardware model of the virtual clock: how long things really take on the
//! simulated cluster. The work itself is done for real; only durations come from here.
//!
//! - E-jobs: the spec's `[truth]` exec constants (else the planning constants), times the
//!   `scale` factors that match the device, times log-normal noise with mean 1.
//! - T-jobs: latency, then the bytes flow at the channel's rate, except that transfers sharing
//!   a link (one direction of a NIC) share its bandwidth equally while they overlap, so a NIC
//!   never carries more than its rate in total.

use crate::dcg::{ChanId, ClassId, Dcg, DevId};
use crate::job::KindId;
use crate::rng;
use crate::spec::ClusterSpec;
use crate::timing::ExecParams;
use crate::units::{Bytes, Seconds};
use std::collections::HashMap;

/// A change to the ground truth at a moment of a virtual-clock run.
#[derive(Clone, Debug)]
pub enum Fault {
    /// Devices whose name starts with `prefix` take `factor` times as long from then on.
    SlowDevice { prefix: String, factor: f64 },
    /// Channels whose name starts with `prefix` take `factor` times as long from then on.
    SlowChannel { prefix: String, factor: f64 },
}

#[derive(Debug, Clone)]
pub struct Truth {
    exec: HashMap<(ClassId, KindId), ExecParams>,
    kind_defaults: Vec<ExecParams>,
    dev_scale: Vec<f64>,
    chan_scale: Vec<f64>,
    noise: f64,
    seed: u64,
}

impl Truth {
    pub fn new(dcg: &Dcg, spec: Option<&ClusterSpec>, kind_names: &[String], kind_defaults: Vec<ExecParams>) -> Truth {
        let mut exec = HashMap::new();
        let mut dev_scale = vec![1.0; dcg.computes().len()];
        let mut chan_scale = vec![1.0; dcg.channels().len()];
        let (mut noise, mut seed) = (0.0, 0);
        if let Some(spec) = spec {
            let kind_of = |n: &str| kind_names.iter().position(|k| k == n).map(|i| KindId(i as u16));
            for (class, factor) in &spec.speeds {
                if let Some(c) = dcg.class_id(class) {
                    for (i, p) in kind_defaults.iter().enumerate() {
                        exec.insert((c, KindId(i as u16)), p.scaled(1.0 / factor));
                    }
                }
            }
            for e in spec.exec.iter().chain(spec.truth.exec.iter()) {
                if let (Some(c), Some(k)) = (dcg.class_id(&e.class), kind_of(&e.kind)) {
                    exec.insert((c, k), e.params.clone());
                }
            }
            for s in &spec.truth.scale {
                for (i, d) in dcg.computes().iter().enumerate() {
                    let by_class = s.class.as_deref().is_some_and(|c| c == dcg.class_name(d.class));
                    let by_name = s.device.as_deref().is_some_and(|p| d.name.starts_with(p));
                    if by_class || by_name {
                        dev_scale[i] *= s.factor;
                    }
                }
                if let Some(p) = &s.channel {
                    for (i, c) in dcg.channels().iter().enumerate() {
                        if c.name.starts_with(p.as_str()) {
                            chan_scale[i] *= s.factor;
                        }
                    }
                }
            }
            noise = spec.truth.noise;
            seed = spec.truth.seed;
        }
        Truth { exec, kind_defaults, dev_scale, chan_scale, noise, seed }
    }

    /// Multiplies the true time of device `d` by `k` (fault injection: a device slowing down).
    pub fn scale_device(&mut self, d: DevId, k: f64) {
        self.dev_scale[d.index()] *= k;
    }

    /// Multiplies the true time of channel `c` by `k` (a channel losing bandwidth).
    pub fn scale_channel(&mut self, c: ChanId, k: f64) {
        self.chan_scale[c.index()] *= k;
    }

    /// Log-normal with mean 1 and spread `noise`, keyed so it does not depend on call order.
    fn noise(&self, key: u64, salt: u64) -> f64 {
        if self.noise == 0.0 {
            return 1.0;
        }
        let z = rng::normal(rng::hash(&[self.seed, salt, key, 1]), rng::hash(&[self.seed, salt, key, 2]));
        (self.noise * z - 0.5 * self.noise * self.noise).exp()
    }

    pub fn exec_time(&self, dcg: &Dcg, d: DevId, kind: KindId, sizes: &[Bytes], key: u64) -> Seconds {
        let class = dcg.compute(d).class;
        let p = self.exec.get(&(class, kind)).unwrap_or(&self.kind_defaults[kind.index()]);
        p.time(sizes) * (self.dev_scale[d.index()] * self.noise(key, 0xE))
    }

    /// Latency of one transfer on `c`, and the channel's own rate for it.
    pub fn channel(&self, dcg: &Dcg, c: ChanId, key: u64) -> (Seconds, f64) {
        let p = dcg.channel(c).params;
        let k = self.chan_scale[c.index()] * self.noise(key, 0x7);
        (p.latency * k, p.bandwidth.0 / k)
    }
}

/// Transfers in flight on the virtual clock, with links shared fairly.
#[derive(Debug, Default)]
pub struct Fluid {
    flows: Vec<Flow>,
}

#[derive(Debug)]
struct Flow {
    transfer: u32,
    chan: ChanId,
    /// Until then the transfer pays latency; after, bytes flow.
    latency_until: Seconds,
    remaining: f64,
    rate_cap: f64,
}

impl Fluid {
    pub fn start(&mut self, transfer: u32, chan: ChanId, now: Seconds, latency: Seconds, rate: f64, size: Bytes) {
        self.flows.push(Flow { transfer, chan, latency_until: now + latency, remaining: size.as_f64(), rate_cap: rate });
    }

    pub fn is_empty(&self) -> bool {
        self.flows.is_empty()
    }

    fn rates(&self, dcg: &Dcg, now: Seconds) -> Vec<f64> {
        let mut on_link: HashMap<u32, usize> = HashMap::new();
        for f in &self.flows {
            if f.latency_until <= now {
                for l in &dcg.channel(f.chan).links {
                    *on_link.entry(l.0).or_default() += 1;
                }
            }
        }
        self.flows
            .iter()
            .map(|f| {
                if f.latency_until > now {
                    return 0.0;
                }
                let mut r = f.rate_cap;
                for l in &dcg.channel(f.chan).links {
                    r = r.min(dcg.links()[l.index()].bandwidth.0 / on_link[&l.0] as f64);
                }
                r
            })
            .collect()
    }

    /// When the next flow changes phase or finishes.
    pub fn next_event(&self, dcg: &Dcg, now: Seconds) -> Option<Seconds> {
        let rates = self.rates(dcg, now);
        self.flows
            .iter()
            .zip(rates)
            .map(|(f, r)| {
                if f.latency_until > now {
                    f.latency_until
                } else if f.remaining <= 0.0 {
                    now
                } else {
                    now + Seconds(f.remaining / r)
                }
            })
            .min()
    }

    /// Moves bytes from `now` to `to` (no phase change in between) and returns the
    /// transfers that finished.
    pub fn advance(&mut self, dcg: &Dcg, now: Seconds, to: Seconds) -> Vec<u32> {
        let rates = self.rates(dcg, now);
        let dt = (to - now).0;
        for (f, r) in self.flows.iter_mut().zip(rates) {
            if f.latency_until <= now {
                f.remaining -= r * dt;
            }
        }
        let mut done = Vec::new();
        self.flows.retain(|f| {
            // Fewer bytes left than a nanosecond carries are rounding.
            let finished = f.latency_until <= to && f.remaining <= 1e-9 * f.rate_cap;
            if finished {
                done.push(f.transfer);
            }
            !finished
        });
        done
    }
}
