//! kairos-pathtracer: the out-of-core path tracer on the kairos runtime, and the `kairos`
//! command line.

pub mod agreement;
pub mod bench_trace;
pub mod block;
pub mod calibrate;
pub mod camera;
pub mod cli;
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
    for (role, name, note) in [
        (Role::Compute, "wgpu", "the wgpu backend"),
        (Role::Compute, "opencl", "the OpenCL backend"),
        (Role::Memory, "gpu", "GPU memory of the wgpu or OpenCL backend"),
        (Role::Channel, "pcie", "host<->GPU copies of the wgpu or OpenCL backend"),
        (Role::Channel, "tcp", "the TCP backend"),
    ] {
        r.add_known(role, name, note)?;
    }
    Ok(r)
}
