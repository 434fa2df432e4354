//! Reading images. JPEGs are decoded by libjpeg-turbo (as OpenCV's `imread` decodes them,
//! so detector input is pixel-identical to OpenCV's); other formats by the `image` crate.

use std::path::{Path, PathBuf};

use image::metadata::Orientation;
use image::{ImageDecoder, RgbImage};

/// An image that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot read the image")]
pub struct ImageLoadError {
    pub path: PathBuf,
    #[source]
    pub source: DecodeError,
}

/// Why image bytes did not become an image.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Image(#[from] image::ImageError),
    #[error(transparent)]
    Jpeg(#[from] turbojpeg::Error),
    #[error("the image is empty")]
    Empty,
    #[error(
        "the image is {width}x{height}, more than the {limit}-pixel limit \
         (FACEMIRROR_MAX_PIXELS sets another)"
    )]
    TooLarge { width: u64, height: u64, limit: u64 },
    #[error("the JPEG decoder returned a short image")]
    Short,
}

/// The most pixels an image may have before it is decoded (width × height read from its
/// header): 100 megapixels, about 300 MB decoded. `FACEMIRROR_MAX_PIXELS` sets another.
pub const DEFAULT_MAX_PIXELS: u64 = 100_000_000;

/// The pixel budget in force: `FACEMIRROR_MAX_PIXELS` or [`DEFAULT_MAX_PIXELS`].
pub fn max_pixels() -> u64 {
    std::env::var("FACEMIRROR_MAX_PIXELS")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .filter(|&n: &u64| n > 0)
        .unwrap_or(DEFAULT_MAX_PIXELS)
}

fn check_budget(width: u64, height: u64, limit: u64) -> Result<(), DecodeError> {
    if width == 0 || height == 0 {
        return Err(DecodeError::Empty);
    }
    if width.saturating_mul(height) > limit {
        return Err(DecodeError::TooLarge {
            width,
            height,
            limit,
        });
    }
    Ok(())
}

/// Decodes image bytes (JPEG, PNG) to 8-bit RGB, upright by its EXIF orientation as
/// OpenCV's `imread` turns it; CMYK JPEGs are converted as `imread` converts them. An image
/// whose header claims more than [`max_pixels`] is refused before anything is decoded.
pub fn decode_rgb(bytes: &[u8]) -> Result<RgbImage, DecodeError> {
    decode_rgb_within(bytes, max_pixels())
}

/// [`decode_rgb`] with an explicit pixel budget.
pub fn decode_rgb_within(bytes: &[u8], max_pixels: u64) -> Result<RgbImage, DecodeError> {
    let img = if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        decode_jpeg(bytes, max_pixels)?
    } else {
        let mut reader =
            image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format()?;
        reader.limits(limits_for(max_pixels));
        let (w, h) = reader.into_dimensions()?;
        check_budget(w as u64, h as u64, max_pixels)?;
        let mut reader =
            image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format()?;
        reader.limits(limits_for(max_pixels));
        let mut decoder = reader.into_decoder()?;
        let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
        let mut img = image::DynamicImage::from_decoder(decoder)?;
        img.apply_orientation(orientation);
        return Ok(img.to_rgb8());
    };
    Ok(img)
}

fn limits_for(max_pixels: u64) -> image::Limits {
    let mut limits = image::Limits::default();
    // 16-bit RGBA is 8 bytes a pixel, the most a decoder here allocates per pixel.
    limits.max_alloc = Some(max_pixels.saturating_mul(8));
    limits
}

/// libjpeg-turbo, as OpenCV decodes JPEGs (so detector input matches OpenCV's).
fn decode_jpeg(bytes: &[u8], max_pixels: u64) -> Result<RgbImage, DecodeError> {
    let header = turbojpeg::read_header(bytes)?;
    check_budget(header.width as u64, header.height as u64, max_pixels)?;
    let cmyk = matches!(
        header.colorspace,
        turbojpeg::Colorspace::CMYK | turbojpeg::Colorspace::YCCK
    );
    let format = if cmyk {
        turbojpeg::PixelFormat::CMYK
    } else {
        turbojpeg::PixelFormat::RGB
    };
    let img = turbojpeg::decompress(bytes, format)?;
    let channels = if cmyk { 4 } else { 3 };
    let mut data = Vec::with_capacity(img.width * img.height * 3);
    for row in img.pixels.chunks_exact(img.pitch).take(img.height) {
        let row = &row[..img.width * channels];
        if cmyk {
            // Adobe's CMYK JPEGs store inverted inks, so each channel is ink × black / 255
            // (what `imread` computes).
            for p in row.chunks_exact(4) {
                let k = p[3] as u32;
                data.extend((0..3).map(|c| ((p[c] as u32 * k + 127) / 255) as u8));
            }
        } else {
            data.extend_from_slice(row);
        }
    }
    let img =
        RgbImage::from_raw(img.width as u32, img.height as u32, data).ok_or(DecodeError::Short)?;
    Ok(apply_exif_orientation(bytes, img))
}

