//! Headless render targets and read-back of rendered frames into images.

use image::RgbaImage;

use super::{FrameTargets, Gpu, RenderError, COLOR_FORMAT};

/// A colour texture to render into without a window, plus its depth/MSAA targets and a
/// read-back buffer whose rows are padded to wgpu's 256-byte copy alignment.
pub struct Offscreen {
    pub targets: FrameTargets,
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
    format: wgpu::TextureFormat,
}

impl Offscreen {
    pub fn new(gpu: &Gpu, width: u32, height: u32, samples: u32) -> Result<Self, RenderError> {
        Self::with_format(gpu, width, height, samples, COLOR_FORMAT)
    }

    /// An offscreen target of another 4-byte format (e.g. a window surface's BGRA, for a
    /// screenshot of the window drawn again off screen); read back as RGBA all the same.
    pub fn with_format(
        gpu: &Gpu,
        width: u32,
        height: u32,
        samples: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        let max = gpu.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size(width, height, max));
        }
        let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen colour"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let padded_row = (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("offscreen readback"),
            size: padded_row as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Offscreen {
            targets: FrameTargets::new(&gpu.device, width, height, format, samples),
            texture,
            view,
            readback,
            padded_row,
            format,
        })
    }

    pub fn aspect(&self) -> f32 {
        self.targets.width as f32 / self.targets.height as f32
    }

    /// Copies the colour texture into the read-back buffer (record after the passes).
    pub fn copy_out(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.targets.height),
                },
            },
            wgpu::Extent3d {
                width: self.targets.width,
                height: self.targets.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Maps the read-back buffer (after a submit that ran [`Self::copy_out`]) into an image.
    pub fn read_image(&self, gpu: &Gpu) -> Result<RgbaImage, RenderError> {
        let bytes = map_read(gpu, &self.readback)?;
        let (w, h) = (self.targets.width, self.targets.height);
        let mut pixels = Vec::with_capacity((4 * w * h) as usize);
        for row in bytes.chunks_exact(self.padded_row as usize) {
            pixels.extend_from_slice(&row[..(4 * w) as usize]);
        }
        if matches!(
            self.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        ) {
            for p in pixels.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        RgbaImage::from_raw(w, h, pixels).ok_or_else(|| RenderError::Readback("short image".into()))
    }
}

/// Maps a `MAP_READ` buffer, waits for the GPU, and copies its bytes out.
pub(crate) fn map_read(gpu: &Gpu, buffer: &wgpu::Buffer) -> Result<Vec<u8>, RenderError> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    gpu.wait()?;
    rx.recv()
        .map_err(|e| RenderError::Readback(e.to_string()))?
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let bytes = buffer
        .get_mapped_range(..)
        .map_err(|e| RenderError::Readback(e.to_string()))?
        .to_vec();
    buffer.unmap();
    Ok(bytes)
}
