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
    /// MSAA samples of `targets` (4 where the format allows, else 1).
    pub samples: u32,
}

impl WindowSurface {
    /// Opens the GPU for `window` and configures an sRGB swap chain of its size.
    pub fn new(window: Arc<Window>) -> Result<WindowSurface, RenderError> {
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
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: match std::env::var("FMX_PM").as_deref() {
                Ok("imm") => wgpu::PresentMode::Immediate,
                Ok("mail") => wgpu::PresentMode::Mailbox,
                Ok("fifo") => wgpu::PresentMode::Fifo,
                _ => wgpu::PresentMode::AutoVsync,
            },
            desired_maximum_frame_latency: std::env::var("FMX_LAT")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(2),
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
        };
        surface.configure(&gpu.device, &config);
        let samples = gpu.best_sample_count(format, 4);
        let targets = FrameTargets::new(&gpu.device, config.width, config.height, format, samples);
        Ok(WindowSurface {
            window,
            surface,
            config,
            gpu,
            targets,
            samples,
        })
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
