//! The side panel drawn into a texture of its own and copied onto every frame.
//!
//! On a CPU adapter (lavapipe) egui's thousands of small text triangles cost several
//! times the head (measured: the panel ~30 ms a frame, the head ~8 ms, at 1280×760), yet
//! the panel only needs to change a few times a second. So the panel's primitives are
//! painted into this layer when due, and every frame copies the layer's panel rectangle
//! onto the swap-chain image (a memory copy, no shading); what egui draws over the head
//! (hints, messages) is drawn directly each frame by a second egui renderer.

use std::time::{Duration, Instant};

/// The panel's own texture, renderer and repaint clock.
pub struct PanelLayer {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    size: (u32, u32),
    format: wgpu::TextureFormat,
    pub renderer: egui_wgpu::Renderer,
    /// How often the panel is repainted (zero: every frame).
    pub interval: Duration,
    painted_at: Option<Instant>,
}

fn layer_texture(
    device: &wgpu::Device,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
) -> (wgpu::Texture, wgpu::TextureView) {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("panel layer"),
        size: wgpu::Extent3d {
            width: width.max(1),
            height: height.max(1),
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = texture.create_view(&Default::default());
    (texture, view)
}

impl PanelLayer {
    pub fn new(
        device: &wgpu::Device,
        size: (u32, u32),
        format: wgpu::TextureFormat,
        options: egui_wgpu::RendererOptions,
    ) -> Self {
        let (texture, view) = layer_texture(device, size, format);
        PanelLayer {
            texture,
            view,
            size,
            format,
            renderer: egui_wgpu::Renderer::new(device, format, options),
            interval: Duration::ZERO,
            painted_at: None,
        }
    }

    /// Whether the panel should be repainted now: when its interval has passed, when
    /// `forced` (input over the panel, a resize, a screenshot), or before its first paint.
    pub fn due(&self, forced: bool) -> bool {
        forced || self.painted_at.is_none_or(|t| t.elapsed() >= self.interval)
    }

    /// Follows the window's size (the next paint is then forced by [`Self::due`]'s
    /// caller).
    pub fn resize(&mut self, device: &wgpu::Device, size: (u32, u32)) {
        if size != self.size {
            (self.texture, self.view) = layer_texture(device, size, self.format);
            self.size = size;
            self.painted_at = None;
        }
    }

    /// Records the panel's primitives into the layer, over `background`.
    pub fn paint(
        &mut self,
        gpu: &crate::render::Gpu,
        encoder: &mut wgpu::CommandEncoder,
        prims: &[egui::ClippedPrimitive],
        screen: &egui_wgpu::ScreenDescriptor,
        background: wgpu::Color,
    ) -> Vec<wgpu::CommandBuffer> {
        let buffers = self
            .renderer
            .update_buffers(&gpu.device, &gpu.queue, encoder, prims, screen);
        let mut pass = egui_pass(
            encoder,
            &self.view,
            wgpu::LoadOp::Clear(background),
            "panel layer pass",
        );
        self.renderer.render(&mut pass, prims, screen);
        drop(pass);
        self.painted_at = Some(Instant::now());
        buffers
    }

    /// Copies the rectangle `[x, y, w, h]` (physical pixels, clipped to both textures)
    /// from the layer onto `target` at the same place.
    pub fn copy_onto(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::Texture,
        [x, y, w, h]: [u32; 4],
    ) {
        let (tw, th) = (
            target.width().min(self.size.0),
            target.height().min(self.size.1),
        );
        let (x, y) = (x.min(tw), y.min(th));
        let (w, h) = (w.min(tw - x), h.min(th - y));
        if w == 0 || h == 0 {
            return;
        }
        let origin = wgpu::Origin3d { x, y, z: 0 };
        encoder.copy_texture_to_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyTextureInfo {
                texture: target,
                mip_level: 0,
                origin,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }
}

/// A render pass over `view` for egui's primitives (no depth), loading or clearing what
/// is there; detached from the encoder's borrow as egui-wgpu's `render` wants.
pub fn egui_pass(
    encoder: &mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
    label: &str,
) -> wgpu::RenderPass<'static> {
    encoder
        .begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(label),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        })
        .forget_lifetime()
}

/// Splits egui's primitives into the panel's (clipped to the right of `panel_left`,
/// in points) and the rest.
pub fn split_panel(
    prims: Vec<egui::ClippedPrimitive>,
    panel_left: f32,
) -> (Vec<egui::ClippedPrimitive>, Vec<egui::ClippedPrimitive>) {
    prims
        .into_iter()
        .partition(|p| p.clip_rect.min.x >= panel_left - 0.5)
}
