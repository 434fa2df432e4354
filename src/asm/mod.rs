//! Active Shape Model: iBUG `.pts` files, Procrustes alignment, the PCA shape model,
//! gray-level profile models, training, multi-resolution search and the model file.

mod landmarks;
mod model;
mod pca;
mod procrustes;
mod profile;
mod pts;

pub use landmarks::{mirror_shape, nme, normals, CONTOURS, MIRROR, OUTER_EYE_CORNERS};
pub use model::{AsmFit, AsmModel, AsmSettings, BoxMap, TrainSample};
pub use pca::{to_points, to_vector, ShapeModel};
pub use procrustes::{
    align, align_weighted, centroid, generalised_procrustes, normalise, Similarity,
};
pub use profile::{profile, profile_len, FloatImage, ProfileModel};
pub use pts::{format_pts, parse_pts, read_pts, write_pts, PtsError};
