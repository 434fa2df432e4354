//! Active Shape Model: iBUG `.pts` files, Procrustes alignment, the PCA shape model,
//! landmark descriptors, the trained cascade of shape-constrained updates, and its file.

mod cnn;
mod descriptor;
mod draws;
mod file;
pub mod gemm;
mod landmarks;
mod model;
mod pca;
mod procrustes;
mod pts;
mod ridge;
mod train;

pub use cnn::{
    decode_cells, default_cnn_paths, default_photo_cnn_paths, gate_weight, LandmarkCnn, Layer,
    LayerKind, CNN_VERSION, GATE_FROM, GATE_TO,
};
pub use descriptor::{describe, FloatImage, ImagePyramid, DESCRIPTOR_LEN};
pub use file::{default_model_paths, ModelFileError, MODEL_VERSION};
pub use landmarks::{
    bounding_box, bounds, eye_aspect_ratio, eye_corner_distance, looks_neutral, mirror_shape,
    mouth_opening, nme, normals, point_errors, shape_roll, BROWS, CONTOURS, IMAGE_LEFT_EYE,
    IMAGE_RIGHT_EYE, INNER_LIP_MIDDLE, JAW_POINTS, MIRROR, N_POINTS, OUTER_EYE_CORNERS,
};
pub use model::{AsmFit, AsmModel, AsmSettings, BoxMap, CascadeMap, FaceBox, Stage, TrainSample};
pub use pca::{to_points, to_vector, ShapeModel};
pub use procrustes::{
    align, align_weighted, centroid, generalised_procrustes, normalise, Similarity,
};
pub use pts::{format_pts, parse_pts, read_pts, write_pts, PtsError};
pub use ridge::Ridge;
