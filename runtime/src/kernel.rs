//! Kernels by format: what a job kind offers each kind of device, as Legion's task variants
//! do per processor kind. A compute backend declares the formats its devices run, in its
//! order of preference; a device runs a kind when the kind has a kernel in one of them.

use crate::job_ctx::JobCtx;
use std::any::Any;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The host implementation of a job kind: what the CPU backend and the virtual clock run.
/// (Kernels in other formats are [`DeviceKernel`]s.) An `Err` fails the run with the job
/// named.
pub type HostKernel = Arc<dyn Fn(&mut JobCtx) -> Result<(), String> + Send + Sync>;

/// A kernel format: `host` (a Rust function run on this process's CPU), `wgsl`,
/// `opencl-c`, or any name a backend and an app agree on.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct KernelFormat(Cow<'static, str>);

impl KernelFormat {
    pub const HOST: KernelFormat = KernelFormat(Cow::Borrowed("host"));
    pub const WGSL: KernelFormat = KernelFormat(Cow::Borrowed("wgsl"));
    pub const OPENCL_C: KernelFormat = KernelFormat(Cow::Borrowed("opencl-c"));

    pub fn new(name: &str) -> KernelFormat {
        KernelFormat(Cow::Owned(name.to_string()))
    }
    pub fn name(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for KernelFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A kernel for a device format other than `host`: host code that receives the device's
/// context (the backend's own type, behind `Any`: a `wgpu::Device` and its queue, an OpenCL
/// context) and launches the device code it carries. An `Err` fails the run with the job
/// named.
pub type DeviceKernel = Arc<dyn Fn(&mut JobCtx, &mut dyn Any) -> Result<(), String> + Send + Sync>;

#[derive(Clone)]
pub enum Kernel {
    Host(HostKernel),
    Device(DeviceKernel),
}

impl std::fmt::Debug for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kernel::Host(_) => "Kernel::Host",
            Kernel::Device(_) => "Kernel::Device",
        })
    }
}

/// A job kind's kernels. Invariant: the `host` format, and only it, maps to a
/// [`Kernel::Host`].
#[derive(Clone, Default)]
pub struct Kernels(BTreeMap<KernelFormat, Kernel>);

impl std::fmt::Debug for Kernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.0.keys()).finish()
    }
}

impl Kernels {
    /// A host kernel only: what the CPU backend and the virtual clock run.
    pub fn host(f: HostKernel) -> Kernels {
        Kernels(BTreeMap::from([(KernelFormat::HOST, Kernel::Host(f))]))
    }
    /// Adds (or replaces) the kernel for a device format.
    pub fn with(mut self, format: KernelFormat, k: DeviceKernel) -> Kernels {
        assert!(format != KernelFormat::HOST, "a host kernel is a HostKernel: use Kernels::host");
        self.0.insert(format, Kernel::Device(k));
        self
    }
    pub fn get(&self, format: &KernelFormat) -> Option<&Kernel> {
        self.0.get(format)
    }
    pub fn host_kernel(&self) -> Option<&HostKernel> {
        match self.0.get(&KernelFormat::HOST) {
            Some(Kernel::Host(f)) => Some(f),
            _ => None,
        }
    }
    pub fn formats(&self) -> impl Iterator<Item = &KernelFormat> {
        self.0.keys()
    }
    /// The first of `offered` (a device's formats, in its order of preference) that this
    /// kind has a kernel in.
    pub fn pick<'f>(&self, offered: &'f [KernelFormat]) -> Option<&'f KernelFormat> {
        offered.iter().find(|f| self.0.contains_key(f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_device_runs_the_first_of_its_formats_a_kind_has() {
        let host: HostKernel = Arc::new(|_: &mut JobCtx| Ok(()));
        let dev: DeviceKernel = Arc::new(|_: &mut JobCtx, _: &mut dyn Any| Ok(()));
        let k = Kernels::host(host).with(KernelFormat::WGSL, dev);
        assert_eq!(k.pick(&[KernelFormat::OPENCL_C, KernelFormat::WGSL, KernelFormat::HOST]), Some(&KernelFormat::WGSL));
        assert_eq!(k.pick(&[KernelFormat::HOST]), Some(&KernelFormat::HOST));
        assert_eq!(k.pick(&[KernelFormat::OPENCL_C]), None);
        assert!(matches!(k.get(&KernelFormat::WGSL), Some(Kernel::Device(_))));
        assert!(k.host_kernel().is_some());
    }

    #[test]
    #[should_panic(expected = "use Kernels::host")]
    fn a_device_kernel_cannot_claim_the_host_format() {
        let host: HostKernel = Arc::new(|_: &mut JobCtx| Ok(()));
        let dev: DeviceKernel = Arc::new(|_: &mut JobCtx, _: &mut dyn Any| Ok(()));
        let _ = Kernels::host(host).with(KernelFormat::HOST, dev);
    }
}
