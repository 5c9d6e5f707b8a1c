//! The embedding API: describe data and jobs on a DCG, then run them.

use crate::backend::MemoryStore;
use crate::data::{DataClass, DataClassId, DataId, DataInfo, DataTable, Payload};
use crate::dcg::{Dcg, MemId};
pub use crate::error::RunError;
use crate::exec::clock::{Clock, RealClock, VirtualClock};
use crate::exec::executor::Executor;
use crate::exec::store::HeapStore;
pub use crate::exec::truth::Fault;
use crate::exec::truth::Truth;
use crate::job::{JobId, JobKind, JobSpec, JobTable, KindId};
use crate::kernel::KernelFormat;
use crate::predict::Predictor;
use crate::registry::Registry;
use crate::report::Report;
use crate::sched::SchedOptions;
use crate::schedule::Schedule;
use crate::spec::ClusterSpec;
use crate::timing::TimingModel;
use crate::units::Seconds;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClockKind {
    Real,
    Virtual,
}

impl std::str::FromStr for ClockKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "real" => Ok(ClockKind::Real),
            "virtual" => Ok(ClockKind::Virtual),
            _ => Err(format!("unknown clock `{s}`: use `real` or `virtual`")),
        }
    }
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub clock: ClockKind,
    pub scheduler: String,
    pub sched: SchedOptions,
    /// Refit the timing model online from measurements.
    pub learn: bool,
    /// Multiplies every planning constant (a planning model that is off, for experiments).
    pub model_scale: f64,
    /// Check `Schedule::validate` after every planning round (default: debug builds).
    pub validate: bool,
    /// Multiplies measured planning time before the virtual clock is charged with it.
    pub sched_time_scale: f64,
    /// Faults on the virtual clock, at their times.
    pub faults: Vec<(Seconds, Fault)>,
    /// Depth of job prediction (0: off).
    pub predict_depth: usize,
    /// On the virtual clock, devices of these backends run every kind's host kernel as a
    /// stand-in for a kernel the app does not have for them (durations still come from the
    /// truth model of the device's class): to simulate a cluster's GPUs before their
    /// kernels exist. Refused on the real clock.
    pub stand_in: Vec<String>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            clock: ClockKind::Virtual,
            scheduler: "gmb".into(),
            sched: SchedOptions::default(),
            learn: true,
            model_scale: 1.0,
            validate: cfg!(debug_assertions),
            sched_time_scale: 1.0,
            faults: Vec::new(),
            predict_depth: 0,
            stand_in: Vec::new(),
        }
    }
}

/// What a run leaves: the report, the schedule as it ran, and the blocks where they ended.
pub struct RunOutcome {
    pub report: Report,
    pub schedule: Schedule,
    pub data: DataTable,
    stores: Vec<Box<dyn MemoryStore>>,
}

impl std::fmt::Debug for RunOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOutcome").field("report", &self.report.makespan_s).finish()
    }
}

impl RunOutcome {
    /// Block `d` from any memory that holds it at the end.
    pub fn payload(&self, d: DataId) -> Option<Payload> {
        self.stores.iter().find_map(|s| s.get(d))
    }
    /// Where block `d` ended up.
    pub fn holders(&self, d: DataId) -> Vec<MemId> {
        self.stores.iter().enumerate().filter(|(_, s)| s.get(d).is_some()).map(|(i, _)| MemId(i as u32)).collect()
    }
}

/// Data, job kinds and jobs on one DCG, ready to run.
pub struct Runtime {
    spec: Option<ClusterSpec>,
    dcg: Dcg,
    data: DataTable,
    initial: Vec<(MemId, DataId, Payload)>,
    kinds: Vec<JobKind>,
    jobs: JobTable,
    predictor: Option<Box<dyn Predictor>>,
}

impl std::fmt::Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime").field("kinds", &self.kinds).field("jobs", &self.jobs.len()).finish()
    }
}

impl Runtime {
    pub fn new(spec: &ClusterSpec) -> Runtime {
        let mut r = Runtime::from_dcg(Dcg::from_spec(spec));
        r.spec = Some(spec.clone());
        r
    }

    pub fn from_dcg(dcg: Dcg) -> Runtime {
        Runtime { spec: None, dcg, data: DataTable::default(), initial: Vec::new(), kinds: Vec::new(), jobs: JobTable::default(), predictor: None }
    }

    pub fn dcg(&self) -> &Dcg {
        &self.dcg
    }
    pub fn data(&self) -> &DataTable {
        &self.data
    }
    pub fn kinds(&self) -> &[JobKind] {
        &self.kinds
    }
    pub fn jobs(&self) -> &JobTable {
        &self.jobs
    }

    pub fn add_data_class(&mut self, c: DataClass) -> DataClassId {
        self.data.add_class(c)
    }

