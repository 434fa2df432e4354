//! The closed head drawn around the CANDIDE-3 mask.
//!
//! The mask is an open surface: its outer rim runs over the skull, past the ears and
//! under the chin, and the lips leave a hole when the jaw drops. To look like a head from
//! any angle the mesh adds
//!
//! * a **shell** swept from every rim vertex around the back to a pole behind the head,
//!   with radii easing from the rim onto an ellipsoid,
//! * a **mouth pocket** behind the inner lip contour (teeth-coloured rim, dark inside),
//! * a **neck**, a capped elliptic cylinder under the skull.
//!
//! Every added vertex is deformed by the same linear basis as the mask: shell and pocket
//! vertices carry the interpolated deltas of the rim vertices they hang from, fading out
//! toward the pole, so a taller head or a dropped jaw stays closed.

use std::collections::HashMap;

use glam::{Vec2, Vec3, Vec4};

use super::layout::{complete_uvs, LEFT_EYE_OPENING, RIGHT_EYE_OPENING};
use super::{CandideModel, DeformBasis, Hairline, Subdivision, VertexFans};

/// Which part of the head a vertex or triangle belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshPart {
    Mask,
    Shell,
    Mouth,
    Neck,
}

/// The drawable head: the mask's vertices first, in model order, then the added ones.
#[derive(Debug, Clone)]
pub struct HeadMesh {
    /// Deformation basis over all head vertices (AUs then SUs).
    pub basis: DeformBasis,
    pub uvs: Vec<Vec2>,
    /// Per vertex: `[material, hair, mouth, teeth]` weights. `material` blends from the
    /// texture (0) to the flat material colour (1); the other three pick that colour.
    /// `hair` says where hair may grow (the mask and the shell); how much does is the
    /// [`Hairline`]'s coverage of the point (see [`HeadMesh::hair`]).
    pub surface: Vec<[f32; 4]>,
    /// The border between hair and skin on the shell.
    pub hairline: Hairline,
    /// Each vertex's neutral point on CANDIDE's own, unsmoothed triangles (the base
    /// itself at level 0): where the hairline is decided, as the painted texture decides
    /// it on the flat mask, so the two meet at the shell's rim.
    pub flat: Vec<Vec3>,
    /// Counter-clockwise seen from outside. The first `mask_triangles` are the model's.
    pub triangles: Vec<[u32; 3]>,
    pub mask_triangles: usize,
    pub n_model_vertices: usize,
    pub fans: VertexFans,
    pub parts: Vec<MeshPart>,
    /// Edges that subdivision keeps sharp: the lip line, the eyelid lines and the mouth
    /// pocket's rim.
    pub creases: Vec<[u32; 2]>,
    /// Loop subdivision steps from the CANDIDE-3 triangles (0: the model's own mesh).
    pub smooth_levels: u32,
    /// The mask's CANDIDE-3 edges, each once, for the wireframe: on a subdivided head,
    /// the chains of dense edges that run along them.
    pub wire_edges: Vec<[u32; 2]>,
}

/// Linear RGB of the hair on the shell (the renderer's and the exports').
pub const HAIR_COLOUR: glam::Vec3 = glam::Vec3::new(0.035, 0.018, 0.01);

/// Centre and radii of the ellipsoid the skull shell settles onto, in model units.
pub(super) const SKULL_CENTRE: Vec3 = Vec3::new(0.0, 0.15, -0.55);
const SKULL_RADIUS_X: f32 = 0.68;
const SKULL_RADIUS_UP: f32 = 0.98;
const SKULL_RADIUS_DOWN: f32 = 0.8;
const SKULL_RADIUS_BACK: f32 = 0.95;
const SHELL_RINGS: usize = 8;
/// The neck's half width and half depth: about 0.7 of the skull's width, as people's.
const NECK_RADIUS_X: f32 = 0.47;
const NECK_RADIUS_Z: f32 = 0.4;
const NECK_CENTRE_Z: f32 = -0.75;
const SHELL_SLOTS_PER_EDGE: usize = 3;

struct Builder {
    base: Vec<Vec3>,
    /// Per vertex, the model vertices whose deltas it carries, with weights.
    carries: Vec<Vec<(u32, f32)>>,
    uvs: Vec<Vec2>,
    surface: Vec<[f32; 4]>,
    parts: Vec<MeshPart>,
    triangles: Vec<[u32; 3]>,
    creases: Vec<[u32; 2]>,
}

