//! Adapter and device setup, for a window surface or headless.

/// Why the GPU could not be used.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU adapter found ({0}); on Debian install mesa-vulkan-drivers for the software Vulkan driver lavapipe")]
    NoAdapter(String),
    #[error("the GPU refused the device: {0}")]
    Device(String),
    #[error("cannot create a window surface: {0}")]
    Surface(String),
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
    #[error("invalid image size {0}x{1}: width and height must be between 1 and {2}")]
    Size(u32, u32, u32),
}

/// The wgpu instance, adapter, device and queue.
pub struct Gpu {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

impl Gpu {
    /// Creates an instance with the backends this build supports (Vulkan), honouring
    /// `WGPU_BACKEND` and friends.
    pub fn instance() -> wgpu::Instance {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // Debian's validation layer rejects naga's SPIR-V; keep debug builds usable.
        desc.flags.remove(wgpu::InstanceFlags::VALIDATION);
        wgpu::Instance::new(desc)
    }

    /// Headless: any adapter, preferring a real GPU, falling back to lavapipe.
    pub fn headless() -> Result<Gpu, RenderError> {
        Self::with_instance(Self::instance(), None)
    }

    /// An adapter that can present to `surface`.
    pub fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Gpu, RenderError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: surface,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let limits = wgpu::Limits::default().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("facemirror"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        // wgpu's default handler panics; report validation errors as one line instead.
        device.on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| {
            let text = e.to_string().replace('\n', " ");
            eprintln!("facemirror: GPU error: {text}");
        }));
        Ok(Gpu {
            instance,
            adapter,
            device,
            queue,
        })
    }

    /// "name (backend, device type)" of the adapter, for logs and benchmarks.
    pub fn describe(&self) -> String {
        let info = self.adapter.get_info();
        format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
    }

    /// The largest supported sample count of `candidates` for `format` (1 always works).
    pub fn best_sample_count(&self, format: wgpu::TextureFormat, wanted: u32) -> u32 {
        let flags = self.adapter.get_texture_format_features(format).flags;
        [wanted, 4, 2, 1]
            .into_iter()
            .filter(|&s| s <= wanted)
            .find(|&s| s == 1 || flags.sample_count_supported(s))
            .unwrap_or(1)
    }

    pub fn wait(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }
}
