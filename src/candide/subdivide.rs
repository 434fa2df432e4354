//! Loop subdivision with creases, built once as a sparse linear map from coarse vertices
//! to dense ones.
//!
//! One step of Loop's scheme splits every triangle into four and places each new vertex
//! as a fixed weighted sum of old ones (its *stencil*):
//!
//! ```text
//! edge (a, b) between triangles (a, b, c) and (b, a, d):   3/8 (a + b) + 1/8 (c + d)
//! edge on a crease or the border:                          1/2 (a + b)
//! old vertex v with n smooth neighbours qᵢ:                (1 − nβ) v + β Σ qᵢ,
//!     β = (5/8 − (3/8 + 1/4 cos 2π/n)²) / n
//! old vertex on exactly two crease edges, to a and b:      3/4 v + 1/8 (a + b)
//! old vertex on one or more than two crease edges:         v  (a corner)
//! ```
//!
//! Because every rule is linear, the map `S` (dense × coarse) is a matrix: the dense
//! neutral shape is `S g`, and the dense delta of every unit is `S Aᵤ`, so
//! `S (g + Σ αᵤ Aᵤ) = S g + Σ αᵤ S Aᵤ` — the dense mesh's blendshapes are exactly the
//! subdivided ones and the same weights drive both. Every stencil's weights sum to 1, so
//! a constant field stays constant and the map commutes with rotation and translation.
//!
//! ```
//! use facemirror::candide::Subdivision;
//! // One triangle, all of it border: each old vertex lies on two border edges, so it
//! // moves along the border (¾ v + ⅛ (a + b)); the edges (0, 1), (0, 2), (1, 2) get
//! // their midpoints.
//! let s = Subdivision::new(3, &[[0, 1, 2]], &[], 1);
//! assert_eq!(s.n_vertices(), 6);
//! assert_eq!(s.triangles.len(), 4);
//! let x = s.smooth(&[0.0f32, 1.0, 2.0]);
//! assert_eq!(&x[..3], &[0.375, 1.0, 1.625]);
//! assert_eq!(&x[3..], &[0.5, 1.0, 1.5]);
//! // Attributes that must not slide keep the old values and take midpoints.
//! assert_eq!(s.interpolate(&[0.0f32, 1.0, 2.0]), vec![0.0, 1.0, 2.0, 0.5, 1.0, 1.5]);
//! ```

use std::collections::{BTreeMap, HashMap};
use std::ops::{Add, Mul};

/// The most Loop subdivision steps the head is drawn or exported with (`--smooth`).
pub const MAX_SUBDIVISION: u32 = 2;

/// A sparse map from coarse to dense vertices: row `i` lists `(coarse vertex, weight)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Stencils {
    rows: Vec<Vec<(u32, f32)>>,
}

impl Stencils {
    fn identity(n: usize) -> Self {
        Stencils {
            rows: (0..n as u32).map(|v| vec![(v, 1.0)]).collect(),
        }
    }

    pub fn n_rows(&self) -> usize {
        self.rows.len()
    }

    pub fn row(&self, i: usize) -> &[(u32, f32)] {
        &self.rows[i]
    }

    /// `self ∘ first`: the stencils of applying `first`, then `self`.
    fn after(&self, first: &Stencils) -> Stencils {
        let rows = self
            .rows
            .iter()
            .map(|row| {
                let mut sum: BTreeMap<u32, f32> = BTreeMap::new();
                for &(mid, w) in row {
                    for &(v, w2) in &first.rows[mid as usize] {
                        *sum.entry(v).or_default() += w * w2;
                    }
                }
                sum.into_iter().filter(|&(_, w)| w != 0.0).collect()
            })
            .collect();
        Stencils { rows }
    }

    /// The dense values of a per-vertex quantity.
    pub fn apply<T>(&self, values: &[T]) -> Vec<T>
    where
        T: Copy + Default + Add<Output = T> + Mul<f32, Output = T>,
    {
        self.rows
            .iter()
            .map(|row| {
                row.iter()
                    .fold(T::default(), |acc, &(v, w)| acc + values[v as usize] * w)
            })
            .collect()
    }
}