impl Builder {
    fn vertex(
        &mut self,
        p: Vec3,
        carries: Vec<(u32, f32)>,
        uv: Vec2,
        surface: [f32; 4],
        part: MeshPart,
    ) -> u32 {
        self.base.push(p);
        self.carries.push(carries);
        self.uvs.push(uv);
        self.surface.push(surface);
        self.parts.push(part);
        (self.base.len() - 1) as u32
    }

    /// Adds a triangle, turning it so that its normal points away from `inside`.
    fn outward(&mut self, t: [u32; 3], inside: Vec3) {
        let [a, b, c] = t.map(|i| self.base[i as usize]);
        let n = (b - a).cross(c - a);
        let centroid = (a + b + c) / 3.0;
        if n.dot(centroid - inside) >= 0.0 {
            self.triangles.push(t);
        } else {
            self.triangles.push([t[0], t[2], t[1]]);
        }
    }
}

impl HeadMesh {
    /// Builds the head around `model` (whose vertices and texture coordinates may come
    /// from an edited OBJ; see [`super::import_neutral_obj`]).
    pub fn build(model: &CandideModel) -> HeadMesh {
        let n = model.vertices.len();
        let uvs = complete_uvs(model);
        let mut b = Builder {
            base: model.vertices.clone(),
            carries: (0..n as u32).map(|v| vec![(v, 1.0)]).collect(),
            uvs,
            // Hair may grow on the mask too: the texture shows there, but where the shell
            // blends from the rim's texture into flat colour the hair must not fade out.
            surface: vec![[0.0, 1.0, 0.0, 0.0]; n],
            parts: vec![MeshPart::Mask; n],
            triangles: Vec::new(),
            creases: Vec::new(),
        };

        // The .wfm lists its triangles clockwise seen from the front; draw them the other
        // way round, deciding by the majority so that a re-wound edited mesh also works.
        let front_facing = model
            .faces
            .iter()
            .filter(|f| {
                let [a, b, c] = f.map(|i| model.vertices[i as usize]);
                (b - a).cross(c - a).z > 0.0
            })
            .count();
        let flip = front_facing * 2 < model.faces.len();
        for f in &model.faces {
            b.triangles.push(if flip { [f[0], f[2], f[1]] } else { *f });
        }
        let mask_triangles = b.triangles.len();
        b.creases = eyelid_lines(&b.triangles);

        let loops = boundary_loops(&b.triangles);
        // The longest rim (by length) is the outer one; the others are openings.
        let length = |l: &Vec<u32>| -> f32 {
            (0..l.len())
                .map(|i| b.base[l[i] as usize].distance(b.base[l[(i + 1) % l.len()] as usize]))
                .sum()
        };
        let mut loops = loops;
        loops.sort_by(|a, c| length(c).total_cmp(&length(a)));
        if let Some(outer) = loops.first() {
            add_shell(&mut b, outer);
        }
        // A lip vertex is on the lower lip if the jaw drop moves it down.
        let jaw = model.au_index("Jaw drop").map(|i| &model.aus[i]);
        let lower_lip =
            |v: u32| jaw.is_some_and(|u| u.deltas.iter().any(|&(w, d)| w == v && d.y < 0.0));
        for opening in loops.iter().skip(1) {
            add_mouth_pocket(&mut b, opening, &lower_lip);
        }
        add_neck(&mut b);

        // Extend the basis: added vertices carry weighted model deltas.
        let model_basis = DeformBasis::from_model(model);
        let total = b.base.len();
        let n_units = model_basis.n_units();
        let mut deltas = vec![Vec3::ZERO; n_units * total];
        for u in 0..n_units {
            for (v, carries) in b.carries.iter().enumerate() {
                deltas[u * total + v] = carries
                    .iter()
                    .map(|&(m, w)| w * model_basis.delta(u, m as usize))
                    .sum();
            }
        }
        let basis = DeformBasis {
            base: b.base,
            deltas,
            n_au: model_basis.n_au,
            n_su: model_basis.n_su,
        };
        let fans = VertexFans::new(total, &b.triangles);
        let wire_edges = unique_edges(&b.triangles[..mask_triangles]);
        let flat = basis.base.clone();
        HeadMesh {
            wire_edges,
            basis,
            uvs: b.uvs,
            surface: b.surface,
            triangles: b.triangles,
            mask_triangles,
            n_model_vertices: n,
            fans,
            parts: b.parts,
            creases: b.creases,
            smooth_levels: 0,
            hairline: Hairline::for_model(model),
            flat,
        }
    }

