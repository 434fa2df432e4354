//! Reading images. JPEGs are decoded by libjpeg-turbo (as OpenCV's `imread` decodes them,
//! so detector input is pixel-identical to OpenCV's); other formats by the `image` crate.

use std::path::{Path, PathBuf};

use image::RgbImage;

/// An image that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot read the image: {message}")]
pub struct ImageLoadError {
    pub path: PathBuf,
    pub message: String,
}

/// Decodes image bytes (JPEG, PNG) to 8-bit RGB.
pub fn decode_rgb(bytes: &[u8]) -> Result<RgbImage, String> {
    if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        let img =
            turbojpeg::decompress(bytes, turbojpeg::PixelFormat::RGB).map_err(|e| e.to_string())?;
        if img.width == 0 || img.height == 0 {
            return Err("the image is empty".into());
        }
        let mut data = Vec::with_capacity(img.width * img.height * 3);
        for row in img.pixels.chunks_exact(img.pitch).take(img.height) {
            data.extend_from_slice(&row[..img.width * 3]);
        }
        return RgbImage::from_raw(img.width as u32, img.height as u32, data)
            .ok_or_else(|| "short image".to_string());
    }
    let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
    if img.width() == 0 || img.height() == 0 {
        return Err("the image is empty".into());
    }
    Ok(img.to_rgb8())
}

/// Reads an image file as 8-bit RGB.
pub fn load_rgb(path: &Path) -> Result<RgbImage, ImageLoadError> {
    let err = |message: String| ImageLoadError {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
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

/// True for file names the image readers take (by extension).
pub fn is_image_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png"))
        .unwrap_or(false)
}
