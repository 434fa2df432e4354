//! Several cascades tried in turn: the first that finds a face gives the boxes.
//!
//! No single OpenCV cascade finds every face (on faces68/val `alt` misses one in eight);
//! the later cascades only run on images where the earlier ones found nothing, so the
//! common case costs one scan.

use image::GrayImage;

use super::{detect, Cascade, CascadeError, DetectParams, Rect};

/// The cascades of the default chain, in the order they are tried.
pub const DEFAULT_CHAIN: [&str; 3] = ["alt", "default", "alt2"];

/// Boxes found by one cascade of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainDetection {
    /// Index of the cascade in the chain that found them.
    pub cascade: usize,
    pub faces: Vec<Rect>,
}

/// An ordered list of cascades with their names.
pub struct DetectorChain {
    pub cascades: Vec<(String, Cascade)>,
    pub params: DetectParams,
}

impl DetectorChain {
    /// Loads each named cascade (a name from [`super::NAMED_CASCADES`] or a path).
    pub fn load(names: &[&str], params: DetectParams) -> Result<DetectorChain, CascadeError> {
        let cascades = names
            .iter()
            .map(|n| Cascade::load(n).map(|c| (n.to_string(), c)))
            .collect::<Result<_, _>>()?;
        Ok(DetectorChain { cascades, params })
    }

    /// The default chain, [`DEFAULT_CHAIN`].
    pub fn standard() -> Result<DetectorChain, CascadeError> {
        DetectorChain::load(&DEFAULT_CHAIN, DetectParams::default())
    }

    /// Detects in a prepared (gray, equalised) image with the first cascade that finds
    /// anything; `None` when none does. Cheap, for frames where a face is expected.
    pub fn detect_first(&self, gray: &GrayImage) -> Option<ChainDetection> {
        self.cascades.iter().enumerate().find_map(|(i, (_, c))| {
            let faces = detect(c, gray, &self.params);
            (!faces.is_empty()).then_some(ChainDetection { cascade: i, faces })
        })
    }
}
