//! What kairos backends share, so a backend is written against the runtime's traits and
//! this crate alone:
//! - [`HostStore`]: payloads kept in this process, refusing what exceeds the memory's
//!   capacity, with errors that name the memory;
//! - [`Worker`]: one thread per unit, work in submission order, completions reported as
//!   events (a compute device, a channel);
//! - [`run_host`]: runs a host kernel, a panic reported as the job's error;
//! - [`check_options`]: refuses options a backend does not take, naming them;
//! - [`DeviceStore`] and [`copy_channel`]: a device memory of buffers, and the channels
//!   that copy blocks between it and host RAM, for a device that says how
//!   ([`HostCopies`]); [`device_compute`], a device that runs device kernels.

mod device;
mod store;
mod worker;

pub use device::{DeviceStore, HostCopies, Way, copy_channel, device_compute, host_device_way};
pub use store::HostStore;
pub use worker::Worker;

use kairos_runtime::backend::{BackendError, Work};
use kairos_runtime::job::JobCtx;
use kairos_runtime::kernel::Kernel;

/// Runs `work`'s kernel when it is a host kernel; a panic becomes the job's error. Returns
/// the context and the result, as [`Event::Exec`](kairos_runtime::backend::Event) carries them.
pub fn run_host(work: Work) -> (JobCtx, Result<(), String>) {
    let Work { mut ctx, kernel, format, .. } = work;
    let result = match kernel {
        Kernel::Host(f) => match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut ctx))) {
            Ok(r) => r,
            Err(p) => Err(format!("kernel panicked: {}", panic_message(&p))),
        },
        Kernel::Device(_) => Err(format!("{} runs host kernels; it was sent a `{format}` kernel", ctx.device)),
    };
    (ctx, result)
}

pub(crate) fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_else(|| "(no message)".into())
}

/// Refuses any option of `options` (a spec's `[backend.NAME]` table) not in `known`.
pub fn check_options(backend: &str, options: &toml::Table, known: &[&str]) -> Result<(), BackendError> {
    for k in options.keys() {
        if !known.contains(&k.as_str()) {
            let takes = if known.is_empty() { "takes no options".to_string() } else { format!("takes {}", known.join(", ")) };
            return Err(BackendError::new(backend, format!("unknown option `{k}` in [backend.{backend}]: the {backend} backend {takes}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_options_are_named() {
        let t: toml::Table = toml::from_str("threads = 4").unwrap();
        let e = check_options("cpu", &t, &[]).unwrap_err().to_string();
        assert!(e.contains("`threads`") && e.contains("takes no options"), "{e}");
        assert!(check_options("cpu", &t, &["threads"]).is_ok());
    }
}