/// `levels` steps of Loop subdivision of a triangle mesh.
///
/// Dense vertices keep the coarse ones first, in their order, then add one per edge;
/// each triangle becomes four in its place, so a range of coarse triangles stays a range.
#[derive(Debug, Clone)]
pub struct Subdivision {
    /// Loop's stencils: for positions and blendshape deltas.
    pub smoothing: Stencils,
    /// Midpoint stencils: for attributes that must stay where the coarse mesh had them
    /// (texture coordinates, material weights), so the painted texture does not slide.
    pub linear: Stencils,
    pub triangles: Vec<[u32; 3]>,
    /// The crease edges of the dense mesh.
    pub creases: Vec<[u32; 2]>,
}

impl Subdivision {
    /// Subdivides `triangles` over `n_vertices` vertices `levels` times, keeping the
    /// `creases` (and every border or non-manifold edge) sharp.
    pub fn new(
        n_vertices: usize,
        triangles: &[[u32; 3]],
        creases: &[[u32; 2]],
        levels: u32,
    ) -> Self {
        let mut out = Subdivision {
            smoothing: Stencils::identity(n_vertices),
            linear: Stencils::identity(n_vertices),
            triangles: triangles.to_vec(),
            creases: creases.to_vec(),
        };
        for _ in 0..levels {
            let step = loop_step(out.smoothing.n_rows(), &out.triangles, &out.creases);
            out.smoothing = step.smoothing.after(&out.smoothing);
            out.linear = step.linear.after(&out.linear);
            out.triangles = step.triangles;
            out.creases = step.creases;
        }
        out
    }

    pub fn n_vertices(&self) -> usize {
        self.smoothing.n_rows()
    }

    /// A per-vertex quantity that moves with the surface (positions, deltas).
    pub fn smooth<T>(&self, values: &[T]) -> Vec<T>
    where
        T: Copy + Default + Add<Output = T> + Mul<f32, Output = T>,
    {
        self.smoothing.apply(values)
    }

    /// A per-vertex quantity interpolated linearly over the coarse triangles.
    pub fn interpolate<T>(&self, values: &[T]) -> Vec<T>
    where
        T: Copy + Default + Add<Output = T> + Mul<f32, Output = T>,
    {
        self.linear.apply(values)
    }
}

fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Loop's weight on each of a smooth vertex's `n` neighbours.
fn loop_beta(n: usize) -> f32 {
    let n = n as f32;
    let c = 0.375 + 0.25 * (std::f32::consts::TAU / n).cos();
    (0.625 - c * c) / n
}

struct Step {
    smoothing: Stencils,
    linear: Stencils,
    triangles: Vec<[u32; 3]>,
    creases: Vec<[u32; 2]>,
}

