//! One GPU: the wgpu device and queue a node's memories, channels and compute devices
//! share, the buffers that hold blocks, and what a WGSL kernel is given.

use parking_lot::Mutex;
use std::collections::HashMap;
use std::sync::Arc;

/// A node's GPU.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pipelines: Mutex<HashMap<(String, String), Arc<wgpu::ComputePipeline>>>,
    /// An error no scope caught (wgpu's default would panic): reported by the next wait.
    uncaught: Arc<Mutex<Option<String>>>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("adapter", &self.info.name).field("backend", &self.info.backend).finish()
    }
}

/// A block in GPU memory: `len` bytes at the start of `buffer` (whose size is `len` rounded
/// up to 4, as storage buffers need).
#[derive(Debug)]
pub struct GpuBuffer {
    pub buffer: wgpu::Buffer,
    pub len: u64,
}

impl Gpu {
    /// The adapter whose name contains `name`, else the first by kind (discrete, integrated,
    /// virtual, CPU).
    pub fn open(backends: wgpu::Backends, name: Option<&str>) -> Result<Gpu, String> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Cpu => 3,
            wgpu::DeviceType::Other => 4,
        };
        let names: Vec<String> = adapters.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().backend)).collect();
        let adapter = match name {
            Some(n) => adapters.into_iter().find(|a| a.get_info().name.contains(n)).ok_or_else(|| {
                format!("no adapter's name contains `{n}`; found: {}", if names.is_empty() { "none".into() } else { names.join(", ") })
            })?,
            None => adapters.into_iter().min_by_key(rank).ok_or(
                "no GPU adapter: install a Vulkan driver (on a machine without a GPU, Mesa's lavapipe: `apt-get install mesa-vulkan-drivers`)",
            )?,
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("kairos"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| format!("{}: cannot open the device: {e}", info.name))?;
        let uncaught = Arc::new(Mutex::new(None));
        let u = uncaught.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            u.lock().get_or_insert(e.to_string());
        }));
        Ok(Gpu { device, queue, info, pipelines: Mutex::new(HashMap::new()), uncaught })
    }

    /// Waits until the queue is idle.
    pub fn wait(&self) -> Result<(), String> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("{}: {e}", self.info.name))?;
        match self.uncaught.lock().take() {
            Some(e) => Err(format!("{}: {e}", self.info.name)),
            None => Ok(()),
        }
    }
}

impl kairos_backend_sdk::HostCopies for Gpu {
    type Buffer = GpuBuffer;
    /// A storage buffer holding `bytes`.
    fn upload(&self, bytes: &[u8]) -> Result<GpuBuffer, String> {
        let size = (bytes.len() as u64).div_ceil(4).max(1) * 4;
        let max = self.device.limits().max_buffer_size;
        if size > max {
            return Err(format!("{}: a block of {} bytes exceeds its largest buffer ({max} bytes)", self.info.name, bytes.len()));
        }
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kairos block"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let whole = bytes.len() / 4 * 4;
        if whole > 0 {
            self.queue.write_buffer(&buffer, 0, &bytes[..whole]);
        }
        if whole < bytes.len() {
            let mut tail = [0u8; 4];
            tail[..bytes.len() - whole].copy_from_slice(&bytes[whole..]);
            self.queue.write_buffer(&buffer, whole as u64, &tail);
        }
        self.queue.submit([]);
        self.wait()?;
        Ok(GpuBuffer { buffer, len: bytes.len() as u64 })
    }

    /// The bytes of `b`, read back through a mappable staging buffer.
    fn download(&self, b: &GpuBuffer) -> Result<Vec<u8>, String> {
        let size = b.buffer.size();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kairos download"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("kairos download") });
        enc.copy_buffer_to_buffer(&b.buffer, 0, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| format!("{}: the mapping never finished: {e}", self.info.name))?
            .map_err(|e| format!("{}: cannot map: {e}", self.info.name))?;
        let bytes = {
            let view = staging.slice(..).get_mapped_range().map_err(|e| format!("{}: {e}", self.info.name))?;
            view[..b.len as usize].to_vec()
        };
        staging.unmap();
        Ok(bytes)
    }
}

impl Gpu {
    /// An empty storage buffer of `len` bytes, for a kernel to write.
    pub fn scratch(&self, len: u64) -> GpuBuffer {
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kairos output"),
            size: len.div_ceil(4).max(1) * 4,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        GpuBuffer { buffer, len }
    }

    /// The compute pipeline of `entry` in WGSL `source`, compiled once per GPU.
    pub fn pipeline(&self, source: &str, entry: &str) -> Result<Arc<wgpu::ComputePipeline>, String> {
        let key = (source.to_string(), entry.to_string());
        if let Some(p) = self.pipelines.lock().get(&key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module =
            self.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(entry), source: wgpu::ShaderSource::Wgsl(source.into()) });
        let p = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(format!("WGSL kernel `{entry}` does not compile on {}: {e}", self.info.name));
        }
        let p = Arc::new(p);
        self.pipelines.lock().insert(key, p.clone());
        Ok(p)
    }
}

/// What a WGSL kernel is given, besides its job's context: the GPU it runs on.
#[derive(Debug)]
pub struct WgpuCtx {
    pub gpu: Arc<Gpu>,
}

impl WgpuCtx {
    /// Runs `entry` of `source` over `groups` workgroups, its bind group 0 the buffers in
    /// order (binding i = buffers[i]), and waits for it.
    pub fn dispatch(&self, source: &str, entry: &str, buffers: &[&wgpu::Buffer], groups: (u32, u32, u32)) -> Result<(), String> {
        let gpu = &self.gpu;
        let pipeline = gpu.pipeline(source, entry)?;
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry<'_>> =
            buffers.iter().enumerate().map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() }).collect();
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(entry), layout: &layout, entries: &entries });
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(entry) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(entry), timestamp_writes: None });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(groups.0, groups.1, groups.2);
        }
        gpu.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(format!("dispatching `{entry}` on {}: {e}", gpu.info.name));
        }
        gpu.wait()
    }
}
