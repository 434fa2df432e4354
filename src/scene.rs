//! Everything the renderer needs about the head, loaded once: the model, the closed head
//! mesh, and the face texture with its skin tone.

use std::path::{Path, PathBuf};

use glam::Vec3;
use image::RgbaImage;

use crate::candide::{
    import_neutral_obj, paint_default_texture, skin_tone, CandideModel, HeadMesh, ObjError,
    WfmError, MAX_SUBDIVISION,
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
    #[error("{path}: cannot read the texture image")]
    Texture {
        path: PathBuf,
        #[source]
        source: TextureProblem,
    },
}

/// What was wrong with a texture image.
#[derive(Debug, thiserror::Error)]
pub enum TextureProblem {
    #[error(transparent)]
    Decode(#[from] crate::imageio::DecodeError),
    #[error("the texture is {width}x{height}; textures up to {MAX_TEXTURE_SIDE} pixels on a side are taken")]
    TooLarge { width: u32, height: u32 },
}

/// The head's look as a user chooses it: mesh and texture replacements, and how smooth.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Look {
    /// A face texture in the CANDIDE-3 UV layout (default: painted by facemirror).
    pub texture: Option<PathBuf>,
    /// A neutral mesh OBJ with the model's vertex order.
    pub mesh: Option<PathBuf>,
    /// Loop subdivision steps, if the user fixed them.
    pub subdivision: Option<u32>,
}

impl Look {
    /// The subdivision steps asked for, or [`MAX_SUBDIVISION`].
    pub fn levels(&self) -> u32 {
        self.subdivision.unwrap_or(MAX_SUBDIVISION)
    }

    /// The scene with this mesh and texture, not yet smoothed (see [`HeadScene::subdivided`]).
    pub fn load(&self, data: &DataDirs) -> Result<HeadScene, SceneError> {
        HeadScene::load(data, self.mesh.as_deref(), self.texture.as_deref())
    }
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
    pub fn subdivided(mut self, levels: u32) -> Self {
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
    let err = |source: TextureProblem| SceneError::Texture {
        path: path.to_path_buf(),
        source,
    };
    let decode = |e: crate::imageio::DecodeError| err(e.into());
    let bytes = crate::fileio::read_bytes(path, crate::fileio::MAX_BINARY_BYTES)
        .map_err(|e| decode(e.into()))?;
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(|e| decode(e.into()))
    };
    // The texture is sampled on a head a few hundred pixels tall: a side over 8192 px
    // only costs memory and time (a 12000² PNG took 3 GB), so it is refused unread.
    let (width, height) = reader()?.into_dimensions().map_err(|e| decode(e.into()))?;
    if width > MAX_TEXTURE_SIDE || height > MAX_TEXTURE_SIDE {
        return Err(err(TextureProblem::TooLarge { width, height }));
    }
    let img = reader()?.decode().map_err(|e| decode(e.into()))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(decode(crate::imageio::DecodeError::Empty));
    }
    Ok(img.to_rgba8())
}