fn loop_step(n: usize, triangles: &[[u32; 3]], creases: &[[u32; 2]]) -> Step {
    // Each undirected edge, with the vertices opposite it in its triangles.
    let mut opposite: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
    for &[a, b, c] in triangles {
        for (p, q, o) in [(a, b, c), (b, c, a), (c, a, b)] {
            opposite.entry(key(p, q)).or_default().push(o);
        }
    }
    let marked: std::collections::HashSet<(u32, u32)> =
        creases.iter().map(|&[a, b]| key(a, b)).collect();
    let sharp = |e: &(u32, u32), opp: &[u32]| opp.len() != 2 || marked.contains(e);

    let mut edge_index: HashMap<(u32, u32), u32> = HashMap::with_capacity(opposite.len());
    let mut smoothing = Vec::with_capacity(n + opposite.len());
    let mut linear = Vec::with_capacity(n + opposite.len());
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut sharp_neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (e, opp) in &opposite {
        let (a, b) = *e;
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
        if sharp(e, opp) {
            sharp_neighbours[a as usize].push(b);
            sharp_neighbours[b as usize].push(a);
        }
    }
    for v in 0..n {
        let own = v as u32;
        let row = match sharp_neighbours[v].as_slice() {
            [] if !neighbours[v].is_empty() => {
                let beta = loop_beta(neighbours[v].len());
                let mut row = vec![(own, 1.0 - beta * neighbours[v].len() as f32)];
                row.extend(neighbours[v].iter().map(|&q| (q, beta)));
                row
            }
            &[a, b] => vec![(own, 0.75), (a, 0.125), (b, 0.125)],
            _ => vec![(own, 1.0)],
        };
        smoothing.push(row);
        linear.push(vec![(own, 1.0)]);
    }
    let mut new_creases = Vec::new();
    for (e, opp) in &opposite {
        let (a, b) = *e;
        let m = (n + edge_index.len()) as u32;
        edge_index.insert(*e, m);
        if sharp(e, opp) {
            smoothing.push(vec![(a, 0.5), (b, 0.5)]);
            if marked.contains(e) {
                new_creases.extend([[a, m], [m, b]]);
            }
        } else {
            smoothing.push(vec![
                (a, 0.375),
                (b, 0.375),
                (opp[0], 0.125),
                (opp[1], 0.125),
            ]);
        }
        linear.push(vec![(a, 0.5), (b, 0.5)]);
    }
    let mid = |p: u32, q: u32| edge_index[&key(p, q)];
    let triangles = triangles
        .iter()
        .flat_map(|&[a, b, c]| {
            let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
            [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
        })
        .collect();
    Step {
        smoothing: Stencils { rows: smoothing },
        linear: Stencils { rows: linear },
        triangles,
        creases: new_creases,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use proptest::prelude::*;

    /// An octahedron: closed, every vertex of valence 4.
    fn octahedron() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v = vec![
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ];
        let t = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        (v, t)
    }

    #[test]
    fn counts_follow_euler() {
        let (v, t) = octahedron();
        let s = Subdivision::new(v.len(), &t, &[], 2);
        // V' = V + E per step; E = 12 then 48.
        assert_eq!(s.n_vertices(), 6 + 12 + 48);
        assert_eq!(s.triangles.len(), 8 * 16);
    }

    #[test]
    fn a_closed_convex_mesh_shrinks_toward_its_limit_and_stays_closed() {
        let (v, t) = octahedron();
        let s = Subdivision::new(v.len(), &t, &[], 2);
        let dense = s.smooth(&v);
        // Loop surfaces lie inside the control hull: every corner is pulled in.
        for p in &dense[..6] {
            assert!(p.length() < 0.9 && p.length() > 0.4, "{p}");
        }
        // Closed: every edge has exactly two triangles.
        let mut count: HashMap<(u32, u32), usize> = HashMap::new();
        for &[a, b, c] in &s.triangles {
            for (p, q) in [(a, b), (b, c), (c, a)] {
                *count.entry(key(p, q)).or_default() += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2));
    }

    #[test]
    fn a_crease_stays_on_its_line() {
        // Two triangles folded along the edge 0–1; the fold is a crease.
        let v = [
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(0.5, 1.0, 0.0),
            Vec3::new(0.5, 0.0, 1.0),
        ];
        let t = [[0, 1, 2], [1, 0, 3]];
        let s = Subdivision::new(4, &t, &[[0, 1]], 3);
        let dense = s.smooth(&v);
        let on_line = s
            .creases
            .iter()
            .flatten()
            .map(|&i| dense[i as usize])
            .collect::<Vec<_>>();
        assert!(on_line.len() >= 16);
        for p in on_line {
            assert!(p.y.abs() < 1e-6 && p.z.abs() < 1e-6, "{p} left the crease");
        }
    }

    proptest! {
        #[test]
        fn stencils_are_affine(levels in 0u32..3, crease in 0usize..12) {
            let (v, t) = octahedron();
            let edges: Vec<[u32; 2]> = t.iter().flat_map(|&[a, b, c]| [[a, b], [b, c], [c, a]]).collect();
            let s = Subdivision::new(v.len(), &t, &[edges[crease]], levels);
            for stencils in [&s.smoothing, &s.linear] {
                for i in 0..stencils.n_rows() {
                    let sum: f32 = stencils.row(i).iter().map(|&(_, w)| w).sum();
                    prop_assert!((sum - 1.0).abs() < 1e-5);
                }
            }
            // Linear in its input: S(a x + y) = a S x + S y.
            let x: Vec<Vec3> = v.iter().map(|p| *p * 2.0 + Vec3::Y).collect();
            let lhs = s.smooth(&v.iter().zip(&x).map(|(p, q)| *p * 0.3 + *q).collect::<Vec<_>>());
            let sv = s.smooth(&v);
            let sx = s.smooth(&x);
            for i in 0..lhs.len() {
                prop_assert!((lhs[i] - (sv[i] * 0.3 + sx[i])).length() < 1e-5);
            }
        }
    }
}
