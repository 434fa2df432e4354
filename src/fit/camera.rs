//! The weak-perspective camera shared by the fitter, the overlay and `fit --draw`: a
//! model point `p` (CANDIDE units, y up) deformed by the units and turned by
//! `R = Rz·Ry·Rx` lands at image pixel `u = tx + s·(R p)ₓ`, `v = ty − s·(R p)ᵧ`, with
//! `R`'s derivatives for the Jacobian.

use nalgebra::DVector;

use super::POSE_LEN;
use crate::candide::{DeformBasis, Params, Pose};

pub(super) fn rot(rx: f64, ry: f64, rz: f64) -> [[f64; 9]; 4] {
    let (sx, cx) = rx.sin_cos();
    let (sy, cy) = ry.sin_cos();
    let (sz, cz) = rz.sin_cos();
    let rxm = [1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx];
    let rym = [cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy];
    let rzm = [cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0];
    let drx = [0.0, 0.0, 0.0, 0.0, -sx, -cx, 0.0, cx, -sx];
    let dry = [-sy, 0.0, cy, 0.0, 0.0, 0.0, -cy, 0.0, -sy];
    let drz = [-sz, -cz, 0.0, cz, -sz, 0.0, 0.0, 0.0, 0.0];
    let mul = |a: &[f64; 9], b: &[f64; 9]| {
        let mut o = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                o[i * 3 + j] = (0..3).map(|k| a[i * 3 + k] * b[k * 3 + j]).sum();
            }
        }
        o
    };
    [
        mul(&rzm, &mul(&rym, &rxm)),
        mul(&rzm, &mul(&rym, &drx)),
        mul(&rzm, &mul(&dry, &rxm)),
        mul(&drz, &mul(&rym, &rxm)),
    ]
}

/// `[rx, ry, rz, s, tx, ty]` of a parameter set.
pub(super) fn pose_theta(p: &Params) -> [f64; POSE_LEN] {
    let (r, t) = (p.pose.rotation, p.pose.translation);
    [
        r.x as f64,
        r.y as f64,
        r.z as f64,
        p.pose.scale as f64,
        t.x as f64,
        t.y as f64,
    ]
}

/// Image positions of pre-pose points under the pose in `theta[..6]`.
pub(super) fn project(theta: &DVector<f64>, pts: &[[f64; 3]]) -> Vec<[f64; 2]> {
    let [rm, ..] = rot(theta[0], theta[1], theta[2]);
    pts.iter()
        .map(|&p| {
            let v = proj(&rm, p);
            [theta[4] + theta[3] * v[0], theta[5] + theta[3] * v[1]]
        })
        .collect()
}

/// The first two rows of `R·p` with the image's y flip: `(Rp)ₓ, −(Rp)ᵧ`.
#[inline]
pub(super) fn proj(r: &[f64; 9], p: [f64; 3]) -> [f64; 2] {
    [
        r[0] * p[0] + r[1] * p[1] + r[2] * p[2],
        -(r[3] * p[0] + r[4] * p[1] + r[5] * p[2]),
    ]
}

/// Projects the deformed model's vertices with the fitted pose (for drawing).
pub fn project_vertices(basis: &DeformBasis, params: &Params) -> Vec<[f64; 2]> {
    let shape: Vec<[f64; 3]> = basis
        .shape(&Params {
            pose: Pose::default(),
            ..params.clone()
        })
        .iter()
        .map(|p| [p.x as f64, p.y as f64, p.z as f64])
        .collect();
    project(&DVector::from_vec(pose_theta(params).to_vec()), &shape)
}