    pub fn add_kind(&mut self, k: JobKind) -> KindId {
        assert!(self.kinds.iter().all(|x| x.name != k.name), "job kind `{}` registered twice", k.name);
        self.kinds.push(k);
        KindId(self.kinds.len() as u16 - 1)
    }

    /// A registered kind, to add kernels to before the run.
    pub fn kind_mut(&mut self, k: KindId) -> &mut JobKind {
        &mut self.kinds[k.index()]
    }

    pub fn kind_id(&self, name: &str) -> Option<KindId> {
        self.kinds.iter().position(|k| k.name == name).map(|i| KindId(i as u16))
    }

    /// A block that exists at the start, with copies in `places` (its home copies).
    pub fn add_data(&mut self, info: DataInfo, payload: Payload, places: &[MemId]) -> DataId {
        self.add_data_at(info, places.iter().map(|&m| (m, payload.clone())).collect())
    }

    /// A block that exists at the start with a copy of its own in each memory: where memories
    /// keep blocks differently (a disk memory holds an [`OnDisk`](crate::OnDisk) extent,
    /// host RAM the block itself).
    pub fn add_data_at(&mut self, info: DataInfo, copies: Vec<(MemId, Payload)>) -> DataId {
        let id = self.data.add(info);
        for (m, p) in copies {
            self.initial.push((m, id, p));
        }
        id
    }

    /// A block of data set `info.tag`, placed where the spec says that set starts.
    pub fn add_tagged(&mut self, info: DataInfo, payload: Payload) -> Result<DataId, RunError> {
        let tag = info.tag.clone().ok_or_else(|| RunError::Setup(format!("block `{}` has no data set tag", info.name)))?;
        let places = self.dcg.holders(&tag);
        if places.is_empty() {
            return Err(RunError::Setup(format!(
                "no memory of the cluster holds data set `{tag}`: add `holds = [\"{tag}\"]` to a memory in the cluster spec"
            )));
        }
        Ok(self.add_data(info, payload, &places))
    }

    pub fn submit(&mut self, spec: JobSpec) -> JobId {
        self.jobs.submit(spec, None, false, Seconds::ZERO)
    }

    pub fn set_predictor(&mut self, p: Box<dyn Predictor>) {
        self.predictor = Some(p);
    }

    /// The planning model: spec constants over the kinds' defaults.
    pub fn timing_model(&self) -> TimingModel {
        planning_model(&self.dcg, self.spec.as_ref(), &self.kinds)
    }

    /// Runs every submitted job (and what they spawn) to the end.
    pub fn run(self, registry: &Registry, opts: &RunOptions) -> Result<RunOutcome, RunError> {
        let Runtime { spec, dcg, data, initial, kinds, jobs, predictor } = self;
        if !opts.stand_in.is_empty() && opts.clock == ClockKind::Real {
            return Err(RunError::Setup(format!(
                "host kernels stand in for `{}` only on the virtual clock; drop the stand-in or use the virtual clock",
                opts.stand_in.join(", ")
            )));
        }
        let mut kernels = choose_kernels(&dcg, registry, &kinds, opts);
        if let Some(spec) = &spec {
            apply_kind_filters(spec, &kinds, &mut kernels)?;
        }
        let mut model = planning_model(&dcg, spec.as_ref(), &kinds);
        if opts.model_scale != 1.0 {
            model = model.scaled(opts.model_scale);
        }
        model.learn = opts.learn;
        if let Some(spec) = &spec {
            for e in spec.exec.iter().chain(spec.truth.exec.iter()) {
                if !kinds.iter().any(|k| k.name == e.kind) {
                    let names: Vec<&str> = kinds.iter().map(|k| k.name.as_str()).collect();
                    return Err(RunError::Setup(
                        spec.source
                            .error(&e.span, format!("exec entry for unknown job kind `{}`", e.kind), format!("use one of: {}", names.join(", ")))
                            .to_string(),
                    ));
                }
            }
        }
        let scheduler = registry.scheduler(&opts.scheduler, &opts.sched).ok_or_else(|| RunError::UnknownScheduler(opts.scheduler.clone()))?;

        let mut sched = Schedule::new(&dcg);
        crate::report::reset_peak_rss();
        let epoch = Instant::now();
        let (clock, mut stores): (Box<dyn Clock>, Vec<Box<dyn MemoryStore>>) = match opts.clock {
            ClockKind::Virtual => {
                let names: Vec<String> = kinds.iter().map(|k| k.name.clone()).collect();
                let truth = Truth::new(&dcg, spec.as_ref(), &names, kinds.iter().map(|k| k.cost.clone()).collect());
                let stores = dcg.memories().iter().map(|_| Box::new(HeapStore::default()) as Box<dyn MemoryStore>).collect();
                (Box::new(VirtualClock::new(dcg.clone(), truth, opts.sched_time_scale)), stores)
            }
            ClockKind::Real => {
                let (tx, rx) = crossbeam::channel::unbounded();
                let none = Default::default();
                let options = spec.as_ref().map_or(&none, |s| &s.backend_options);
                let o = crate::exec::open::open_all(&dcg, registry, options, &tx)?;
                (Box::new(RealClock::new(epoch, o.units, o.channels, rx)), o.stores)
            }
        };
        for (m, d, p) in initial {
            let size = data.size(d);
            sched.place_initial(m, d, size, false, Seconds::ZERO).map_err(|over| RunError::Capacity {
                memory: dcg.memory(m).name.clone(),
                over,
                what: format!("initial block `{}` ({size}) does not fit", data.info(d).name),
            })?;
            stores[m.index()].put(d, p, size).map_err(|e| RunError::Backend { message: e.to_string() })?;
        }
        let mut ex = Executor::new(&dcg, &kinds, kernels, data, jobs, sched, model, stores, clock, scheduler);
        ex.validate = opts.validate;
        ex.predictor = predictor;
        ex.predict_depth = opts.predict_depth;
        ex.faults = opts.faults.clone();
        let mut report = ex.run()?;
        report.cluster = spec.as_ref().map_or_else(|| "inline".into(), |s| s.name.clone());
        Ok(RunOutcome { report, schedule: ex.sched, data: ex.data, stores: ex.stores })
    }
}

