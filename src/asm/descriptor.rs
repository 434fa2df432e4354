//! Gradient-orientation histograms around landmarks, sampled in the face's own frame.
//!
//! A landmark's descriptor is SIFT-like: a `G × G` grid of samples, spaced `step` image
//! pixels along the face's own axes (so it turns and scales with the face), gives central
//! differences `(gx, gy)`; each sample votes its magnitude `√(gx² + gy²)`, weighted by a
//! Gaussian of its distance from the landmark, into one of `C × C` spatial cells and,
//! linearly split, into two of `B` signed orientation bins. The `C·C·B` values are
//! normalised to unit length, clipped at 0.2 and normalised again, which makes them
//! insensitive to contrast and to a few strong edges.
//!
//! Samples come from an image pyramid (2×2 box halvings) at the level where one sample
//! step is one to two level pixels, so that coarse descriptors are not aliased.

/// Samples per side of the descriptor grid.
pub const GRID: usize = 16;
/// Cells per side.
pub const CELLS: usize = 4;
/// Orientation bins over 360°.
pub const BINS: usize = 8;
/// Values per landmark.
pub const DESCRIPTOR_LEN: usize = CELLS * CELLS * BINS;

/// A grayscale image as `f32`, for sub-pixel sampling.
#[derive(Debug, Clone)]
pub struct FloatImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl FloatImage {
    pub fn from_gray(img: &image::GrayImage) -> Self {
        FloatImage {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    /// Bilinear sample at `(x, y)` (pixel centres at integers), clamped to the border.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let xf = x.clamp(0.0, (self.width - 1) as f64);
        let yf = y.clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (xf.floor() as usize, yf.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((xf - x0 as f64) as f32, (yf - y0 as f64) as f32);
        let at = |x: usize, y: usize| self.data[y * self.width + x];
        let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
        let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
        top + (bottom - top) * fy
    }
}

/// Halvings of a grayscale image, level 0 the image itself.
#[derive(Debug, Clone)]
pub struct ImagePyramid {
    pub levels: Vec<FloatImage>,
    /// [`Self::mirrored`], made on first asking: a frame's searches share it.
    mirror: std::sync::OnceLock<Box<ImagePyramid>>,
}

impl ImagePyramid {
    /// Builds levels until the smaller side would drop below 16 pixels.
    pub fn new(gray: &image::GrayImage) -> ImagePyramid {
        let mut levels = vec![FloatImage::from_gray(gray)];
        loop {
            let last = levels.last().expect("level 0 exists");
            let (w, h) = (last.width / 2, last.height / 2);
            if w.min(h) < 16 || levels.len() >= 8 {
                break;
            }
            let mut data = Vec::with_capacity(w * h);
            for y in 0..h {
                let r0 = &last.data[2 * y * last.width..];
                let r1 = &last.data[(2 * y + 1) * last.width..];
                for x in 0..w {
                    data.push(0.25 * (r0[2 * x] + r0[2 * x + 1] + r1[2 * x] + r1[2 * x + 1]));
                }
            }
            levels.push(FloatImage {
                width: w,
                height: h,
                data,
            });
        }
        ImagePyramid {
            levels,
            mirror: Default::default(),
        }
    }

    /// The pyramid of the left-right mirror image: each level's rows reversed. It is the
    /// pyramid [`Self::new`] builds from the mirrored image where every level but the
    /// last has an even width (a halving of an odd width drops the other edge's column).
    /// Made once per pyramid, on the first call.
    pub fn mirrored(&self) -> &ImagePyramid {
        self.mirror.get_or_init(|| {
            let levels = self
                .levels
                .iter()
                .map(|l| {
                    let mut m = l.clone();
                    m.data
                        .chunks_exact_mut(l.width)
                        .for_each(|row| row.reverse());
                    m
                })
                .collect();
            Box::new(ImagePyramid {
                levels,
                mirror: Default::default(),
            })
        })
    }
}

/// Writes the descriptor of the landmark at image point `p` into `out`
/// (`DESCRIPTOR_LEN` values). `axis` is the face's x axis in image pixels per sample
/// step (its y axis is `axis` turned by +90°).
pub fn describe(pyr: &ImagePyramid, p: [f64; 2], axis: [f64; 2], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the processor has AVX2 and FMA.
        return unsafe { describe_avx2(pyr, p, axis, out) };
    }
    describe_body::<false>(pyr, p, axis, out)
}

/// [`describe`] compiled for AVX2 (see [`crate::cpu`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn describe_avx2(pyr: &ImagePyramid, p: [f64; 2], axis: [f64; 2], out: &mut [f32]) {
    describe_body::<true>(pyr, p, axis, out)
}

