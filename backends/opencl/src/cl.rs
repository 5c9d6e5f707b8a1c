//! One OpenCL device: the context and queue a node's memories, channels and compute devices
//! share, the buffers that hold blocks, and what an OpenCL C kernel is given.

use opencl3::command_queue::CommandQueue;
use opencl3::context::Context;
use opencl3::device::{CL_DEVICE_TYPE_ALL, CL_DEVICE_TYPE_GPU, Device};
use opencl3::kernel::{ExecuteKernel, Kernel};
use opencl3::memory::{Buffer, CL_MEM_READ_WRITE};
use opencl3::program::Program;
use opencl3::types::CL_BLOCKING;
use parking_lot::Mutex;
use std::collections::HashMap;
use std::sync::Arc;

/// A node's OpenCL device.
pub struct Cl {
    pub context: Context,
    pub queue: CommandQueue,
    pub device: Device,
    /// `platform: device`, for messages.
    pub name: String,
    programs: Mutex<HashMap<String, Arc<Program>>>,
}

impl std::fmt::Debug for Cl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cl").field("device", &self.name).finish()
    }
}

/// A block in device memory: `len` bytes at the start of `buffer` (at least one byte long).
#[derive(Debug)]
pub struct ClBuffer {
    pub buffer: Buffer<u8>,
    pub len: u64,
}

impl Cl {
    /// The first device (a GPU before any other) of the first platform whose names contain
    /// `platform` and `device`.
    pub fn open(platform: Option<&str>, device: Option<&str>) -> Result<Cl, String> {
        let platforms = opencl3::platform::get_platforms().map_err(|e| {
            format!("no OpenCL platform ({e}): install an OpenCL driver (on a machine without a GPU, PoCL: `apt-get install pocl-opencl-icd`)")
        })?;
        let mut seen = Vec::new();
        let mut best: Option<(bool, Device, String)> = None;
        for p in &platforms {
            let pname = p.name().unwrap_or_default();
            if platform.is_some_and(|want| !pname.contains(want)) {
                seen.push(pname);
                continue;
            }
            for id in p.get_devices(CL_DEVICE_TYPE_ALL).unwrap_or_default() {
                let d = Device::new(id);
                let dname = d.name().unwrap_or_default();
                seen.push(format!("{pname}: {dname}"));
                if device.is_some_and(|want| !dname.contains(want)) {
                    continue;
                }
                let gpu = d.dev_type().is_ok_and(|t| t & CL_DEVICE_TYPE_GPU != 0);
                if best.as_ref().is_none_or(|b| gpu && !b.0) {
                    best = Some((gpu, d, format!("{pname}: {dname}")));
                }
            }
        }
        let (_, device, name) =
            best.ok_or_else(|| format!("no OpenCL device matches; found: {}", if seen.is_empty() { "none".into() } else { seen.join(", ") }))?;
        let context = Context::from_device(&device).map_err(|e| format!("{name}: cannot create a context: {e}"))?;
        let queue = CommandQueue::create_default(&context, 0).map_err(|e| format!("{name}: cannot create a queue: {e}"))?;
        Ok(Cl { context, queue, device, name, programs: Mutex::new(HashMap::new()) })
    }

    /// An uninitialised device buffer of `len` bytes, for a kernel to write.
    pub fn scratch(&self, len: u64) -> Result<ClBuffer, String> {
        let max = self.device.max_mem_alloc_size().unwrap_or(u64::MAX);
        if len > max {
            return Err(format!("{}: a block of {len} bytes exceeds its largest buffer ({max} bytes)", self.name));
        }
        // SAFETY: no host pointer is given (null), so OpenCL allocates the buffer itself.
        let buffer = unsafe { Buffer::<u8>::create(&self.context, CL_MEM_READ_WRITE, len.max(1) as usize, std::ptr::null_mut()) }
            .map_err(|e| format!("{}: cannot allocate {len} bytes: {e}", self.name))?;
        Ok(ClBuffer { buffer, len })
    }

