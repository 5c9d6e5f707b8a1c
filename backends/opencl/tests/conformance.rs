//! The OpenCL backend passes the conformance suite on whatever OpenCL device this machine
//! has (PoCL where there is no GPU): blocks carried to device memory and back, and an
//! OpenCL C kernel run on the device.

use kairos_backend_conformance::{Suite, checksum};
use kairos_backend_opencl::{Cl, ClBuffer, ClCtx, HostCopies};
use kairos_runtime::data::{DataClassId, DataInfo};
use kairos_runtime::job::JobCtx;
use kairos_runtime::{Bytes, DeviceKernel, KernelFormat, Registry};
use std::any::Any;
use std::sync::Arc;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "ram", kind = "host", capacity = "256 MiB" }, { name = "dev", kind = "opencl", capacity = "64 MiB" } ]
    compute = [ { name = "cl", backend = "opencl", class = "cl", memory = "dev" },
                { name = "cpu", backend = "cpu", class = "core", memory = "ram" } ]
    channel = [ { from = "ram", to = "dev", kind = "opencl", latency = "10 us", bandwidth = "1 GB/s", duplex = true } ]
"#;

/// Every word of the input XORed with a mask, on the device.
const XOR: &str = r#"
__kernel void xor_words(__global const uint* src, __global uint* dst, uint n) {
    size_t i = get_global_id(0);
    if (i < n) dst[i] = src[i] ^ 0xA5A5A5A5u;
}
"#;

/// The suite's checksum kernel in OpenCL C: the device masks the input, the host unmasks
/// what comes back, so a kernel that did not run, or ran wrong, gives the wrong checksum.
fn checksum_kernel() -> DeviceKernel {
    Arc::new(|ctx: &mut JobCtx, dev: &mut dyn Any| {
        let cx = dev.downcast_mut::<ClCtx>().ok_or("not an OpenCL device")?;
        let input = ctx.inputs[0].downcast_ref::<ClBuffer>().ok_or("input 0 is not in device memory")?;
        let words = input.len.div_ceil(4);
        let out = cx.cl.scratch(words * 4)?;
        cx.dispatch(XOR, "xor_words", &[&input.buffer, &out.buffer], &[(input.len / 4) as u32], words as usize)?;
        let mut bytes = cx.cl.download(&out)?;
        // The last partial word is not the kernel's (the input buffer ends inside it).
        for (i, b) in bytes.iter_mut().enumerate().take((input.len / 4 * 4) as usize) {
            *b ^= [0xA5u8; 4][i % 4];
        }
        bytes.truncate((input.len / 4 * 4) as usize);
        let whole = bytes.len();
        let tail = cx.cl.download(input)?;
        bytes.extend_from_slice(&tail[whole..]);
        if bytes.first() == Some(&0xEE) {
            return Err("input refused by the conformance kernel".into());
        }
        let info = DataInfo { name: "checksum".into(), class: DataClassId(0), size: Bytes(8), merge_key: 0, tag: None };
        ctx.create(info, Arc::new(checksum(&bytes)));
        Ok(())
    })
}

#[test]
fn the_opencl_backend_conforms() {
    if let Err(e) = Cl::open(None, None) {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "no OpenCL device in CI: {e}");
        eprintln!("skipped: {e}");
        return;
    }
    let mut r = Registry::new();
    kairos_backend_opencl::register(&mut r).unwrap();
    kairos_backend_cpu::register(&mut r).unwrap();
    Suite::new(r, SPEC).unwrap().with_kernel(KernelFormat::OPENCL_C, checksum_kernel()).check();
}
