//! One-call headless rendering of the head to an image.

use image::RgbaImage;

use crate::candide::Params;
use crate::scene::HeadScene;

use super::{Gpu, HeadRenderer, Offscreen, OrbitCamera, RenderError, Wireframe, COLOR_FORMAT};

/// What a snapshot shows and how.
#[derive(Debug, Clone, Copy)]
pub struct SnapshotOptions {
    pub width: u32,
    pub height: u32,
    /// 1 (off) or 4; lowered to what the adapter supports.
    pub msaa: u32,
    pub wireframe: Wireframe,
    pub background: wgpu::Color,
}

impl Default for SnapshotOptions {
    fn default() -> Self {
        SnapshotOptions {
            width: 800,
            height: 800,
            msaa: 4,
            wireframe: Wireframe::Off,
            background: BACKGROUND,
        }
    }
}

/// The viewer's background (linear RGB): a dark blue-grey.
pub const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.018,
    g: 0.022,
    b: 0.03,
    a: 1.0,
};

/// A headless renderer bound to one image size: reuse it for many frames.
pub struct Snapshotter {
    pub renderer: HeadRenderer,
    pub offscreen: Offscreen,
    pub options: SnapshotOptions,
}

impl Snapshotter {
    pub fn new(
        gpu: &Gpu,
        scene: &HeadScene,
        options: SnapshotOptions,
    ) -> Result<Self, RenderError> {
        let samples = gpu.best_sample_count(COLOR_FORMAT, options.msaa);
        let offscreen = Offscreen::new(gpu, options.width, options.height, samples)?;
        let renderer = HeadRenderer::for_scene(gpu, scene, COLOR_FORMAT, samples);
        Ok(Snapshotter {
            renderer,
            offscreen,
            options,
        })
    }

    /// Draws one frame and returns it as an image.
    pub fn frame(
        &self,
        gpu: &Gpu,
        params: &Params,
        camera: &OrbitCamera,
    ) -> Result<RgbaImage, RenderError> {
        let mut encoder = self.encode(gpu, params, camera);
        self.offscreen.copy_out(&mut encoder);
        gpu.queue.submit([encoder.finish()]);
        self.offscreen.read_image(gpu)
    }

    /// Draws one frame and waits for the GPU to finish it, reading nothing back: what a
    /// frame costs (the benchmarks).
    pub fn draw(
        &self,
        gpu: &Gpu,
        params: &Params,
        camera: &OrbitCamera,
    ) -> Result<(), RenderError> {
        let encoder = self.encode(gpu, params, camera);
        gpu.queue.submit([encoder.finish()]);
        gpu.wait()
    }

    fn encode(&self, gpu: &Gpu, params: &Params, camera: &OrbitCamera) -> wgpu::CommandEncoder {
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        let aspect = self.offscreen.aspect();
        self.renderer
            .update(gpu, &mut encoder, params, camera, aspect);
        {
            let mut pass = self.offscreen.targets.begin_pass(
                &mut encoder,
                &self.offscreen.view,
                self.options.background,
            );
            self.renderer.draw(&mut pass, self.options.wireframe);
        }
        encoder
    }

    /// An empty frame of the same size (clear only), the benchmark's baseline.
    pub fn empty_frame(&self, gpu: &Gpu) -> Result<(), RenderError> {
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        drop(self.offscreen.targets.begin_pass(
            &mut encoder,
            &self.offscreen.view,
            self.options.background,
        ));
        gpu.queue.submit([encoder.finish()]);
        gpu.wait()
    }
}

/// Renders one image of the head.
pub fn render_image(
    gpu: &Gpu,
    scene: &HeadScene,
    params: &Params,
    camera: &OrbitCamera,
    options: SnapshotOptions,
) -> Result<RgbaImage, RenderError> {
    Snapshotter::new(gpu, scene, options)?.frame(gpu, params, camera)
}