/// Turns a JPEG's pixels upright by its EXIF orientation tag (none: as stored).
fn apply_exif_orientation(bytes: &[u8], img: RgbImage) -> RgbImage {
    let orientation = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(bytes))
        .and_then(|mut d| d.orientation())
        .unwrap_or(Orientation::NoTransforms);
    if orientation == Orientation::NoTransforms {
        return img;
    }
    let mut dynamic = image::DynamicImage::ImageRgb8(img);
    dynamic.apply_orientation(orientation);
    dynamic.into_rgb8()
}

/// Reads an image file as 8-bit RGB (see [`decode_rgb`]).
pub fn load_rgb(path: &Path) -> Result<RgbImage, ImageLoadError> {
    let err = |source: DecodeError| ImageLoadError {
        path: path.to_path_buf(),
        source,
    };
    let bytes = crate::fileio::read_bytes(path, crate::fileio::MAX_BINARY_BYTES)
        .map_err(|e| err(e.into()))?;
    decode_rgb(&bytes).map_err(err)
}

/// The image files of a folder, sorted by name.
pub fn list_images(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|f| is_image_path(f))
        .collect();
    files.sort();
    Ok(files)
}

/// A folder given as input that gives no images.
#[derive(Debug, thiserror::Error)]
pub enum InputsError {
    #[error("{path}: cannot read the folder")]
    ReadFolder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: the folder holds no JPEG or PNG images")]
    NoImages { path: PathBuf },
}

/// Expands folders into their image files, sorted; files are kept as given (a file that
/// is not an image fails later, when it is read, with its own reason).
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, InputsError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let files = list_images(p).map_err(|source| InputsError::ReadFolder {
                path: p.clone(),
                source,
            })?;
            if files.is_empty() {
                return Err(InputsError::NoImages { path: p.clone() });
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Runs `per_image` on every readable image of `files` and prints the line it returns;
/// an unreadable image, or a drawing `per_image` could not write, is reported on stderr
/// and counted. Returns the count; a failed write to standard output ends the loop.
pub fn for_each_image<E: std::error::Error + 'static>(
    files: &[PathBuf],
    mut per_image: impl FnMut(&Path, &RgbImage) -> (String, Result<(), E>),
) -> Result<usize, crate::fileio::StdoutError> {
    let mut failed = 0;
    for f in files {
        let rgb = match load_rgb(f) {
            Ok(i) => i,
            Err(e) => {
                eprintln!("facemirror: {}", crate::fileio::error_line(&e));
                failed += 1;
                continue;
            }
        };
        let (line, drawn) = per_image(f, &rgb);
        crate::fileio::print_line(&line)?;
        if let Err(e) = drawn {
            eprintln!("facemirror: {}", crate::fileio::error_line(&e));
            failed += 1;
        }
    }
    Ok(failed)
}

/// True for file names the image readers take (by extension).
pub fn is_image_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png"))
        .unwrap_or(false)
}

