//! The two clocks the executor runs on.
//!
//! - [`RealClock`]: work and time are real. E-jobs go to opened compute units, T-jobs to
//!   opened channel units; completions arrive on an event channel.
//! - [`VirtualClock`]: the work is still real (each kernel runs on this machine when its
//!   E-job starts), but durations come from the ground truth ([`Truth`]), and time advances
//!   from event to event. Planning time measured on the wall clock is charged to it.

use super::truth::{Fluid, Truth};
use crate::backend::{ChannelUnit, ComputeUnit, Event, TransferWork, Work};
use crate::data::Payload;
use crate::dcg::{ChanId, Dcg, DevId};
use crate::job_ctx::JobCtx;
use crate::units::{Bytes, Seconds};
use crossbeam::channel::Receiver;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

/// A finished task, as the executor consumes it.
#[derive(Debug)]
pub enum Done {
    Exec {
        exec: u32,
        ctx: JobCtx,
        result: Result<(), String>,
        started: Seconds,
        ended: Seconds,
    },
    Transfer {
        transfer: u32,
        payload: Result<Payload, String>,
        io_bytes: u64,
        started: Seconds,
        ended: Seconds,
    },
    /// Nothing finished; the clock reached a wake-up time the executor asked for.
    Wake,
}

pub trait Clock {
    fn now(&self) -> Seconds;
    /// Starts an E-job on device `d`. `sizes` are its input sizes (for the truth model).
    fn start_exec(&mut self, d: DevId, work: Work, sizes: &[Bytes]);
    /// Starts a T-job on channel `c`.
    fn start_transfer(&mut self, c: ChanId, work: TransferWork);
    /// Waits for the next completions (at least one, or a `Wake` at `wake`).
    fn wait(&mut self, wake: Option<Seconds>) -> Result<Vec<Done>, String>;
    /// Charges planning that took `wall` on this machine; returns the time work planned in
    /// it may start. Rounds are charged one after another (one planner), never overlapping.
    fn charge(&mut self, wall: Duration) -> Seconds;
    /// What planning that took `wall` here costs on this clock.
    fn planning_cost(&self, wall: Duration) -> Seconds {
        Seconds(wall.as_secs_f64())
    }
    /// When the planner is done with the rounds charged so far (now, or earlier, when idle).
    fn planner_free(&self) -> Seconds {
        self.now()
    }
    fn name(&self) -> &'static str;
    /// Applies a fault to the ground truth. Only the virtual clock can.
    fn inject(&mut self, _dcg: &Dcg, _fault: &crate::exec::truth::Fault) {}
}

pub struct RealClock {
    epoch: Instant,
    units: Vec<Box<dyn ComputeUnit>>,
    channels: Vec<Box<dyn ChannelUnit>>,
    events: Receiver<Event>,
    running: (Vec<Option<Instant>>, Vec<Option<Instant>>),
}

impl std::fmt::Debug for RealClock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RealClock").field("units", &self.units.len()).field("channels", &self.channels.len()).finish()
    }
}

impl RealClock {
    pub fn new(epoch: Instant, units: Vec<Box<dyn ComputeUnit>>, channels: Vec<Box<dyn ChannelUnit>>, events: Receiver<Event>) -> RealClock {
        let (nu, nc) = (units.len(), channels.len());
        RealClock { epoch, units, channels, events, running: (vec![None; nu], vec![None; nc]) }
    }
    fn secs(&self, t: Instant) -> Seconds {
        Seconds(t.saturating_duration_since(self.epoch).as_secs_f64())
    }
    fn convert(&self, e: Event) -> Done {
        match e {
            Event::Exec { exec, ctx, result, started, ended } => {
                Done::Exec { exec, ctx, result, started: self.secs(started), ended: self.secs(ended) }
            }
            Event::Transfer { transfer, payload, io_bytes, started, ended } => {
                Done::Transfer { transfer, payload, io_bytes, started: self.secs(started), ended: self.secs(ended) }
            }
        }
    }
}

