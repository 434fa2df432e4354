//! Everything the renderer needs about the head, loaded once: the model, the closed head
//! mesh, and the face texture with its skin tone.

use std::path::{Path, PathBuf};

use glam::Vec3;
use image::RgbaImage;

use crate::candide::{
    import_neutral_obj, paint_default_texture, skin_tone, CandideModel, HeadMesh, ObjError,
    WfmError,
};
use crate::data::{DataDirs, DataNotFound};

/// Side of the default painted texture, in texels.
pub const DEFAULT_TEXTURE_SIZE: u32 = 1024;

/// Why the head could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Data(#[from] DataNotFound),
    #[error(transparent)]
    Model(#[from] WfmError),
    #[error(transparent)]
    Mesh(#[from] ObjError),
    #[error("{path}: cannot read the texture image: {message}")]
    Texture { path: PathBuf, message: String },
}

/// The model, its closed head and the texture it wears.
pub struct HeadScene {
    pub model: CandideModel,
    pub head: HeadMesh,
    pub texture: RgbaImage,
    /// Linear RGB skin colour of the texture, for the shell and neck.
    pub skin: Vec3,
}

impl HeadScene {
    /// Loads the CANDIDE-3 model from the data directories, optionally replacing its
    /// neutral mesh by an OBJ and its texture by an image in the same UV layout.
    pub fn load(
        data: &DataDirs,
        mesh: Option<&Path>,
        texture: Option<&Path>,
    ) -> Result<Self, SceneError> {
        let mut model = CandideModel::load(&data.candide()?)?;
        if let Some(obj) = mesh {
            model = import_neutral_obj(&model, obj)?;
        }
        let texture = match texture {
            Some(p) => load_texture(p)?,
            None => paint_default_texture(&model, DEFAULT_TEXTURE_SIZE),
        };
        Ok(Self::from_parts(model, texture))
    }

    /// The same scene with the head smoothed by `levels` steps of subdivision.
    pub fn smoothed(mut self, levels: u32) -> Self {
        self.head = self.head.subdivided(levels);
        self
    }

    pub fn from_parts(model: CandideModel, texture: RgbaImage) -> Self {
        let head = HeadMesh::build(&model);
        let skin = skin_tone(&model, &texture);
        HeadScene {
            model,
            head,
            texture,
            skin,
        }
    }
}

/// The largest texture side read.
pub const MAX_TEXTURE_SIDE: u32 = 8192;

/// Reads an image file as RGBA, with the file named in the error.
pub fn load_texture(path: &Path) -> Result<RgbaImage, SceneError> {
    let err = |message: String| SceneError::Texture {
        path: path.to_path_buf(),
        message,
    };
    let bytes = crate::fileio::read_bytes(path, crate::fileio::MAX_BINARY_BYTES)
        .map_err(|e| err(e.to_string()))?;
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(|e| err(e.to_string()))
    };
    // The texture is sampled on a head a few hundred pixels tall: a side over 8192 px
    // only costs memory and time (a 12000² PNG took 3 GB), so it is refused unread.
    let (w, h) = reader()?
        .into_dimensions()
        .map_err(|e| err(e.to_string()))?;
    if w > MAX_TEXTURE_SIDE || h > MAX_TEXTURE_SIDE {
        return Err(err(format!(
            "the texture is {w}x{h}; textures up to {MAX_TEXTURE_SIDE} pixels on a side are taken"
        )));
    }
    let img = reader()?.decode().map_err(|e| err(e.to_string()))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(err("the image is empty".into()));
    }
    Ok(img.to_rgba8())
}