/// An image turned by `degrees` about its centre (positive: clockwise on screen, since y
/// points down) onto a canvas just large enough to hold all of it, the border repeated
/// outside; and the map from an original pixel position to its place in the result.
///
/// A pixel `q` of the result shows the original at `c + R(−φ)(q − m)`, with `c` and `m`
/// the two centres and `R(φ)` the rotation by `φ` in image axes.
///
/// ```
/// let img = image::RgbImage::from_pixel(4, 2, image::Rgb([9, 9, 9]));
/// let (out, to_out) = facemirror::imageio::rotate_rgb(&img, 90.0);
/// assert_eq!((out.width(), out.height()), (2, 4));
/// let p = to_out([3.0, 0.0]);
/// assert!((p[0] - 1.0).abs() < 1e-9 && (p[1] - 3.0).abs() < 1e-9);
/// ```
pub fn rotate_rgb(img: &RgbImage, degrees: f64) -> (RgbImage, impl Fn([f64; 2]) -> [f64; 2]) {
    let (sin, cos) = degrees.to_radians().sin_cos();
    let (w, h) = (img.width() as f64, img.height() as f64);
    let ow = (w * cos.abs() + h * sin.abs()).round().max(1.0);
    let oh = (w * sin.abs() + h * cos.abs()).round().max(1.0);
    let c = [(w - 1.0) / 2.0, (h - 1.0) / 2.0];
    let m = [(ow - 1.0) / 2.0, (oh - 1.0) / 2.0];
    let mut out = RgbImage::new(ow as u32, oh as u32);
    if img.width() > 0 && img.height() > 0 {
        for (qx, qy, px) in out.enumerate_pixels_mut() {
            let (u, v) = (qx as f64 - m[0], qy as f64 - m[1]);
            let x = (c[0] + cos * u + sin * v).clamp(0.0, w - 1.0);
            let y = (c[1] - sin * u + cos * v).clamp(0.0, h - 1.0);
            let (x0, y0) = (x as u32, y as u32);
            let (x1, y1) = (
                (x0 + 1).min(img.width() - 1),
                (y0 + 1).min(img.height() - 1),
            );
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            for ch in 0..3 {
                let at = |x: u32, y: u32| img.get_pixel(x, y)[ch] as f64;
                let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
                let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
                px[ch] = (top + (bottom - top) * fy).round() as u8;
            }
        }
    }
    let to_out = move |p: [f64; 2]| {
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        [m[0] + cos * dx - sin * dy, m[1] + sin * dx + cos * dy]
    };
    (out, to_out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_read_keeps_its_cause() {
        use std::error::Error;
        let e = load_rgb(Path::new("/nonexistent/face.png")).unwrap_err();
        let io = e
            .source()
            .and_then(|s| s.downcast_ref::<DecodeError>())
            .and_then(|d| match d {
                DecodeError::Io(io) => Some(io.kind()),
                _ => None,
            });
        assert_eq!(io, Some(std::io::ErrorKind::NotFound));
        let line = crate::fileio::error_line(&e);
        assert!(
            line.starts_with("/nonexistent/face.png: cannot read the image: "),
            "{line}"
        );
        // Bytes that are no image: the decoder's own error is the cause.
        let e = decode_rgb(b"not an image at all").unwrap_err();
        assert!(matches!(e, DecodeError::Image(_)), "{e:?}");
    }

    /// A `width`×`height` JPEG of `pixels` in `format` (RGB or CMYK).
    fn jpeg(pixels: &[u8], width: usize, height: usize, format: turbojpeg::PixelFormat) -> Vec<u8> {
        let image = turbojpeg::Image {
            pixels,
            width,
            pitch: width * format.size(),
            height,
            format,
        };
        turbojpeg::compress(image, 95, turbojpeg::Subsamp::None)
            .unwrap()
            .to_vec()
    }

    /// `jpeg` with an EXIF block whose Orientation tag is `o`, right after the SOI marker.
    fn with_orientation(jpeg: &[u8], o: u16) -> Vec<u8> {
        let mut tiff = b"MM\0\x2a\0\0\0\x08".to_vec();
        tiff.extend([0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1]);
        tiff.extend(o.to_be_bytes());
        tiff.extend([0, 0, 0, 0, 0, 0]);
        let mut app1 = b"Exif\0\0".to_vec();
        app1.extend(tiff);
        let mut out = jpeg[..2].to_vec();
        out.extend([0xFF, 0xE1]);
        out.extend(((app1.len() + 2) as u16).to_be_bytes());
        out.extend(app1);
        out.extend(&jpeg[2..]);
        out
    }

    #[test]
    fn an_oversized_header_is_refused_before_decoding() {
        let small = jpeg(&[128; 16 * 8 * 3], 16, 8, turbojpeg::PixelFormat::RGB);
        assert!(decode_rgb_within(&small, 128).is_ok());
        let e = decode_rgb_within(&small, 127).unwrap_err();
        assert!(
            e.to_string()
                .contains("16x8, more than the 127-pixel limit"),
            "{e}"
        );
        let png = {
            let mut b = Vec::new();
            RgbImage::new(20, 10)
                .write_to(&mut std::io::Cursor::new(&mut b), image::ImageFormat::Png)
                .unwrap();
            b
        };
        assert!(decode_rgb_within(&png, 200).is_ok());
        assert!(decode_rgb_within(&png, 199)
            .unwrap_err()
            .to_string()
            .contains("20x10"));
    }

    #[test]
    fn cmyk_jpegs_are_read_as_imread_reads_them() {
        // Adobe CMYK stores inverted inks: (255, 0, 0, 255) is no cyan, full magenta and
        // yellow, no black: red. Black at half (K' = 128) halves every channel.
        let pixels: Vec<u8> = [[255u8, 0, 0, 255], [255, 255, 255, 128]]
            .iter()
            .flat_map(|p| p.repeat(8 * 8))
            .collect();
        let bytes = jpeg(&pixels, 8, 16, turbojpeg::PixelFormat::CMYK);
        let img = decode_rgb(&bytes).unwrap();
        let red = img.get_pixel(4, 3).0;
        let grey = img.get_pixel(4, 12).0;
        assert!(red[0] > 240 && red[1] < 15 && red[2] < 15, "{red:?}");
        assert!(grey.iter().all(|&c| (118..=138).contains(&c)), "{grey:?}");
    }

    #[test]
    fn exif_orientation_turns_the_pixels_upright() {
        // 32×16: left half white, right half black.
        let pixels: Vec<u8> = (0..16 * 32)
            .flat_map(|i| if i % 32 < 16 { [255u8; 3] } else { [0u8; 3] })
            .collect();
        let plain = jpeg(&pixels, 32, 16, turbojpeg::PixelFormat::RGB);
        let as_stored = decode_rgb(&plain).unwrap();
        assert_eq!(as_stored.dimensions(), (32, 16));
        // Orientation 6: shown turned 90° clockwise, so the white half ends on top.
        let turned = decode_rgb(&with_orientation(&plain, 6)).unwrap();
        assert_eq!(turned.dimensions(), (16, 32));
        assert!(turned.get_pixel(8, 4).0[0] > 200, "white on top");
        assert!(turned.get_pixel(8, 28).0[0] < 50, "black below");
        // Orientation 1 changes nothing.
        assert_eq!(decode_rgb(&with_orientation(&plain, 1)).unwrap(), as_stored);
    }
}

/// How [`relight_rgb`] changes a photo's light, to measure landmarks under poor light.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Light {
    /// The photo as it is.
    #[default]
    Unchanged,
    /// A dim room: a quarter of the light, then sensor noise (σ = 3 grey levels) and
    /// rounding to whole levels, so the face's detail sits in a few noisy levels.
    Dim,
    /// A lamp beside the face: the light falls from 1.25× at the right edge to 0.25× at
    /// the left, so one side of the face is bright and the other dark.
    Lamp,
}

/// The photo under `light`; the noise is seeded by `seed`, so a photo is relit the same
/// way every run.
///
/// ```
/// use facemirror::imageio::{relight_rgb, Light};
/// let img = image::RgbImage::from_pixel(4, 1, image::Rgb([200, 200, 200]));
/// let lamp = relight_rgb(&img, Light::Lamp, 1);
/// assert_eq!(lamp.get_pixel(0, 0)[0], 50);
/// assert_eq!(lamp.get_pixel(3, 0)[0], 250);
/// assert_eq!(relight_rgb(&img, Light::Unchanged, 1), img);
/// ```
pub fn relight_rgb(img: &RgbImage, light: Light, seed: u64) -> RgbImage {
    let w = (img.width().max(2) - 1) as f64;
    let mut noise = crate::noise::Gaussian::new(seed);
    let mut out = img.clone();
    for (x, _, px) in out.enumerate_pixels_mut() {
        for c in px.0.iter_mut() {
            let v = *c as f64;
            let lit = match light {
                Light::Unchanged => v,
                Light::Dim => 0.25 * v + 3.0 * noise.normal(),
                Light::Lamp => v * (0.25 + x as f64 / w),
            };
            *c = lit.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}
