//! The orbit camera of the 3-D view.

use glam::{Mat4, Vec3};

/// A camera on a sphere around `target`: `yaw` turns it about the vertical axis (0 looks
/// at the face from the front, positive moves it to the face's left, the viewer's right),
/// `pitch` raises it, `distance` is the sphere's radius, in model units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub distance: f32,
    pub target: Vec3,
    pub fov_y_deg: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            distance: 5.6,
            target: Vec3::new(0.0, -0.2, -0.35),
            fov_y_deg: 30.0,
        }
    }
}

impl OrbitCamera {
    pub const MIN_DISTANCE: f32 = 1.5;
    pub const MAX_DISTANCE: f32 = 30.0;

    pub fn eye(&self) -> Vec3 {
        let (y, p) = (self.yaw_deg.to_radians(), self.pitch_deg.to_radians());
        self.target + self.distance * Vec3::new(p.cos() * y.sin(), p.sin(), p.cos() * y.cos())
    }

    pub fn view(&self) -> Mat4 {
        glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y)
    }

    /// Perspective with depth in [0, 1], as wgpu expects.
    pub fn projection(&self, aspect: f32) -> Mat4 {
        glam::camera::rh::proj::directx::perspective(
            self.fov_y_deg.to_radians(),
            aspect.max(1e-3),
            0.1,
            100.0,
        )
    }

    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        self.projection(aspect) * self.view()
    }

    /// The key light's direction (toward the light), fixed to the viewer: from the front,
    /// above and to the left, whatever the orbit.
    pub fn light_direction(&self) -> Vec3 {
        let inv = self.view().inverse();
        inv.transform_vector3(Vec3::new(-0.45, 0.55, 1.0))
            .normalize()
    }

    /// Orbits by a drag of `dx`, `dy` pixels.
    pub fn drag(&mut self, dx: f32, dy: f32) {
        self.yaw_deg = (self.yaw_deg - dx * 0.4).rem_euclid(360.0);
        self.pitch_deg = (self.pitch_deg + dy * 0.4).clamp(-89.0, 89.0);
    }

    /// Zooms by wheel `steps` (positive zooms in).
    pub fn zoom(&mut self, steps: f32) {
        self.distance =
            (self.distance * 0.9f32.powf(steps)).clamp(Self::MIN_DISTANCE, Self::MAX_DISTANCE);
    }

    /// Pans the target in the view plane by a drag of `dx`, `dy` pixels in a view `height`
    /// pixels tall, so the point under the cursor follows it.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let inv = self.view().inverse();
        let per_pixel =
            2.0 * self.distance * (self.fov_y_deg.to_radians() / 2.0).tan() / height.max(1.0);
        let right = inv.transform_vector3(Vec3::X);
        let up = inv.transform_vector3(Vec3::Y);
        self.target += (-dx * right + dy * up) * per_pixel;
    }
}
