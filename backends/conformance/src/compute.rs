//! Compute devices: every job comes back once, in order, with its context; kernels' output,
//! errors and panics are reported as the job's.

use crate::payload::{as_bytes, bytes, checksum};
use crate::{Check, PATIENCE, Suite};
use kairos_runtime::backend::{Event, Role, Work};
use kairos_runtime::data::{DataClassId, DataId, DataInfo, Payload};
use kairos_runtime::dcg::DevId;
use kairos_runtime::exec::open::Opener;
use kairos_runtime::job::{HostKernel, JobCtx, JobId, KindId};
use kairos_runtime::kernel::{Kernel, KernelFormat, Kernels};
use kairos_runtime::units::Bytes;
use std::sync::Arc;

/// The host kernel the suite runs: input 0's checksum as a new block; an input whose first
/// byte is 0xEE is refused; one whose first byte is 0xDD panics.
pub static CHECKSUM: fn(&mut JobCtx) -> Result<(), String> = |ctx: &mut JobCtx| {
    let b = as_bytes(&ctx.inputs[0])?.to_vec();
    match b.first() {
        Some(0xEE) => return Err("input refused by the conformance kernel".into()),
        Some(0xDD) => panic!("the conformance kernel panics on purpose"),
        _ => {}
    }
    let info = DataInfo { name: "checksum".into(), class: DataClassId(0), size: Bytes(8), merge_key: 0, tag: None };
    ctx.create(info, Arc::new(checksum(&b)));
    Ok(())
};

pub(crate) fn checks(s: &Suite) -> Vec<Check> {
    let mut out = Vec::new();
    for d in s.dcg.dev_ids() {
        let dev = s.dcg.compute(d);
        if !s.live(Role::Compute, &dev.backend) {
            continue;
        }
        out.push(Check { what: format!("compute {}: runs jobs in order and reports each once", dev.name), result: run_jobs(s, d) });
    }
    out
}

fn kernels(s: &Suite) -> Kernels {
    let host: HostKernel = Arc::new(|c: &mut JobCtx| CHECKSUM(c));
    s.device_kernels.iter().fold(Kernels::host(host), |k, (f, dk)| k.with(f.clone(), dk.clone()))
}

/// Input `data` as the device's memory holds them: in place where host code reads that
/// memory, else carried in over a channel from a host memory by `opener` (which opened the
/// device: a device's memory is the one its node's backend opened).
fn input_for(s: &Suite, opener: &mut Opener<'_>, d: DevId, data: Vec<u8>) -> Result<Payload, String> {
    let m = s.dcg.compute(d).memory;
    if s.dcg.memory(m).props.host_visible {
        return Ok(Arc::new(data));
    }
    crate::transfer::carry_in(s, opener, m, data)
}

fn run_jobs(s: &Suite, d: DevId) -> Result<(), String> {
    let dev = s.dcg.compute(d);
    let kernels = kernels(s);
    let formats = s.registry.compute_formats(&dev.backend);
    let Some(format) = kernels.pick(formats).cloned() else {
        return Err(format!(
            "it runs {formats:?}, and the suite has kernels in {:?} only (give one with Suite::with_kernel)",
            kernels.formats().collect::<Vec<_>>()
        ));
    };
    let kernel: Kernel = kernels.get(&format).expect("picked").clone();
    let host = format == KernelFormat::HOST;
    // (first byte, what should come of it): Ok(checksum) or an error containing the text.
    let mut plan: Vec<(Vec<u8>, Result<u64, &str>)> = Vec::new();
    for (i, first) in [(0u64, None), (1, Some(0xEE)), (2, host.then_some(0xDD)), (3, None)] {
        let mut b = bytes(4096 + i as usize * 977, 50 + i);
        b[0] = match first {
            Some(f) => f,
            None if b[0] == 0xEE || b[0] == 0xDD => 0,
            None => b[0],
        };
        if i == 2 && !host {
            continue;
        }
        let want = match first {
            Some(0xEE) => Err("refused"),
            Some(_) => Err("panicked"),
            None => Ok(checksum(&b)),
        };
        plan.push((b, want));
    }
    let mut opener = s.opener();
    let (tx, rx) = crossbeam::channel::unbounded();
    let mut unit = opener.compute(d, tx).map_err(|e| format!("opening it: {e}"))?;
    for (i, (b, _)) in plan.iter().enumerate() {
        let input = input_for(s, &mut opener, d, b.clone())?;
        let ctx = JobCtx::new(JobId(100 + i as u64), KindId(0), dev, vec![DataId(i as u32)], vec![input]);
        unit.submit(Work { exec: i as u32, ctx, format: format.clone(), kernel: kernel.clone() });
    }
    for (i, (_, want)) in plan.iter().enumerate() {
        let (exec, ctx, result) = match rx.recv_timeout(PATIENCE) {
            Ok(Event::Exec { exec, ctx, result, .. }) => (exec, ctx, result),
            Ok(Event::Transfer { .. }) => return Err("a compute device reported a transfer".into()),
            Err(e) => return Err(format!("job {i} of {} did not come back within {PATIENCE:?}: {e}", plan.len())),
        };
        if exec != i as u32 || ctx.job != JobId(100 + i as u64) {
            return Err(format!("job {i} came back as exec {exec} with the context of {:?}: out of order, or another's context", ctx.job));
        }
        if !s.runs_kernels {
            continue;
        }
        match (want, result) {
            (Ok(sum), Ok(())) => {
                let got: Vec<u64> = ctx.created().filter_map(|(_, p)| p.downcast_ref::<u64>().copied()).collect();
                if got != [*sum] {
                    return Err(format!("job {i} created {got:?}, not the input's checksum [{sum}]"));
                }
            }
            (Ok(_), Err(e)) => return Err(format!("job {i} failed: {e}")),
            (Err(text), Err(e)) if e.contains(text) => {}
            (Err(text), r) => return Err(format!("job {i} should have been reported with an error containing `{text}`; it was {r:?}")),
        }
    }
    if let Ok(e) = rx.recv_timeout(std::time::Duration::from_millis(50)) {
        return Err(format!("a job was reported twice: {e:?}"));
    }
    Ok(())
}