/// The kernel format each device runs each kind in (`[kind][device]`, `None`: it cannot run
/// it): the first of its backend's formats the kind has a kernel in. The virtual clock runs
/// host kernels, so there a device runs a kind only if the kind has a host kernel too, and a
/// stand-in backend's devices run host kernels whatever their formats.
fn choose_kernels(dcg: &Dcg, registry: &Registry, kinds: &[JobKind], opts: &RunOptions) -> Vec<Vec<Option<KernelFormat>>> {
    let formats: Vec<Vec<KernelFormat>> = dcg
        .computes()
        .iter()
        .map(|d| {
            let mut f = registry.compute_formats(&d.backend).to_vec();
            if opts.stand_in.contains(&d.backend) && !f.contains(&KernelFormat::HOST) {
                f.push(KernelFormat::HOST);
            }
            f
        })
        .collect();
    kinds
        .iter()
        .map(|k| {
            formats
                .iter()
                .map(|f| match opts.clock {
                    ClockKind::Real => k.kernels.pick(f).cloned(),
                    ClockKind::Virtual => (k.kernels.pick(f).is_some() && k.kernels.host_kernel().is_some()).then_some(KernelFormat::HOST),
                })
                .collect()
        })
        .collect()
}

/// Takes away the kernels of the kinds a spec's compute entry keeps off its devices
/// (`kinds`, `not_kinds`); a name the application has no kind for is an error at its line.
fn apply_kind_filters(spec: &ClusterSpec, kinds: &[JobKind], kernels: &mut [Vec<Option<KernelFormat>>]) -> Result<(), RunError> {
    for (d, c) in spec.computes.iter().enumerate() {
        if let Some((names, span)) = c.kinds.named()
            && let Some(bad) = names.iter().find(|n| !kinds.iter().any(|k| &k.name == *n))
        {
            let all: Vec<&str> = kinds.iter().map(|k| k.name.as_str()).collect();
            return Err(RunError::Setup(
                spec.source
                    .error(
                        span,
                        format!("compute device `{}` names job kind `{bad}`, which this application does not have", c.name),
                        format!("its kinds: {}", all.join(", ")),
                    )
                    .to_string(),
            ));
        }
        for (k, row) in kinds.iter().zip(kernels.iter_mut()) {
            if !c.kinds.allows(&k.name) {
                row[d] = None;
            }
        }
    }
    Ok(())
}

fn planning_model(dcg: &Dcg, spec: Option<&ClusterSpec>, kinds: &[JobKind]) -> TimingModel {
    let mut m = TimingModel::new(dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    if let Some(spec) = spec {
        for (class, factor) in &spec.speeds {
            if let Some(c) = dcg.class_id(class) {
                for (i, k) in kinds.iter().enumerate() {
                    m.set_exec(c, KindId(i as u16), k.cost.scaled(1.0 / factor));
                }
            }
        }
        for e in &spec.exec {
            let kind = kinds.iter().position(|k| k.name == e.kind).map(|i| KindId(i as u16));
            if let (Some(c), Some(k)) = (dcg.class_id(&e.class), kind) {
                m.set_exec(c, k, e.params.clone());
            }
        }
    }
    m
}