/// The descriptor; `AVX2` (only where the processor has it) gathers the samples eight at
/// a time, with the same values.
#[inline(always)]
fn describe_body<const AVX2: bool>(
    pyr: &ImagePyramid,
    p: [f64; 2],
    axis: [f64; 2],
    out: &mut [f32],
) {
    debug_assert_eq!(out.len(), DESCRIPTOR_LEN);
    let step = axis[0].hypot(axis[1]).max(1e-9);
    let level = (step.log2().floor().max(0.0) as usize).min(pyr.levels.len() - 1);
    let img = &pyr.levels[level];
    let f = 1.0 / (1u64 << level) as f64;
    // Level coordinates of a level-0 point: (x + ½)/2ᴸ − ½.
    let (px, py) = ((p[0] + 0.5) * f - 0.5, (p[1] + 0.5) * f - 0.5);
    let (ax, ay) = (axis[0] * f, axis[1] * f);
    const N: usize = GRID + 2;
    let mut g = [0f32; N * N];
    sample_grid::<AVX2>(img, [px, py], [ax, ay], &mut g);
    out.fill(0.0);
    // The Gaussian weight is separable: w(u, v) = g(u)·g(v), σ = half the grid.
    let c = GRID as f32 / 2.0 - 0.5;
    let sigma2 = 2.0 * (GRID as f32 / 2.0).powi(2);
    let mut gauss = [0f32; GRID];
    for (u, g) in gauss.iter_mut().enumerate() {
        let d = u as f32 - c;
        *g = (-(d * d) / sigma2).exp();
    }
    let bin_scale = BINS as f32 / std::f32::consts::TAU;
    const HALF_TURN: f32 = BINS as f32 / 2.0;
    for v in 0..GRID {
        // First the row's magnitudes and bin positions (branch-free, so it vectorises),
        // then the votes.
        let mut mag = [0f32; GRID];
        let mut pos = [0f32; GRID];
        let above = &g[v * N + 1..v * N + 1 + GRID];
        let below = &g[(v + 2) * N + 1..(v + 2) * N + 1 + GRID];
        let row = &g[(v + 1) * N..(v + 1) * N + N];
        for u in 0..GRID {
            let gx = row[u + 2] - row[u];
            let gy = below[u] - above[u];
            mag[u] = (gx * gx + gy * gy).sqrt() * gauss[u] * gauss[v];
            let a = fast_atan2(gy, gx) * bin_scale;
            pos[u] = if a < 0.0 { a + BINS as f32 } else { a };
        }
        // Each sample votes into all the bins of its cell at once, bin b with weight
        // max(0, 1 − |t|) for t the circular distance from its position to b: the two
        // nearest bins get the linear split, the rest nothing, in one 8-lane step.
        let row_cell = (v * CELLS / GRID) * CELLS;
        let per_cell = GRID / CELLS;
        for (c, (mc, pc)) in mag
            .chunks_exact(per_cell)
            .zip(pos.chunks_exact(per_cell))
            .enumerate()
        {
            let mut acc = [0f32; BINS];
            for (&m, &p) in mc.iter().zip(pc) {
                for (b, a) in acc.iter_mut().enumerate() {
                    let t = p - b as f32;
                    let t = if t > HALF_TURN { t - BINS as f32 } else { t };
                    let t = if t <= -HALF_TURN { t + BINS as f32 } else { t };
                    *a += m * (1.0 - t.abs()).max(0.0);
                }
            }
            let hist = &mut out[(row_cell + c) * BINS..][..BINS];
            for (h, a) in hist.iter_mut().zip(acc) {
                *h += a;
            }
        }
    }
    normalise_clipped(out);
}

