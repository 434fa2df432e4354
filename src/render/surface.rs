//! A window's swap chain with the head's depth/MSAA targets, sized with the window.

use std::sync::Arc;

use winit::window::Window;

use super::{FrameTargets, Gpu, RenderError};

/// The GPU, a surface on a window, its configuration and matching frame targets.
pub struct WindowSurface {
    pub window: Arc<Window>,
    pub surface: wgpu::Surface<'static>,
    pub config: wgpu::SurfaceConfiguration,
    pub gpu: Gpu,
    pub targets: FrameTargets,
    /// MSAA samples of `targets`.
    pub samples: u32,
    /// The swap-chain images can be copied into (a cached layer is copied onto them).
    pub copy_dst: bool,
}

impl WindowSurface {
    /// Opens the GPU for `window` and configures an sRGB swap chain of its size, with
    /// the MSAA samples `samples` asks for this adapter (1 or 4; 4 only where the
    /// format allows it). The present mode is Mailbox where offered (no tearing, and a
    /// frame drawn late replaces the one waiting instead of queueing behind it), else
    /// Fifo; one frame in flight.
    pub fn new(
        window: Arc<Window>,
        samples: impl FnOnce(&wgpu::AdapterInfo) -> u32,
    ) -> Result<WindowSurface, RenderError> {
        let instance = Gpu::instance();
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| RenderError::Surface(e.to_string()))?;
        let gpu = Gpu::with_instance(instance, Some(&surface))?;
        let caps = surface.get_capabilities(&gpu.adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| RenderError::Surface("the surface offers no format".into()))?;
        let size = window.inner_size();
        let copy_dst = caps.usages.contains(wgpu::TextureUsages::COPY_DST);
        let mut usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
        if copy_dst {
            usage |= wgpu::TextureUsages::COPY_DST;
        }
        let present_mode = if caps.present_modes.contains(&wgpu::PresentMode::Mailbox) {
            wgpu::PresentMode::Mailbox
        } else {
            wgpu::PresentMode::Fifo
        };
        let config = wgpu::SurfaceConfiguration {
            usage,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode,
            desired_maximum_frame_latency: 1,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
        };
        surface.configure(&gpu.device, &config);
        let samples = gpu.best_sample_count(format, samples(&gpu.adapter.get_info()));
        let targets = FrameTargets::new(&gpu.device, config.width, config.height, format, samples);
        Ok(WindowSurface {
            window,
            surface,
            config,
            gpu,
            targets,
            samples,
            copy_dst,
        })
    }

    /// Changes the MSAA samples (remaking the targets); the head's pipelines must be
    /// remade for them too.
    pub fn set_samples(&mut self, samples: u32) {
        self.samples = self.gpu.best_sample_count(self.config.format, samples);
        self.resize(self.config.width, self.config.height);
    }

    pub fn format(&self) -> wgpu::TextureFormat {
        self.config.format
    }

    /// Follows a window resize: reconfigures the swap chain and remakes the targets.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.config.width = width.max(1);
        self.config.height = height.max(1);
        self.surface.configure(&self.gpu.device, &self.config);
        self.targets = FrameTargets::new(
            &self.gpu.device,
            self.config.width,
            self.config.height,
            self.config.format,
            self.samples,
        );
    }

    /// The next swap-chain texture; `None` (after reconfiguring a lost or outdated
    /// surface) when this frame cannot be drawn.
    pub fn next_frame(&self) -> Option<wgpu::SurfaceTexture> {
        match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f)
            | wgpu::CurrentSurfaceTexture::Suboptimal(f) => Some(f),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.gpu.device, &self.config);
                None
            }
            _ => None,
        }
    }

    /// Hands a drawn frame to the window, then lets the device retire finished work.
    /// Without the poll nothing submitted is ever reclaimed: wgpu frees command buffers,
    /// staging memory and the driver's per-submission allocations only when a poll sees
    /// their submission done, and a window loop that never waits on the GPU never polls
    /// (lavapipe then grows by about 330 KB a frame).
    pub fn present(&self, frame: wgpu::SurfaceTexture) {
        self.window.pre_present_notify();
        self.gpu.queue.present(frame);
        // A non-blocking poll: a failure here (a lost device) shows on the next frame.
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
    }
}