    pub fn n_vertices(&self) -> usize {
        self.basis.n_vertices()
    }

    /// The head after `levels` more steps of Loop subdivision (see [`Subdivision`]):
    /// positions and every unit's deltas through the same smoothing stencils, so the
    /// parameters drive the dense head exactly as the coarse one; texture coordinates and
    /// surface weights interpolated linearly, so the texture stays where it was painted.
    pub fn subdivided(&self, levels: u32) -> HeadMesh {
        if levels == 0 {
            return self.clone();
        }
        let s = Subdivision::new(self.n_vertices(), &self.triangles, &self.creases, levels);
        let n = self.n_vertices();
        let total = s.n_vertices();
        let mut deltas = Vec::with_capacity(self.basis.n_units() * total);
        for u in 0..self.basis.n_units() {
            deltas.extend(s.smooth(&self.basis.deltas[u * n..(u + 1) * n]));
        }
        let basis = DeformBasis {
            base: s.smooth(&self.basis.base),
            deltas,
            n_au: self.basis.n_au,
            n_su: self.basis.n_su,
        };
        let surface: Vec<Vec4> = self.surface.iter().map(|&w| Vec4::from(w)).collect();
        let parts = (0..total)
            .map(|v| {
                // A new vertex belongs to the part its stencil's ends do, the mask only
                // when both ends are on it.
                let row = s.linear.row(v);
                row.iter()
                    .map(|&(c, _)| self.parts[c as usize])
                    .find(|&p| p != MeshPart::Mask)
                    .unwrap_or(MeshPart::Mask)
            })
            .collect();
        let scale = 4usize.pow(levels);
        let flat = s.interpolate(&self.flat);
        let mask_triangles = self.mask_triangles * scale;
        // A dense edge runs along a coarse one when both its ends interpolate only that
        // coarse edge's two vertices.
        let coarse: std::collections::HashSet<[u32; 2]> = self.wire_edges.iter().copied().collect();
        let wire_edges = unique_edges(&s.triangles[..mask_triangles])
            .into_iter()
            .filter(|&[a, b]| {
                let mut ends: Vec<u32> = (s.linear.row(a as usize).iter())
                    .chain(s.linear.row(b as usize))
                    .map(|&(v, _)| v)
                    .collect();
                ends.sort_unstable();
                ends.dedup();
                ends.len() == 2 && coarse.contains(&[ends[0], ends[1]])
            })
            .collect();
        HeadMesh {
            wire_edges,
            fans: VertexFans::new(total, &s.triangles),
            basis,
            uvs: s.interpolate(&self.uvs),
            surface: s
                .interpolate(&surface)
                .iter()
                .map(|w| w.to_array())
                .collect(),
            mask_triangles,
            n_model_vertices: self.n_model_vertices,
            parts,
            triangles: s.triangles,
            creases: s.creases,
            smooth_levels: self.smooth_levels + levels,
            hairline: self.hairline,
            flat,
        }
    }

    /// Per vertex, how much hair covers it (for exports, which colour per vertex; the
    /// renderer evaluates the same per pixel).
    pub fn hair(&self) -> Vec<f32> {
        self.surface
            .iter()
            .zip(&self.flat)
            .map(|(s, &p)| s[1] * self.hairline.coverage(p))
            .collect()
    }
}

/// The edges of `triangles`, each once, as `[low, high]`.
pub(super) fn unique_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [[a, b], [b, c], [c, a]])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// The edges of the mask that run along the eye openings' contours.
fn eyelid_lines(mask: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let edges: std::collections::HashSet<(u32, u32)> = mask
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    [LEFT_EYE_OPENING, RIGHT_EYE_OPENING]
        .iter()
        .flat_map(|eye| (0..eye.len()).map(move |i| [eye[i], eye[(i + 1) % eye.len()]]))
        .map(|[a, b]| [a as u32, b as u32])
        .filter(|&[a, b]| edges.contains(&(a.min(b), a.max(b))))
        .collect()
}

