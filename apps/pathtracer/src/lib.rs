//! kairos-pathtracer: the out-of-core path tracer on the kairos runtime, and the `kairos`
//! command line.

pub mod agreement;
pub mod bench_trace;
pub mod block;
pub mod calibrate;
pub mod camera;
pub mod cli;
pub mod device;
pub mod experiment;
pub mod image_io;
pub mod input_error;
pub mod kernel;
pub mod mesh;
pub mod outputs;
pub mod partition;
pub mod recipe;
pub mod render;
pub mod scene;
pub mod store;

use kairos_runtime::{Registry, Role};

/// Every backend and scheduler this build offers, plus the names of backends that specs
/// may use but this build cannot drive yet (the virtual clock simulates them).
pub fn registry() -> Registry {
    build_registry().expect("the backends linked into this build offer distinct names")
}

fn build_registry() -> Result<Registry, kairos_runtime::RegistryError> {
    let mut r = Registry::new();
    kairos_backend_cpu::register(&mut r)?;
    kairos_backend_empty::register(&mut r)?;
    kairos_backend_disk::register(&mut r)?;
    #[cfg(feature = "wgpu")]
    kairos_backend_wgpu::register(&mut r)?;
    #[cfg(feature = "opencl")]
    kairos_backend_opencl::register(&mut r)?;
    // What a spec may name that this build does not drive: specs of the paper's cluster name
    // GPU memories `gpu` and PCIe channels `pcie`, simulated on the virtual clock.
    #[cfg(not(feature = "wgpu"))]
    r.add_known(Role::Compute, "wgpu", "the wgpu backend (a build with the `wgpu` feature)")?;
    #[cfg(not(feature = "opencl"))]
    r.add_known(Role::Compute, "opencl", "the OpenCL backend (a build with the `opencl` feature)")?;
    for (role, name, note) in [
        (Role::Memory, "gpu", "GPU memory of the wgpu or OpenCL backend"),
        (Role::Channel, "pcie", "host<->GPU copies of the wgpu or OpenCL backend"),
        (Role::Channel, "tcp", "the TCP backend"),
    ] {
        r.add_known(role, name, note)?;
    }
    Ok(r)
}