    /// The program of OpenCL C `source`, built once per device.
    pub fn program(&self, source: &str) -> Result<Arc<Program>, String> {
        if let Some(p) = self.programs.lock().get(source) {
            return Ok(p.clone());
        }
        let p = Program::create_and_build_from_source(&self.context, source, "")
            .map_err(|e| format!("an OpenCL C kernel does not build on {}: {e}", self.name))?;
        let p = Arc::new(p);
        self.programs.lock().insert(source.to_string(), p.clone());
        Ok(p)
    }
}

impl kairos_backend_sdk::HostCopies for Cl {
    type Buffer = ClBuffer;
    /// A device buffer holding `bytes`.
    fn upload(&self, bytes: &[u8]) -> Result<ClBuffer, String> {
        let mut b = self.scratch(bytes.len() as u64)?;
        if !bytes.is_empty() {
            // SAFETY: `b.buffer` holds at least `bytes.len()` bytes, the write is blocking, so
            // `bytes` outlives it, and nothing else uses the new buffer yet.
            unsafe { self.queue.enqueue_write_buffer(&mut b.buffer, CL_BLOCKING, 0, bytes, &[]) }
                .map_err(|e| format!("{}: write: {e}", self.name))?;
        }
        Ok(b)
    }

    /// The bytes of `b`.
    fn download(&self, b: &ClBuffer) -> Result<Vec<u8>, String> {
        let mut out = vec![0u8; b.len as usize];
        if !out.is_empty() {
            // SAFETY: the buffer holds `b.len` bytes, `out` is that long, the read is blocking.
            unsafe { self.queue.enqueue_read_buffer(&b.buffer, CL_BLOCKING, 0, &mut out, &[]) }.map_err(|e| format!("{}: read: {e}", self.name))?;
        }
        Ok(out)
    }
}

/// What an OpenCL C kernel is given, besides its job's context: the device it runs on, and
/// its kernel objects (one set per compute device: an OpenCL kernel is not shareable).
#[derive(Debug)]
pub struct ClCtx {
    pub cl: Arc<Cl>,
    kernels: HashMap<(String, String), Kernel>,
}

impl ClCtx {
    pub fn new(cl: Arc<Cl>) -> ClCtx {
        ClCtx { cl, kernels: HashMap::new() }
    }

    /// Runs kernel `entry` of `source` over `global` work items (rounded up to a multiple of 64,
    /// so the kernel must ignore items past its work), its arguments the buffers
    /// in order and then the `u32`s, and waits for it.
    pub fn dispatch(&mut self, source: &str, entry: &str, buffers: &[&Buffer<u8>], scalars: &[u32], global: usize) -> Result<(), String> {
        let key = (source.to_string(), entry.to_string());
        if !self.kernels.contains_key(&key) {
            let program = self.cl.program(source)?;
            let k = Kernel::create(&program, entry).map_err(|e| format!("no kernel `{entry}` on {}: {e}", self.cl.name))?;
            self.kernels.insert(key.clone(), k);
        }
        let kernel = &self.kernels[&key];
        let mut run = ExecuteKernel::new(kernel);
        for b in buffers {
            // SAFETY: a buffer argument is a `__global` pointer; the kernel's signature is the
            // caller's to match, as OpenCL checks the argument's size.
            unsafe { run.set_arg(*b) };
        }
        for s in scalars {
            // SAFETY: as above, a `uint` argument.
            unsafe { run.set_arg(s) };
        }
        // Work-groups of 64: left to the driver, PoCL makes groups of one item, which runs
        // the kernel one item at a time. The kernel ignores items past its work.
        run.set_global_work_size(global.max(1).div_ceil(64) * 64).set_local_work_size(64);
        // SAFETY: every argument is set and lives until `finish` returns below.
        unsafe { run.enqueue_nd_range(&self.cl.queue) }.map_err(|e| format!("running `{entry}` on {}: {e}", self.cl.name))?;
        self.cl.queue.finish().map_err(|e| format!("running `{entry}` on {}: {e}", self.cl.name))
    }
}
