//! Integral images: `S(x, y) = Σ_{x' < x, y' < y} I(x', y')`, one row and column larger
//! than the image, so that the sum over any rectangle is four look-ups:
//!
//! ```text
//! Σ_{x ≤ x' < x+w, y ≤ y' < y+h} I = S(x, y) − S(x+w, y) − S(x, y+h) + S(x+w, y+h)
//! ```
//!
//! Sums and squared sums are kept in 32-bit integers that may wrap (as OpenCV's `CV_32S`
//! do): a rectangle's sum is still right as long as it fits in 32 bits, because the
//! wrap cancels in the difference. The tilted integral sums a 45° triangle,
//! `T(x, y) = Σ_{y' < y, |x' − x + 1| ≤ y − y' − 1} I(x', y')`.
//!
//! ```
//! use facemirror::detect::IntegralImage;
//! let img = image::GrayImage::from_raw(3, 2, vec![1, 2, 3, 4, 5, 6]).unwrap();
//! let ii = IntegralImage::new(&img, false);
//! // The bottom-right 2×2 block: 2 + 3 + 5 + 6.
//! assert_eq!(ii.rect_sum(1, 0, 2, 2), 16);
//! assert_eq!(ii.rect_sq_sum(0, 0, 1, 2), 1 + 16);
//! ```

use image::GrayImage;

/// Sum, squared-sum and (optionally) tilted integral images of one 8-bit image.
pub struct IntegralImage {
    /// Row length of every table: image width + 1.
    pub stride: usize,
    pub width: usize,
    pub height: usize,
    pub sum: Vec<i32>,
    pub sq_sum: Vec<i32>,
    pub tilted: Vec<i32>,
}

impl IntegralImage {
    pub fn new(img: &GrayImage, with_tilted: bool) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let stride = w + 1;
        let mut sum = vec![0i32; stride * (h + 1)];
        let mut sq_sum = vec![0i32; stride * (h + 1)];
        let data = img.as_raw();
        for y in 0..h {
            let (mut s, mut q) = (0i32, 0i32);
            let row = &data[y * w..(y + 1) * w];
            let (above, below) = sum.split_at_mut((y + 1) * stride);
            let (qa, qb) = sq_sum.split_at_mut((y + 1) * stride);
            let prev = &above[y * stride..];
            let qprev = &qa[y * stride..];
            for x in 0..w {
                let v = row[x] as i32;
                s = s.wrapping_add(v);
                q = q.wrapping_add(v * v);
                below[x + 1] = prev[x + 1].wrapping_add(s);
                qb[x + 1] = qprev[x + 1].wrapping_add(q);
            }
        }
        let tilted = if with_tilted {
            tilted_integral(img)
        } else {
            Vec::new()
        };
        IntegralImage {
            stride,
            width: w,
            height: h,
            sum,
            sq_sum,
            tilted,
        }
    }

    /// Sum over the `w`×`h` rectangle at `(x, y)`.
    pub fn rect_sum(&self, x: usize, y: usize, w: usize, h: usize) -> i32 {
        corners(&self.sum, self.stride, x, y, w, h)
    }

    /// Sum of squares over the rectangle (wrapped to 32 bits).
    pub fn rect_sq_sum(&self, x: usize, y: usize, w: usize, h: usize) -> i32 {
        corners(&self.sq_sum, self.stride, x, y, w, h)
    }
}

fn corners(t: &[i32], stride: usize, x: usize, y: usize, w: usize, h: usize) -> i32 {
    let a = t[y * stride + x];
    let b = t[y * stride + x + w];
    let c = t[(y + h) * stride + x];
    let d = t[(y + h) * stride + x + w];
    a.wrapping_sub(b).wrapping_sub(c).wrapping_add(d)
}

/// The tilted table by its recurrence
/// `T(x, y) = T(x−1, y−1) + T(x+1, y−1) − T(x, y−2) + I(x−1, y−1) + I(x−1, y−2)`,
/// evaluated on columns widened by the height so that the triangles never leave it.
fn tilted_integral(img: &GrayImage) -> Vec<i32> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let pad = h + 1;
    let ww = (w + 1 + 2 * pad) as usize;
    let px = |x: i64, y: i64| -> i32 {
        if x >= 0 && x < w && y >= 0 && y < h {
            img.get_pixel(x as u32, y as u32)[0] as i32
        } else {
            0
        }
    };
    let mut t = vec![0i32; ww * (h + 1) as usize];
    let at = |x: i64, y: i64| (y as usize) * ww + (x + pad) as usize;
    for y in 1..=h {
        for x in -pad + 1..w + pad {
            let mut v = px(x - 1, y - 1) + if y >= 2 { px(x - 1, y - 2) } else { 0 };
            v = v
                .wrapping_add(t[at(x - 1, y - 1)])
                .wrapping_add(t[at(x + 1, y - 1)]);
            if y >= 2 {
                v = v.wrapping_sub(t[at(x, y - 2)]);
            }
            t[at(x, y)] = v;
        }
    }
    let stride = (w + 1) as usize;
    let mut out = vec![0i32; stride * (h + 1) as usize];
    for y in 0..=h {
        for x in 0..=w {
            out[y as usize * stride + x as usize] = t[at(x, y)];
        }
    }
    out
}
