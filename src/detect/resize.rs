//! Bilinear downscaling bit-exact with OpenCV's `resize(INTER_LINEAR_EXACT)` on 8-bit
//! images, the interpolation `detectMultiScale` builds its image pyramid with.
//!
//! Destination pixel `d` samples the source at `f = s·(d + ½) − ½` with `s` the size
//! ratio, computed in double precision. Weights are fixed point with 8 fractional bits:
//! `w₁ = round(256·(f − ⌊f⌋))`, `w₀ = 256 − w₁`. A row is first resized horizontally
//! into 8.8 fixed point (exact), then two such rows are blended vertically into 16
//! fractional bits and rounded: `(r₀·v₀ + r₁·v₁ + 2¹⁵) ≫ 16`. Samples left of (above) the
//! first pixel take the first pixel, samples past the last take the last.
//!
//! ```
//! use facemirror::detect::resize_linear;
//! let img = image::GrayImage::from_raw(4, 1, vec![0, 100, 200, 250]).unwrap();
//! // Halving averages neighbours: samples fall at 0.5 and 2.5.
//! assert_eq!(resize_linear(&img, 2, 1).into_raw(), vec![50, 225]);
//! ```

use image::GrayImage;

/// Per destination index: source offset and the two 8.8 weights; indices before `min`
/// copy the first source pixel, from `max` on the last.
struct Axis {
    ofs: Vec<usize>,
    w: Vec<[u32; 2]>,
    min: usize,
    max: usize,
}

fn axis(src: usize, dst: usize) -> Axis {
    let inv_scale = dst as f64 / src as f64;
    let scale = 1.0 / inv_scale;
    let mut a = Axis {
        ofs: vec![0; dst],
        w: vec![[256, 0]; dst],
        min: 0,
        max: dst,
    };
    for d in 0..dst {
        let f = scale * (d as f64 + 0.5) - 0.5;
        let i = f.floor();
        if i >= 0.0 && src > 1 {
            let i = i as usize;
            if i < src - 1 {
                a.ofs[d] = i;
                let w1 = ((f - i as f64) * 256.0).round_ties_even() as u32;
                a.w[d] = [256 - w1, w1];
            } else {
                a.ofs[d] = src - 1;
                a.max = a.max.min(d);
            }
        } else {
            a.min = a.min.max(d + 1);
        }
    }
    a
}

/// One source row resized horizontally into 8.8 fixed point.
fn hresize(row: &[u8], xs: &Axis, out: &mut [u32]) {
    let first = (row[0] as u32) << 8;
    let last = (row[row.len() - 1] as u32) << 8;
    for (d, o) in out.iter_mut().enumerate() {
        *o = if d < xs.min {
            first
        } else if d < xs.max {
            let s = xs.ofs[d];
            xs.w[d][0] * row[s] as u32 + xs.w[d][1] * row[s + 1] as u32
        } else {
            last
        };
    }
}

/// Resizes `src` to `width`×`height` as OpenCV's `resize(..., INTER_LINEAR_EXACT)` does.
pub fn resize_linear(src: &GrayImage, width: u32, height: u32) -> GrayImage {
    let (sw, sh) = (src.width() as usize, src.height() as usize);
    let (dw, dh) = (width as usize, height as usize);
    if (sw, sh) == (dw, dh) || dw == 0 || dh == 0 || sw == 0 || sh == 0 {
        return if (sw, sh) == (dw, dh) {
            src.clone()
        } else {
            GrayImage::new(width, height)
        };
    }
    let xs = axis(sw, dw);
    let ys = axis(sh, dh);
    let data = src.as_raw();
    let row = |y: usize| &data[y * sw..(y + 1) * sw];
    let mut out = vec![0u8; dw * dh];
    let mut r0 = vec![0u32; dw];
    let mut r1 = vec![0u32; dw];
    let mut loaded: [Option<usize>; 2] = [None, None];
    let round8 = |v: u32| ((v + 128) >> 8).min(255) as u8;
    for dy in 0..dh {
        let dst = &mut out[dy * dw..(dy + 1) * dw];
        if dy < ys.min || dy >= ys.max {
            let y = if dy < ys.min { 0 } else { sh - 1 };
            hresize(row(y), &xs, &mut r0);
            loaded = [Some(y), loaded[1]];
            for (o, v) in dst.iter_mut().zip(&r0) {
                *o = round8(*v);
            }
            continue;
        }
        let y0 = ys.ofs[dy];
        if loaded[0] != Some(y0) {
            if loaded[1] == Some(y0) {
                std::mem::swap(&mut r0, &mut r1);
                loaded.swap(0, 1);
            } else {
                hresize(row(y0), &xs, &mut r0);
                loaded[0] = Some(y0);
            }
        }
        if loaded[1] != Some(y0 + 1) {
            hresize(row(y0 + 1), &xs, &mut r1);
            loaded[1] = Some(y0 + 1);
        }
        let [v0, v1] = ys.w[dy];
        for x in 0..dw {
            let v = (r0[x] * v0 + r1[x] * v1 + (1 << 15)) >> 16;
            dst[x] = v.min(255) as u8;
        }
    }
    GrayImage::from_raw(width, height, out).expect("sized")
}
