//! The conformance suite: what every kairos backend must do, checked through the backend
//! API alone, so a backend's own test is a spec and one call:
//!
//! ```text
//! let mut r = Registry::new();
//! my_backend::register(&mut r).unwrap();
//! Suite::new(r, SPEC).unwrap().check();
//! ```
//!
//! For every unit of the spec whose backend is in the registry:
//! - **memories**: put, get, replace and remove keep `bytes()` exact; a put beyond the
//!   capacity is refused, naming the memory, and changes nothing; a file-backed memory takes
//!   file extents and refuses loaded bytes;
//! - **channels**: a block of distinct bytes crosses each channel and arrives whole
//!   (checksummed), the destination store takes it, and where it lands in a memory host
//!   code cannot read, a channel back carries it home unchanged;
//! - **compute**: every job submitted comes back once, in order, with its context; where the
//!   backend runs kernels ([`Suite::runs_kernels`]), a kernel's output is right, its error is
//!   reported as the job's, a panic is reported and the device runs the next job;
//! - **options**: an option the backend does not take is refused, naming it, both when a
//!   spec is checked and when the backend is opened.

mod compute;
mod memory;
mod payload;
mod transfer;

use kairos_runtime::Registry;
use kairos_runtime::backend::{Backend, NodeInfo, Role};
use kairos_runtime::exec::open::Opener;
use kairos_runtime::kernel::{DeviceKernel, KernelFormat};
use kairos_runtime::{ClusterSpec, Dcg};
use std::path::PathBuf;
use std::time::Duration;

/// How long a unit may take to report one piece of work before the suite calls it hung.
pub const PATIENCE: Duration = Duration::from_secs(60);

/// The suite for one registry and one spec.
pub struct Suite {
    registry: Registry,
    spec: ClusterSpec,
    dcg: Dcg,
    runs_kernels: bool,
    device_kernels: Vec<(KernelFormat, DeviceKernel)>,
    scratch: PathBuf,
}

impl std::fmt::Debug for Suite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Suite").field("spec", &self.spec.name).field("registry", &self.registry).finish()
    }
}

/// One check's outcome.
#[derive(Debug, Clone)]
pub struct Check {
    /// `memory n.ram: capacity`, `channel n.ram->n.gpu: round trip`, ...
    pub what: String,
    pub result: Result<(), String>,
}

impl Suite {
    /// `registry` holds the backend under test and any it needs beside it (a host memory for
    /// a disk channel to read into); `spec` is a cluster spec (TOML) that uses them.
    pub fn new(registry: Registry, spec: &str) -> Result<Suite, String> {
        let spec = ClusterSpec::parse(spec, "conformance.toml".as_ref(), &registry).map_err(|e| e.to_string())?;
        let dcg = Dcg::from_spec(&spec);
        let scratch = std::env::temp_dir().join(format!("kairos-conformance-{}-{}", std::process::id(), payload::unique()));
        std::fs::create_dir_all(&scratch).map_err(|e| format!("{}: {e}", scratch.display()))?;
        Ok(Suite { registry, spec, dcg, runs_kernels: true, device_kernels: Vec::new(), scratch })
    }

    /// Whether the compute devices really run kernels (true unless set; the `empty` backend
    /// finishes jobs without running them).
    pub fn runs_kernels(mut self, yes: bool) -> Suite {
        self.runs_kernels = yes;
        self
    }

    /// A kernel in a device format, for devices that do not run host kernels. It must do what
    /// [`host_checksum_kernel`](compute::CHECKSUM) does: read input 0 (a `Vec<u8>` where the
    /// device reads host memory, or as the device's memory holds it) and create one block
    /// holding the `u64` [`checksum`] of its bytes; an input whose first byte is 0xEE must
    /// fail with an error containing `refused`.
    pub fn with_kernel(mut self, format: KernelFormat, k: DeviceKernel) -> Suite {
        self.device_kernels.push((format, k));
        self
    }

    fn live(&self, role: Role, name: &str) -> bool {
        self.registry.backend_for(role, name).is_some()
    }

    fn opener(&self) -> Opener<'_> {
        Opener::new(&self.dcg, &self.registry, &self.spec.backend_options)
    }

    /// Runs every check and returns each outcome.
    pub fn run(&self) -> Vec<Check> {
        let mut out = Vec::new();
        out.extend(memory::checks(self));
        out.extend(transfer::checks(self));
        out.extend(compute::checks(self));
        out.extend(self.option_checks());
        out
    }

    /// Runs every check; panics listing the failures, or if nothing was checked.
    pub fn check(&self) {
        let all = self.run();
        assert!(!all.is_empty(), "the spec has no unit of a backend in the registry: nothing was checked");
        let failed: Vec<String> = all.iter().filter_map(|c| c.result.as_ref().err().map(|e| format!("  {}: {e}", c.what))).collect();
        for c in &all {
            eprintln!("{} {}", if c.result.is_ok() { "ok  " } else { "FAIL" }, c.what);
        }
        assert!(failed.is_empty(), "{} of {} conformance checks failed:\n{}", failed.len(), all.len(), failed.join("\n"));
    }

    fn option_checks(&self) -> Vec<Check> {
        let mut names: Vec<&str> = Vec::new();
        for (role, name) in self
            .dcg
            .memories()
            .iter()
            .map(|m| (Role::Memory, m.kind.as_str()))
            .chain(self.dcg.computes().iter().map(|d| (Role::Compute, d.backend.as_str())))
            .chain(self.dcg.channels().iter().map(|c| (Role::Channel, c.kind.as_str())))
        {
            if let Some(b) = self.registry.backend_for(role, name)
                && !names.contains(&b.name())
            {
                names.push(b.name());
            }
        }
        names
            .into_iter()
            .map(|n| {
                let b: &dyn Backend = self.registry.backend(n).expect("listed above").as_ref();
                Check { what: format!("backend {n}: an unknown option is refused"), result: refuses_unknown_option(b) }
            })
            .collect()
    }
}

fn refuses_unknown_option(b: &dyn Backend) -> Result<(), String> {
    let mut options = toml::Table::new();
    options.insert("no-such-option".into(), toml::Value::Integer(1));
    match b.check_options(&options) {
        Ok(()) => return Err("its check of a spec's options took an option it does not take".into()),
        Err(e) if !e.contains("no-such-option") => return Err(format!("its check of the options refused, but does not name the option: {e}")),
        Err(_) => {}
    }
    match b.open(&NodeInfo { name: "conformance", index: 0, options: &options }) {
        Ok(_) => Err("opened with an option it does not take".into()),
        Err(e) if e.to_string().contains("no-such-option") => Ok(()),
        Err(e) => Err(format!("refused, but the error does not name the option: {e}")),
    }
}

impl Drop for Suite {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.scratch);
    }
}

pub use payload::checksum;