impl Clock for RealClock {
    fn now(&self) -> Seconds {
        self.secs(Instant::now())
    }
    fn start_exec(&mut self, d: DevId, work: Work, _sizes: &[Bytes]) {
        self.running.0[d.index()] = Some(Instant::now());
        self.units[d.index()].submit(work);
    }
    fn start_transfer(&mut self, c: ChanId, work: TransferWork) {
        self.running.1[c.index()] = Some(Instant::now());
        self.channels[c.index()].submit(work);
    }
    fn wait(&mut self, wake: Option<Seconds>) -> Result<Vec<Done>, String> {
        let first = match wake {
            Some(t) => {
                let dt = (t - self.now()).0.max(0.0);
                match self.events.recv_timeout(Duration::from_secs_f64(dt)) {
                    Ok(e) => e,
                    Err(crossbeam::channel::RecvTimeoutError::Timeout) => return Ok(vec![Done::Wake]),
                    Err(e) => return Err(format!("backend event channel closed: {e}")),
                }
            }
            None => self.events.recv().map_err(|e| format!("backend event channel closed: {e}"))?,
        };
        let mut out = vec![self.convert(first)];
        while let Ok(e) = self.events.try_recv() {
            out.push(self.convert(e));
        }
        Ok(out)
    }
    fn charge(&mut self, _wall: Duration) -> Seconds {
        self.now()
    }
    fn name(&self) -> &'static str {
        "real"
    }
}

/// Discrete-event time over the ground truth.
#[derive(Debug)]
pub struct VirtualClock {
    now: Seconds,
    dcg: Dcg,
    pub truth: Truth,
    /// Finished-but-not-yet-reported E-jobs, by their end time.
    pending: BinaryHeap<Reverse<(Seconds, u64, u32)>>,
    results: std::collections::HashMap<u32, (JobCtx, Result<(), String>, Seconds)>,
    fluid: Fluid,
    /// In flight: the payload, when it started, whether it comes out of a file-backed memory.
    transfers: std::collections::HashMap<u32, (Payload, Seconds, bool)>,
    seq: u64,
    wall_scale: f64,
    /// When the planner is done with the rounds charged so far: there is one planner, so a
    /// round that starts while an earlier one is still being charged waits for it.
    planner_free: Seconds,
}

