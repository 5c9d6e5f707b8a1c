//! The wgpu backend passes the conformance suite on whatever adapter this machine has
//! (lavapipe where there is no GPU): blocks carried to GPU memory and back, and a WGSL
//! kernel run on the device.

use kairos_backend_conformance::{Suite, checksum};
use kairos_backend_wgpu::{Gpu, GpuBuffer, HostCopies, WgpuCtx};
use kairos_runtime::data::{DataClassId, DataInfo};
use kairos_runtime::job::JobCtx;
use kairos_runtime::{Bytes, DeviceKernel, KernelFormat, Registry};
use std::any::Any;
use std::sync::Arc;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "ram", kind = "host", capacity = "256 MiB" }, { name = "vram", kind = "wgpu", capacity = "64 MiB" } ]
    compute = [ { name = "gpu", backend = "wgpu", class = "gpu", memory = "vram" },
                { name = "cpu", backend = "cpu", class = "core", memory = "ram" } ]
    channel = [ { from = "ram", to = "vram", kind = "wgpu", latency = "10 us", bandwidth = "1 GB/s", duplex = true } ]
"#;

/// Every word of input 0 XORed with a mask, on the GPU.
const XOR: &str = r#"
@group(0) @binding(0) var<storage, read> src: array<u32>;
@group(0) @binding(1) var<storage, read_write> dst: array<u32>;
@compute @workgroup_size(64)
fn xor_words(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x < arrayLength(&src)) {
        dst[id.x] = src[id.x] ^ 0xA5A5A5A5u;
    }
}
"#;

/// The suite's checksum kernel in WGSL: the GPU masks the input, the host unmasks what comes
/// back, so a kernel that did not run, or ran wrong, gives the wrong checksum.
fn checksum_kernel() -> DeviceKernel {
    Arc::new(|ctx: &mut JobCtx, dev: &mut dyn Any| {
        let cx = dev.downcast_mut::<WgpuCtx>().ok_or("not a wgpu device")?;
        let input = ctx.inputs[0].downcast_ref::<GpuBuffer>().ok_or("input 0 is not in GPU memory")?;
        let out = cx.gpu.scratch(input.buffer.size());
        let words = (input.buffer.size() / 4) as u32;
        cx.dispatch(XOR, "xor_words", &[&input.buffer, &out.buffer], (words.div_ceil(64), 1, 1))?;
        let mut bytes = cx.gpu.download(&out)?;
        for (i, b) in bytes.iter_mut().enumerate() {
            *b ^= [0xA5u8; 4][i % 4];
        }
        bytes.truncate(input.len as usize);
        if bytes.first() == Some(&0xEE) {
            return Err("input refused by the conformance kernel".into());
        }
        let info = DataInfo { name: "checksum".into(), class: DataClassId(0), size: Bytes(8), merge_key: 0, tag: None };
        ctx.create(info, Arc::new(checksum(&bytes)));
        Ok(())
    })
}

#[test]
fn the_wgpu_backend_conforms() {
    if let Err(e) = Gpu::open(wgpu::Backends::VULKAN | wgpu::Backends::GL, None) {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "no wgpu adapter in CI: {e}");
        eprintln!("skipped: {e}");
        return;
    }
    let mut r = Registry::new();
    kairos_backend_wgpu::register(&mut r).unwrap();
    kairos_backend_cpu::register(&mut r).unwrap();
    Suite::new(r, SPEC).unwrap().with_kernel(KernelFormat::WGSL, checksum_kernel()).check();
}