/// Samples the `N × N` grid (`N = GRID + 2`) centred on `p` with x axis `a` and y axis
/// `a` turned by +90° into `g`, row by row. The grid is affine, so positions advance by
/// constant steps; a grid wholly inside the image skips the border clamps.
#[inline(always)]
fn sample_grid<const AVX2: bool>(img: &FloatImage, p: [f64; 2], a: [f64; 2], g: &mut [f32]) {
    const N: usize = GRID + 2;
    let half = (N as f64 - 1.0) / 2.0;
    // Grid point (u, v) = p + (u − half)·a + (v − half)·(−a_y, a_x).
    let at = |u: f64, v: f64| {
        let (du, dv) = (u - half, v - half);
        [p[0] + du * a[0] - dv * a[1], p[1] + du * a[1] + dv * a[0]]
    };
    let corners = [
        at(0.0, 0.0),
        at(half * 2.0, 0.0),
        at(0.0, half * 2.0),
        at(half * 2.0, half * 2.0),
    ];
    // A margin for the f32 positions below (their rounding is under 10⁻³ pixel on any
    // image that fits in memory), so that every read is inside.
    const MARGIN: f64 = 0.01;
    let (maxx, maxy) = (
        (img.width - 1) as f64 - MARGIN,
        (img.height - 1) as f64 - MARGIN,
    );
    let inside = corners
        .iter()
        .all(|c| c[0] >= MARGIN && c[1] >= MARGIN && c[0] < maxx && c[1] < maxy);
    if !inside {
        for v in 0..N {
            for u in 0..N {
                let q = at(u as f64, v as f64);
                g[v * N + u] = img.sample(q[0], q[1]);
            }
        }
        return;
    }
    let (ax, ay) = (a[0] as f32, a[1] as f32);
    for (v, dst) in g.chunks_exact_mut(N).enumerate() {
        let row = at(0.0, v as f64);
        let (rx, ry) = (row[0] as f32, row[1] as f32);
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: AVX2 is on (the caller's promise); every position of the row is
            // inside the image by MARGIN, so every gathered index is in `img.data`.
            unsafe {
                sample8(img, [rx, ry], [ax, ay], 0, &mut dst[..8]);
                sample8(img, [rx, ry], [ax, ay], 8, &mut dst[8..16]);
            }
            done = 16;
        }
        for (u, d) in dst.iter_mut().enumerate().skip(done) {
            // Positions from the row start, not accumulated, so rounding cannot walk out.
            let uf = u as f32;
            *d = bilinear_inside(img, rx + uf * ax, ry + uf * ay);
        }
    }
}

/// Bilinear sample at `(x, y)`, both at least 0 and under the last column and row, so
/// that truncation is the floor and the pixel right and below exist.
#[inline(always)]
fn bilinear_inside(img: &FloatImage, x: f32, y: f32) -> f32 {
    let (x0, y0) = (x as usize, y as usize);
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let (w, i) = (img.width, y0 * img.width + x0);
    let (p00, p01, p10, p11) = (
        img.data[i],
        img.data[i + 1],
        img.data[i + w],
        img.data[i + w + 1],
    );
    let top = p00 + (p01 - p00) * fx;
    let bottom = p10 + (p11 - p10) * fx;
    top + (bottom - top) * fy
}

/// [`bilinear_inside`] at the eight positions `row + (u₀ + l)·a`, `l < 8`, by gathers: the
/// same operations in the same order, so the same values.
///
/// # Safety
/// AVX2 must be available, and every position inside the image as for
/// [`bilinear_inside`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn sample8(img: &FloatImage, row: [f32; 2], a: [f32; 2], u0: usize, dst: &mut [f32]) {
    use std::arch::x86_64::*;
    assert!(dst.len() >= 8);
    let u = _mm256_add_ps(
        _mm256_set1_ps(u0 as f32),
        _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0),
    );
    let x = _mm256_add_ps(
        _mm256_set1_ps(row[0]),
        _mm256_mul_ps(u, _mm256_set1_ps(a[0])),
    );
    let y = _mm256_add_ps(
        _mm256_set1_ps(row[1]),
        _mm256_mul_ps(u, _mm256_set1_ps(a[1])),
    );
    let (x0, y0) = (_mm256_cvttps_epi32(x), _mm256_cvttps_epi32(y));
    let fx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(x0));
    let fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(y0));
    let w = img.width;
    let i = _mm256_add_epi32(_mm256_mullo_epi32(y0, _mm256_set1_epi32(w as i32)), x0);
    let base = img.data.as_ptr();
    let p00 = _mm256_i32gather_ps::<4>(base, i);
    let p01 = _mm256_i32gather_ps::<4>(base.add(1), i);
    let p10 = _mm256_i32gather_ps::<4>(base.add(w), i);
    let p11 = _mm256_i32gather_ps::<4>(base.add(w + 1), i);
    let top = _mm256_add_ps(p00, _mm256_mul_ps(_mm256_sub_ps(p01, p00), fx));
    let bottom = _mm256_add_ps(p10, _mm256_mul_ps(_mm256_sub_ps(p11, p10), fx));
    let out = _mm256_add_ps(top, _mm256_mul_ps(_mm256_sub_ps(bottom, top), fy));
    _mm256_storeu_ps(dst.as_mut_ptr(), out);
}