impl VirtualClock {
    /// `wall_scale` multiplies measured planning time before it is charged (1 = as measured).
    pub fn new(dcg: Dcg, truth: Truth, wall_scale: f64) -> VirtualClock {
        VirtualClock {
            now: Seconds::ZERO,
            dcg,
            truth,
            pending: BinaryHeap::new(),
            results: Default::default(),
            fluid: Fluid::default(),
            transfers: Default::default(),
            seq: 0,
            wall_scale,
            planner_free: Seconds::ZERO,
        }
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Seconds {
        self.now
    }
    fn start_exec(&mut self, d: DevId, mut work: Work, sizes: &[Bytes]) {
        // The virtual clock runs host kernels (`choose_kernels` sends it no other).
        let result = match &work.kernel {
            crate::kernel::Kernel::Host(f) => f(&mut work.ctx),
            crate::kernel::Kernel::Device(_) => Err(format!("the virtual clock runs host kernels; it was sent a `{}` kernel", work.format)),
        };
        let dur = self.truth.exec_time(&self.dcg, d, work.ctx.kind, sizes, work.exec as u64);
        let end = self.now + dur;
        self.seq += 1;
        self.pending.push(Reverse((end, self.seq, work.exec)));
        self.results.insert(work.exec, (work.ctx, result, self.now));
    }
    fn start_transfer(&mut self, c: ChanId, work: TransferWork) {
        let (lat, rate) = self.truth.channel(&self.dcg, c, work.transfer as u64);
        self.fluid.start(work.transfer, c, self.now, lat, rate, work.size);
        let from_files = self.dcg.memory(self.dcg.channel(c).from).props.file_backed;
        self.transfers.insert(work.transfer, (work.payload, self.now, from_files));
    }
    fn wait(&mut self, wake: Option<Seconds>) -> Result<Vec<Done>, String> {
        loop {
            let next_exec = self.pending.peek().map(|r| r.0.0);
            let next_flow = self.fluid.next_event(&self.dcg, self.now);
            let t = [next_exec, next_flow, wake].into_iter().flatten().min();
            let Some(t) = t else {
                return Err("the virtual clock has nothing to wait for".into());
            };
            let t = t.max(self.now);
            let finished = self.fluid.advance(&self.dcg, self.now, t);
            self.now = t;
            let mut out = Vec::new();
            for x in finished {
                let (payload, started, from_files) = self.transfers.remove(&x).expect("transfer in flight");
                // The work is real: a block out of a file-backed memory is read, though its
                // time is the truth's.
                let (payload, io_bytes) = if from_files {
                    match crate::ondisk::materialize(payload) {
                        Ok((p, n)) => (Ok(p), n),
                        Err(e) => (Err(e), 0),
                    }
                } else {
                    (Ok(payload), 0)
                };
                out.push(Done::Transfer { transfer: x, payload, io_bytes, started, ended: t });
            }
            while let Some(&Reverse((end, _, e))) = self.pending.peek() {
                if end > t {
                    break;
                }
                self.pending.pop();
                let (ctx, result, started) = self.results.remove(&e).expect("exec in flight");
                out.push(Done::Exec { exec: e, ctx, result, started, ended: end });
            }
            if !out.is_empty() {
                return Ok(out);
            }
            if wake.is_some_and(|w| t >= w) {
                return Ok(vec![Done::Wake]);
            }
        }
    }
    fn charge(&mut self, wall: Duration) -> Seconds {
        let start = if self.planner_free > self.now { self.planner_free } else { self.now };
        self.planner_free = start + Seconds(wall.as_secs_f64() * self.wall_scale);
        self.planner_free
    }
    fn planner_free(&self) -> Seconds {
        self.planner_free
    }
    fn planning_cost(&self, wall: Duration) -> Seconds {
        Seconds(wall.as_secs_f64() * self.wall_scale)
    }
    fn name(&self) -> &'static str {
        "virtual"
    }
    fn inject(&mut self, dcg: &Dcg, fault: &crate::exec::truth::Fault) {
        use crate::exec::truth::Fault;
        match fault {
            Fault::SlowDevice { prefix, factor } => {
                for d in dcg.dev_ids().filter(|&d| dcg.compute(d).name.starts_with(prefix.as_str())) {
                    self.truth.scale_device(d, *factor);
                }
            }
            Fault::SlowChannel { prefix, factor } => {
                for c in dcg.chan_ids().filter(|&c| dcg.channel(c).name.starts_with(prefix.as_str())) {
                    self.truth.scale_channel(c, *factor);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One planner: a round that starts while an earlier one's charge runs waits for it, so
    /// planning time is charged in full however rounds interleave with work (issue 12: HEFT
    /// once reported 5.8 s of planning inside a 1.6 s makespan).
    #[test]
    fn planning_rounds_are_charged_one_after_another() {
        let mut b = crate::DcgBuilder::default();
        let m = b.memory("ram", "host", Bytes(1 << 20));
        b.compute("cpu", "cpu", "core", m);
        let dcg = b.build();
        let truth = Truth::new(&dcg, None, &[], vec![]);
        let mut clock = VirtualClock::new(dcg, truth, 1.0);
        assert_eq!(clock.charge(Duration::from_millis(500)), Seconds(0.5));
        assert_eq!(clock.charge(Duration::from_millis(250)), Seconds(0.75), "the second round starts when the first ends");
        clock.now = Seconds(2.0);
        assert_eq!(clock.charge(Duration::from_millis(100)), Seconds(2.1), "an idle planner starts now");
    }
}
