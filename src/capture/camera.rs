//! The webcam as a frame source, through nokhwa's Video4Linux backend. nokhwa hands over
//! the raw buffer; MJPEG is decoded with libjpeg-turbo (as every JPEG here), YUYV and
//! NV12 with nokhwa's converters.

use std::time::Instant;

use image::RgbImage;
use nokhwa::pixel_format::RgbFormat;
use nokhwa::utils::{
    ApiBackend, CameraFormat, CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType,
    Resolution,
};
use nokhwa::Camera;

use super::{CaptureError, Frame, FrameSource};

/// A camera the system offers.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    pub index: u32,
    pub name: String,
    pub description: String,
}

/// Lists the cameras; an empty list when there are none (or no Video4Linux at all).
pub fn list_cameras() -> Vec<CameraInfo> {
    nokhwa::query(ApiBackend::Video4Linux)
        .unwrap_or_default()
        .into_iter()
        .filter_map(|c| {
            Some(CameraInfo {
                index: c.index().as_index().ok()?,
                name: c.human_name(),
                description: c.description().to_string(),
            })
        })
        .collect()
}

/// Which camera, and the format wished for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraRequest {
    pub index: u32,
    /// Wanted resolution (the closest the camera has); `None`: 640×480.
    pub size: Option<(u32, u32)>,
    /// Wanted frame rate; `None`: 30.
    pub fps: Option<u32>,
}

/// An open webcam stream.
pub struct Webcam {
    camera: Camera,
    index: u32,
    next: u64,
    started: Option<Instant>,
}

impl Webcam {
    pub fn open(request: CameraRequest) -> Result<Webcam, CaptureError> {
        let index = request.index;
        let err = |message: String| CaptureError::Camera { index, message };
        let device = format!("/dev/video{index}");
        if !std::path::Path::new(&device).exists() {
            let others = list_cameras();
            return Err(err(if others.is_empty() {
                format!("{device} does not exist: no camera is plugged in")
            } else {
                let list: Vec<String> = others
                    .iter()
                    .map(|c| format!("{} ({})", c.index, c.name))
                    .collect();
                format!("{device} does not exist; cameras: {}", list.join(", "))
            }));
        }
        let (w, h) = request.size.unwrap_or((640, 480));
        let wanted = CameraFormat::new(
            Resolution::new(w, h),
            FrameFormat::MJPEG,
            request.fps.unwrap_or(30),
        );
        let format = RequestedFormat::new::<RgbFormat>(RequestedFormatType::Closest(wanted));
        let mut camera =
            Camera::with_backend(CameraIndex::Index(index), format, ApiBackend::Video4Linux)
                .or_else(|_| {
                    // A camera without MJPEG: take whatever format it has.
                    Camera::with_backend(
                        CameraIndex::Index(index),
                        RequestedFormat::new::<RgbFormat>(RequestedFormatType::None),
                        ApiBackend::Video4Linux,
                    )
                })
                .map_err(|e| err(format!("cannot open {device}: {e}")))?;
        camera
            .open_stream()
            .map_err(|e| err(format!("cannot start streaming from {device}: {e}")))?;
        Ok(Webcam {
            camera,
            index,
            next: 0,
            started: None,
        })
    }

    fn decode(&self, raw: &[u8]) -> Result<RgbImage, String> {
        let res = self.camera.resolution();
        let (w, h) = (res.width(), res.height());
        let rgb = match self.camera.frame_format() {
            FrameFormat::MJPEG => {
                return crate::imageio::decode_rgb(raw).map_err(|e| e.to_string())
            }
            FrameFormat::YUYV => {
                nokhwa::utils::yuyv422_to_rgb(raw, false).map_err(|e| e.to_string())?
            }
            FrameFormat::NV12 => {
                nokhwa::utils::nv12_to_rgb(res, raw, false).map_err(|e| e.to_string())?
            }
            FrameFormat::RAWRGB => raw.to_vec(),
            FrameFormat::RAWBGR => raw
                .chunks_exact(3)
                .flat_map(|p| [p[2], p[1], p[0]])
                .collect(),
            FrameFormat::GRAY => raw.iter().flat_map(|&g| [g, g, g]).collect(),
        };
        RgbImage::from_raw(w, h, rgb)
            .ok_or_else(|| format!("a {w}x{h} frame came with too few bytes"))
    }
}

impl FrameSource for Webcam {
    fn next_frame(&mut self) -> Option<Result<Frame, CaptureError>> {
        let err = |message: String| CaptureError::Camera {
            index: self.index,
            message,
        };
        let raw = match self.camera.frame_raw() {
            Ok(r) => r.into_owned(),
            Err(e) => return Some(Err(err(format!("the camera stopped: {e}")))),
        };
        let started = *self.started.get_or_insert_with(Instant::now);
        let image = match self.decode(&raw) {
            Ok(i) => i,
            Err(e) => return Some(Err(err(format!("a frame could not be decoded: {e}")))),
        };
        let index = self.next;
        self.next += 1;
        Some(Ok(Frame {
            index,
            timestamp: started.elapsed().as_secs_f64(),
            image,
            name: format!("/dev/video{}", self.index),
        }))
    }

    fn len_hint(&self) -> Option<usize> {
        None
    }

    fn fps(&self) -> Option<f64> {
        None
    }

    fn describe(&self) -> String {
        let f = self.camera.camera_format();
        format!(
            "camera {} ({}, {}x{} {} at {} fps)",
            self.index,
            self.camera.info().human_name(),
            f.width(),
            f.height(),
            f.format(),
            f.frame_rate()
        )
    }
}

impl Drop for Webcam {
    fn drop(&mut self) {
        let _ = self.camera.stop_stream();
    }
}