/// `atan2(y, x)` within 0.0015 rad (a bin is 0.785 rad wide), by a cubic on the octant.
#[inline(always)]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = (ax.min(ay), ax.max(ay));
    // 0 for a zero gradient (0 / tiny), as atan2(0, 0) is taken to be.
    let t = num / den.max(f32::MIN_POSITIVE);
    // atan(t) on [0, 1]; the selects below are branch-free.
    let r = t * (0.995_354 + t * t * (-0.288_679 + t * t * 0.079_331));
    let r = if ay > ax { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 {
        -r
    } else {
        r
    }
}

#[inline(always)]
fn normalise_clipped(v: &mut [f32]) {
    for pass in 0..2 {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        if n < 1e-6 {
            v.fill(0.0);
            return;
        }
        for x in v.iter_mut() {
            *x /= n;
            if pass == 0 {
                *x = x.min(0.2);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> image::GrayImage {
        image::GrayImage::from_fn(w, h, |x, y| image::Luma([f(x, y)]))
    }

    #[test]
    fn a_horizontal_ramp_votes_in_the_zero_degree_bin() {
        let img = ramp(64, 64, |x, _| (x * 3) as u8);
        let pyr = ImagePyramid::new(&img);
        let mut d = vec![0f32; DESCRIPTOR_LEN];
        describe(&pyr, [32.0, 32.0], [1.0, 0.0], &mut d);
        for cell in 0..CELLS * CELLS {
            let hist = &d[cell * BINS..(cell + 1) * BINS];
            assert!(hist[0] > 0.1, "cell {cell}: {hist:?}");
            assert!(hist[1..].iter().all(|&x| x < 1e-4), "cell {cell}: {hist:?}");
        }
        let n: f32 = d.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-4);
    }

    #[test]
    fn the_descriptor_turns_with_the_face_axis() {
        // A vertical ramp seen along an axis turned by 90° looks like a horizontal one.
        let img = ramp(64, 64, |_, y| (y * 3) as u8);
        let pyr = ImagePyramid::new(&img);
        let (mut a, mut b) = (vec![0f32; DESCRIPTOR_LEN], vec![0f32; DESCRIPTOR_LEN]);
        describe(&pyr, [32.0, 32.0], [0.0, 1.0], &mut a);
        let img2 = ramp(64, 64, |x, _| (x * 3) as u8);
        describe(&ImagePyramid::new(&img2), [32.0, 32.0], [1.0, 0.0], &mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4);
        }
    }

    #[test]
    fn fast_atan2_is_close_everywhere() {
        for i in 0..3600 {
            let a = (i as f32 / 10.0 - 180.0).to_radians();
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            let d = (fast_atan2(y, x) - y.atan2(x)).abs();
            let d = d.min((d - std::f32::consts::TAU).abs());
            assert!(d < 0.0015, "{a}: {d}");
        }
    }

    #[test]
    fn the_gathered_samples_give_the_plain_descriptor_exactly() {
        if !crate::cpu::has_avx2_fma() {
            return;
        }
        // Texture with detail at every scale, read at many points, scales and turns,
        // some grids near the border (where both take the clamped path).
        let img = ramp(120, 90, |x, y| ((x * 7 + y * 13) ^ (x * y / 5)) as u8);
        let pyr = ImagePyramid::new(&img);
        for i in 0..200 {
            let f = i as f64;
            let p = [5.0 + (f * 7.31) % 110.0, 4.0 + (f * 3.77) % 82.0];
            let angle = f * 0.37;
            let step = 0.6 + (f * 0.13) % 3.0;
            let axis = [step * angle.cos(), step * angle.sin()];
            let (mut plain, mut gathered) =
                (vec![0f32; DESCRIPTOR_LEN], vec![0f32; DESCRIPTOR_LEN]);
            describe_body::<false>(&pyr, p, axis, &mut plain);
            // SAFETY: checked at the top.
            unsafe { describe_avx2(&pyr, p, axis, &mut gathered) };
            assert_eq!(plain, gathered, "at {p:?}, axis {axis:?}");
        }
    }

    #[test]
    fn a_flat_image_gives_a_zero_descriptor() {
        let pyr = ImagePyramid::new(&ramp(40, 40, |_, _| 90));
        let mut d = vec![1f32; DESCRIPTOR_LEN];
        describe(&pyr, [20.0, 20.0], [2.5, 0.0], &mut d);
        assert!(d.iter().all(|&x| x == 0.0));
    }
}