/// Closed loops of edges that only one triangle uses, following the triangles' direction.
fn boundary_loops(triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for &[a, b, c] in triangles {
        for e in [(a, b), (b, c), (c, a)] {
            *directed.entry(e).or_default() += 1;
        }
    }
    let mut next: HashMap<u32, u32> = HashMap::new();
    let mut starts: Vec<u32> = Vec::new();
    for &(a, b) in directed.keys() {
        if !directed.contains_key(&(b, a)) {
            next.insert(a, b);
            starts.push(a);
        }
    }
    starts.sort_unstable();
    let mut seen = std::collections::HashSet::new();
    let mut loops = Vec::new();
    for s in starts {
        if seen.contains(&s) {
            continue;
        }
        let mut l = Vec::new();
        let mut v = s;
        while seen.insert(v) {
            l.push(v);
            match next.get(&v) {
                Some(&w) => v = w,
                None => break,
            }
        }
        if l.len() >= 3 && v == s {
            loops.push(l);
        }
    }
    loops
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn ellipsoid_radius(dir: Vec3) -> f32 {
    let ry = if dir.y >= 0.0 {
        SKULL_RADIUS_UP
    } else {
        SKULL_RADIUS_DOWN
    };
    let rz = if dir.z <= 0.0 {
        SKULL_RADIUS_BACK
    } else {
        SKULL_RADIUS_X
    };
    let q = (dir.x / SKULL_RADIUS_X).powi(2) + (dir.y / ry).powi(2) + (dir.z / rz).powi(2);
    1.0 / q.sqrt()
}

/// Spherical interpolation between unit vectors, taking the shorter arc.
fn slerp(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    let cos = a.dot(b).clamp(-1.0, 1.0);
    let angle = cos.acos();
    if angle < 1e-4 {
        return a.lerp(b, t).normalize();
    }
    ((a * ((1.0 - t) * angle).sin() + b * (t * angle).sin()) / angle.sin()).normalize()
}

fn add_shell(b: &mut Builder, rim: &[u32]) {
    let m = rim.len();
    let slots = m * SHELL_SLOTS_PER_EDGE;
    let back = Vec3::NEG_Z;
    let pole_point = SKULL_CENTRE + back * ellipsoid_radius(back);
    let mut rings: Vec<Vec<u32>> = Vec::new();
    for k in 1..SHELL_RINGS {
        let t = k as f32 / SHELL_RINGS as f32;
        let mut ring = Vec::with_capacity(slots);
        for s in 0..slots {
            let j = s / SHELL_SLOTS_PER_EDGE;
            let f = (s % SHELL_SLOTS_PER_EDGE) as f32 / SHELL_SLOTS_PER_EDGE as f32;
            let (va, vb) = (rim[j], rim[(j + 1) % m]);
            let (pa, pb) = (b.base[va as usize], b.base[vb as usize]);
            let (da, db) = (pa - SKULL_CENTRE, pb - SKULL_CENTRE);
            let rim_dir = slerp(da.normalize(), db.normalize(), f);
            let rim_radius = da.length() * (1.0 - f) + db.length() * f;
            let dir = slerp(rim_dir, back, t);
            let radius =
                rim_radius + (ellipsoid_radius(dir) - rim_radius) * smoothstep(0.0, 0.45, t);
            let p = SKULL_CENTRE + dir * radius;
            let fade = (1.0 - t) * (1.0 - t);
            let carries = vec![(va, fade * (1.0 - f)), (vb, fade * f)];
            let uv = b.uvs[va as usize].lerp(b.uvs[vb as usize], f);
            let material = smoothstep(0.0, 0.2, t);
            let surface = [material, 1.0, 0.0, 0.0];
            ring.push(b.vertex(p, carries, uv, surface, MeshPart::Shell));
        }
        rings.push(ring);
    }
    let pole = b.vertex(
        pole_point,
        vec![],
        b.uvs[rim[0] as usize],
        [1.0, 1.0, 0.0, 0.0],
        MeshPart::Shell,
    );

    let inside = SKULL_CENTRE;
    // Rim to the first ring: each rim edge faces SHELL_SLOTS_PER_EDGE ring edges.
    let r1 = &rings[0];
    for j in 0..m {
        let (va, vb) = (rim[j], rim[(j + 1) % m]);
        let first = j * SHELL_SLOTS_PER_EDGE;
        let half = SHELL_SLOTS_PER_EDGE / 2;
        for s in 0..SHELL_SLOTS_PER_EDGE {
            let (x, y) = (r1[first + s], r1[(first + s + 1) % slots]);
            let apex = if s < half { va } else { vb };
            b.outward([apex, x, y], inside);
        }
        b.outward([va, r1[first + half], vb], inside);
    }
    for k in 0..rings.len() - 1 {
        let (ra, rb) = (&rings[k], &rings[k + 1]);
        for s in 0..slots {
            let s1 = (s + 1) % slots;
            b.outward([ra[s], rb[s], rb[s1]], inside);
            b.outward([ra[s], rb[s1], ra[s1]], inside);
        }
    }
    let last = rings.last().expect("the shell has rings");
    for s in 0..slots {
        b.outward([last[s], pole, last[(s + 1) % slots]], inside);
    }
}

fn add_mouth_pocket(b: &mut Builder, opening: &[u32], lower_lip: &dyn Fn(u32) -> bool) {
    let centroid: Vec3 =
        opening.iter().map(|&v| b.base[v as usize]).sum::<Vec3>() / opening.len() as f32;
    let mut rim = Vec::with_capacity(opening.len());
    for &v in opening {
        let p = b.base[v as usize];
        let q = centroid + (p - centroid) * 0.85 + Vec3::new(0.0, 0.0, -0.04);
        let uv = b.uvs[v as usize];
        // Upper teeth under the upper lip; the lower rim is already the dark inside.
        let surface = if lower_lip(v) {
            [1.0, 0.0, 0.7, 0.0]
        } else {
            [1.0, 0.0, 0.0, 1.0]
        };
        rim.push(b.vertex(q, vec![(v, 1.0)], uv, surface, MeshPart::Mouth));
    }
    let carries: Vec<(u32, f32)> = opening
        .iter()
        .map(|&v| (v, 1.0 / opening.len() as f32))
        .collect();
    let deep = centroid + Vec3::new(0.0, 0.0, -0.22);
    let uv = b.uvs[opening[0] as usize];
    let bottom = b.vertex(deep, carries, uv, [1.0, 0.0, 1.0, 0.0], MeshPart::Mouth);
    // The pocket's inside is what is seen, so its normals point toward the mouth centre.
    let outside = centroid + Vec3::new(0.0, 0.0, -0.6);
    let n = opening.len();
    for i in 0..n {
        let j = (i + 1) % n;
        // The lip line and the pocket's rim stay sharp under subdivision.
        b.creases
            .extend([[opening[i], opening[j]], [rim[i], rim[j]]]);
        b.outward([opening[i], rim[i], rim[j]], outside);
        b.outward([opening[i], rim[j], opening[j]], outside);
        b.outward([rim[i], bottom, rim[j]], outside);
    }
}

fn add_neck(b: &mut Builder) {
    const SEGMENTS: usize = 24;
    const TOP: f32 = -0.2;
    const BOTTOM: f32 = -1.55;
    const RINGS: usize = 4;
    // Set back under the skull as a throat is behind the chin: its front stays behind the
    // mouth pocket, which would otherwise show the neck through a wide-open mouth.
    let centre = Vec3::new(0.0, 0.0, NECK_CENTRE_Z);
    let mut rings = Vec::new();
    for r in 0..=RINGS {
        let y = TOP + (BOTTOM - TOP) * r as f32 / RINGS as f32;
        // Wider at the base, where the neck meets the shoulders.
        let widen = 1.0 + 0.22 * smoothstep(0.5, 1.0, r as f32 / RINGS as f32);
        let ring: Vec<u32> = (0..SEGMENTS)
            .map(|s| {
                let a = s as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
                let p = Vec3::new(
                    NECK_RADIUS_X * widen * a.cos(),
                    y,
                    centre.z + NECK_RADIUS_Z * widen * a.sin(),
                );
                b.vertex(
                    p,
                    vec![],
                    Vec2::splat(0.5),
                    [1.0, 0.0, 0.0, 0.0],
                    MeshPart::Neck,
                )
            })
            .collect();
        rings.push(ring);
    }
    for r in 0..RINGS {
        let y_mid = TOP + (BOTTOM - TOP) * (r as f32 + 0.5) / RINGS as f32;
        let axis = Vec3::new(0.0, y_mid, centre.z);
        for s in 0..SEGMENTS {
            let s1 = (s + 1) % SEGMENTS;
            let (a, c) = (&rings[r], &rings[r + 1]);
            b.outward([a[s], c[s], c[s1]], axis);
            b.outward([a[s], c[s1], a[s1]], axis);
        }
    }
    let cap_centre = Vec3::new(0.0, BOTTOM, centre.z);
    let cap = b.vertex(
        cap_centre,
        vec![],
        Vec2::splat(0.5),
        [1.0, 0.0, 0.0, 0.0],
        MeshPart::Neck,
    );
    let last = rings.last().expect("the neck has rings").clone();
    for s in 0..SEGMENTS {
        b.outward(
            [last[s], cap, last[(s + 1) % SEGMENTS]],
            cap_centre + Vec3::Y,
        );
    }
}
