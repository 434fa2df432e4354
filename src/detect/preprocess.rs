//! Grayscale conversion and histogram equalisation, bit-exact with OpenCV's
//! `cvtColor(BGR2GRAY)` and `equalizeHist` on 8-bit images.

use image::{GrayImage, RgbImage};

/// `Y = (9798 R + 19235 G + 3735 B + 2^14) >> 15`: ITU-R BT.601 luma in the 15-bit fixed
/// point of OpenCV 4's vectorised `cvtColor` (its older 14-bit table differs by one
/// level for a few colours).
///
/// ```
/// use facemirror::detect::to_gray;
/// let rgb = image::RgbImage::from_raw(2, 1, vec![255, 0, 0, 10, 200, 30]).unwrap();
/// assert_eq!(to_gray(&rgb).into_raw(), vec![76, 124]);
/// ```
pub fn to_gray(rgb: &RgbImage) -> GrayImage {
    let (w, h) = rgb.dimensions();
    let data = rgb
        .as_raw()
        .chunks_exact(3)
        .map(|p| {
            ((p[0] as u32 * 9798 + p[1] as u32 * 19235 + p[2] as u32 * 3735 + (1 << 14)) >> 15)
                as u8
        })
        .collect();
    GrayImage::from_raw(w, h, data).expect("same size")
}

/// Histogram equalisation: with `h` the histogram and `i0` the darkest level present,
/// level `i` maps to `round(255 · Σ_{i0<j≤i} h[j] / (N − h[i0]))`, so the darkest level
/// becomes 0 and the brightest 255. A constant image stays constant.
///
/// ```
/// use facemirror::detect::equalize_hist;
/// let img = image::GrayImage::from_raw(4, 1, vec![10, 10, 20, 30]).unwrap();
/// assert_eq!(equalize_hist(&img).into_raw(), vec![0, 0, 128, 255]);
/// ```
pub fn equalize_hist(gray: &GrayImage) -> GrayImage {
    let mut hist = [0i32; 256];
    for &v in gray.as_raw() {
        hist[v as usize] += 1;
    }
    let total = gray.as_raw().len() as i32;
    let mut lut = [0u8; 256];
    let Some(first) = hist.iter().position(|&c| c > 0) else {
        return gray.clone();
    };
    if hist[first] == total {
        return GrayImage::from_pixel(gray.width(), gray.height(), image::Luma([first as u8]));
    }
    // OpenCV computes this in single precision and rounds half to even.
    let scale = 255.0f32 / (total - hist[first]) as f32;
    let mut sum = 0i32;
    for i in first + 1..256 {
        sum += hist[i];
        lut[i] = (sum as f32 * scale).round_ties_even().clamp(0.0, 255.0) as u8;
    }
    let data = gray.as_raw().iter().map(|&v| lut[v as usize]).collect();
    GrayImage::from_raw(gray.width(), gray.height(), data).expect("same size")
}
