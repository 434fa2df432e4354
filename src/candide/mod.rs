//! The CANDIDE-3 parameterised face: the model read from a `.wfm`, its parameters,
//! the CPU reference of deformation and projection, the closed head built around the
//! mask, its default texture and OBJ import and export.
//!
//! The geometry follows Ahlberg's report: a neutral vertex vector `g`, shape units `S` and
//! animation units `A`, and a global motion,
//!
//! ```text
//! g(σ, α) = R · s · (g + S σ + A α) + t
//! ```
//!
//! Model axes: x to the viewer's right when the face looks at the viewer, y up, z out of
//! the face (the nose tip has the largest z).

mod deform;
mod eyes;
mod gltf;
mod hair;
mod head;
mod layout;
mod obj;
mod params;
mod sides;
mod subdivide;
mod texture;
mod wfm;

pub use deform::{rotation_matrix, vertex_normals, DeformBasis, VertexFans};
pub use eyes::{GAZE_UNITS, LID_UNITS};
pub use gltf::{head_rotation, write_gltf, GltfError, GltfHead, Performance, METRES_PER_UNIT};
pub use hair::Hairline;
pub use head::{HeadMesh, MeshPart, HAIR_COLOUR};
pub use obj::{export_obj, import_neutral_obj, ObjError};
pub use params::{ParamSpec, Params, ParamsError, Pose, UnitKind};
pub use sides::{side_unit_name, unsided_name, SidePair, MIDLINE_BLEND, SIDED_AUS};
pub use subdivide::{Stencils, Subdivision, MAX_SUBDIVISION};
pub use texture::{paint_default_texture, rasterize_mask, skin_tone, uv_to_texel};
pub use wfm::{parse_wfm, read_wfm, WfmError};

use glam::{Vec2, Vec3};

/// One animation or shape unit: a named set of vertex displacements per unit weight.
/// A vertex may be listed more than once; its displacements add up.
#[derive(Debug, Clone, PartialEq)]
pub struct Unit {
    pub name: String,
    pub deltas: Vec<(u32, Vec3)>,
}

/// The model as the `.wfm` file defines it (with [`CandideModel::load`], also the per-side
/// units of [`SIDED_AUS`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CandideModel {
    pub vertices: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    /// Animation units in file order (the `au` parameters).
    pub aus: Vec<Unit>,
    /// Shape units in file order (the `su` parameters).
    pub sus: Vec<Unit>,
    /// Texture coordinates per vertex: u to the right, v down, in [0, 1].
    pub uvs: Vec<Vec2>,
    /// False for vertices the file leaves untextured (`0 0`).
    pub textured: Vec<bool>,
    /// The animation parameter values stored in the file.
    pub default_au: Vec<f32>,
    /// The shape parameter values stored in the file.
    pub default_su: Vec<f32>,
    /// The texture file the `.wfm` names, if any.
    pub texture_file: Option<String>,
}

impl CandideModel {
    /// Reads a model from a `.wfm` file, makes its lids cover the irises
    /// ([`CandideModel::with_closing_lids`]) and appends the per-side units
    /// ([`CandideModel::with_side_units`]) and the gaze units
    /// ([`CandideModel::with_gaze_units`]).
    pub fn load(path: &std::path::Path) -> Result<Self, WfmError> {
        read_wfm(path).map(|m| m.with_closing_lids().with_side_units().with_gaze_units())
    }

    /// The index of the animation unit with this name (case-insensitive).
    pub fn au_index(&self, name: &str) -> Option<usize> {
        find_unit(&self.aus, name)
    }

    /// The index of the shape unit with this name (case-insensitive).
    pub fn su_index(&self, name: &str) -> Option<usize> {
        find_unit(&self.sus, name)
    }

    pub fn au_names(&self) -> impl Iterator<Item = &str> {
        self.aus.iter().map(|u| u.name.as_str())
    }

    pub fn su_names(&self) -> impl Iterator<Item = &str> {
        self.sus.iter().map(|u| u.name.as_str())
    }

    /// The model's triangle edges, each once, as `[low, high]` vertex indices.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        head::unique_edges(&self.faces)
    }

    /// Identity pose, unit scale, and the parameter values stored in the file.
    pub fn neutral_params(&self) -> Params {
        Params {
            pose: Pose::default(),
            au: self.default_au.clone(),
            su: self.default_su.clone(),
        }
    }
}

fn find_unit(units: &[Unit], name: &str) -> Option<usize> {
    let name = name.trim();
    units.iter().position(|u| u.name.eq_ignore_ascii_case(name))
}
