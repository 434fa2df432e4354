//! CPU reference of the deformation, the pose and the vertex normals. The vertex shader
//! (`shaders/head.wgsl`) computes the same quantities; tests hold the two together.

use glam::{Mat3, Vec3};

use super::{CandideModel, Params, Pose};

/// `R = Rz(rz) · Ry(ry) · Rx(rx)`: pitch about x first, then yaw about y, then roll about
/// z, each counter-clockwise looking down its positive axis (right-hand rule).
pub fn rotation_matrix(r: Vec3) -> Mat3 {
    Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x)
}

/// The linear deformation basis: neutral positions and one dense delta per unit and vertex.
///
/// `deltas[u * n + v]` is the displacement of vertex `v` per unit weight of unit `u`,
/// where units are the AUs in file order followed by the SUs. A vertex listed twice in a
/// unit gets the sum of both entries.
#[derive(Debug, Clone, PartialEq)]
pub struct DeformBasis {
    pub base: Vec<Vec3>,
    pub deltas: Vec<Vec3>,
    pub n_au: usize,
    pub n_su: usize,
}

impl DeformBasis {
    pub fn from_model(model: &CandideModel) -> Self {
        let n = model.vertices.len();
        let n_units = model.aus.len() + model.sus.len();
        let mut deltas = vec![Vec3::ZERO; n_units * n];
        for (u, unit) in model.aus.iter().chain(&model.sus).enumerate() {
            for &(v, d) in &unit.deltas {
                deltas[u * n + v as usize] += d;
            }
        }
        DeformBasis {
            base: model.vertices.clone(),
            deltas,
            n_au: model.aus.len(),
            n_su: model.sus.len(),
        }
    }

    pub fn n_vertices(&self) -> usize {
        self.base.len()
    }

    pub fn n_units(&self) -> usize {
        self.n_au + self.n_su
    }

    /// The delta of one vertex for one unit (AUs first, then SUs).
    pub fn delta(&self, unit: usize, vertex: usize) -> Vec3 {
        self.deltas[unit * self.base.len() + vertex]
    }

    /// The weights in basis order: AUs then SUs.
    pub fn weights(&self, params: &Params) -> Vec<f32> {
        let mut w = vec![0.0; self.n_units()];
        for (i, &a) in params.au.iter().take(self.n_au).enumerate() {
            w[i] = a;
        }
        for (i, &s) in params.su.iter().take(self.n_su).enumerate() {
            w[self.n_au + i] = s;
        }
        w
    }

    /// `base + Σ su·SU + Σ au·AU`, before the pose.
    pub fn shape(&self, params: &Params) -> Vec<Vec3> {
        let w = self.weights(params);
        let n = self.base.len();
        let mut out = self.base.clone();
        for (u, &wu) in w.iter().enumerate() {
            if wu == 0.0 {
                continue;
            }
            for (p, d) in out.iter_mut().zip(&self.deltas[u * n..(u + 1) * n]) {
                *p += wu * *d;
            }
        }
        out
    }

    /// The deformed shape moved by `pose`.
    pub fn posed(&self, params: &Params, pose: &Pose) -> Vec<Vec3> {
        let m = pose.matrix();
        self.shape(params)
            .into_iter()
            .map(|p| m.transform_point3(p))
            .collect()
    }
}

/// For every vertex, the triangles around it as the pairs `(b, c)` such that `(v, b, c)`
/// is a counter-clockwise triangle. The shader sums `(b − v) × (c − v)` over the fan, so
/// the normal follows whatever deformation moved `v`, `b` and `c`.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexFans {
    /// `pairs[offsets[v]..offsets[v + 1]]` is vertex `v`'s fan.
    pub offsets: Vec<u32>,
    pub pairs: Vec<[u32; 2]>,
}

impl VertexFans {
    pub fn new(n_vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let mut count = vec![0u32; n_vertices + 1];
        for t in triangles {
            for &v in t {
                count[v as usize + 1] += 1;
            }
        }
        for i in 0..n_vertices {
            count[i + 1] += count[i];
        }
        let offsets = count.clone();
        let mut fill = count;
        let mut pairs = vec![[0, 0]; triangles.len() * 3];
        for &[a, b, c] in triangles {
            for (v, p, q) in [(a, b, c), (b, c, a), (c, a, b)] {
                pairs[fill[v as usize] as usize] = [p, q];
                fill[v as usize] += 1;
            }
        }
        VertexFans { offsets, pairs }
    }

    pub fn fan(&self, v: usize) -> &[[u32; 2]] {
        &self.pairs[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// Area-weighted vertex normals of `positions` over `fans` (zero-area fans give +z).
pub fn vertex_normals(positions: &[Vec3], fans: &VertexFans) -> Vec<Vec3> {
    (0..positions.len())
        .map(|v| {
            let p = positions[v];
            let sum: Vec3 = fans
                .fan(v)
                .iter()
                .map(|&[b, c]| (positions[b as usize] - p).cross(positions[c as usize] - p))
                .sum();
            sum.try_normalize().unwrap_or(Vec3::Z)
        })
        .collect()
}
