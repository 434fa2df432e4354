//! glTF 2.0 export of the head (binary `.glb`, or `.gltf` with a `.bin` beside it): the
//! SUs applied to the base, the AUs as named morph targets, the texture embedded as PNG,
//! and optionally an animation of a tracked performance.
//!
//! **Frame.** glTF's axes are CANDIDE's (right-handed, +y up, the face looking along +z),
//! so positions go out as they are; the node scales them by [`METRES_PER_UNIT`] so the
//! head is head-sized in metres.
//!
//! **Morph targets.** The deformation is linear in the units, so target `i` holds AU
//! `i`'s displacement of every vertex and `base + Σ wᵢ·targetᵢ` is exactly the CPU
//! deformation (`DeformBasis::shape`). Its normals are the change of the vertex normals
//! at weight 1, which glTF blends linearly (an approximation, as in every morph).
//! The names are in `mesh.extras.targetNames`, which Blender and three.js read.
//!
//! **Materials.** The renderer blends the texture into flat skin, hair, mouth and teeth
//! colours per vertex; glTF has no such blend, so the head is two primitives: the
//! textured mask, and the rest with those colours as `COLOR_0` (metallic-roughness PBR).
//! Both also carry the renderer's per-vertex surface weights as the application-specific
//! attribute `_SURFACE`, which other tools ignore.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use gltf_json as json;
use image::RgbaImage;
use json::validation::{Checked::Valid, USize64};

use super::{rotation_matrix, vertex_normals, CandideModel, HeadMesh, Params};

/// Metres per CANDIDE unit (the node's scale).
pub const METRES_PER_UNIT: f32 = 0.1;

/// Linear colours of the untextured surfaces, as the shader has them.
const MOUTH: Vec3 = Vec3::new(0.09, 0.015, 0.02);
const TEETH: Vec3 = Vec3::new(0.42, 0.39, 0.32);

/// Why a glTF could not be written.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode the texture as PNG: {0}")]
    Texture(#[source] image::ImageError),
    #[error("cannot serialise the glTF document: {0}")]
    Json(#[source] serde_json::Error),
    #[error("{path}: the output must end in .glb or .gltf")]
    Extension { path: PathBuf },
}

/// A performance: per keyframe, its time, AU weights and head rotation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Performance {
    pub times: Vec<f32>,
    /// `weights[k]`: the AU weights of keyframe `k`, in `.wfm` order.
    pub weights: Vec<Vec<f32>>,
    pub rotations: Vec<Quat>,
}

impl Performance {
    /// Adds a keyframe; `params` of a lost frame should be the last tracked ones (the
    /// caller holds them), so the head holds its pose.
    pub fn push(&mut self, time: f64, params: &Params) {
        self.times.push(time as f32);
        self.weights.push(params.au.clone());
        self.rotations.push(head_rotation(params));
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
}

/// The head's rotation as a glTF node rotation (the same axes, see the module docs).
pub fn head_rotation(params: &Params) -> Quat {
    Quat::from_mat3(&rotation_matrix(params.pose.rotation)).normalize()
}

/// What goes into the file.
pub struct GltfHead<'a> {
    pub model: &'a CandideModel,
    pub head: &'a HeadMesh,
    /// SUs applied to the base; AUs are the morph targets' default weights.
    pub params: &'a Params,
    pub texture: &'a RgbaImage,
    /// Linear RGB of the skin and the hair for the untextured parts.
    pub skin: Vec3,
    pub hair: Vec3,
    pub animation: Option<&'a Performance>,
}

/// The binary buffer and the document being built.
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

impl Builder {
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(serde_json::json!(lo)), Some(serde_json::json!(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A float vector accessor (`VEC2`/`VEC3`/`VEC4` by `N`), with min/max where glTF
    /// requires them (positions, animation inputs).
    fn floats<const N: usize>(
        &mut self,
        data: &[[f32; N]],
        bounds: bool,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        let type_ = match N {
            1 => json::accessor::Type::Scalar,
            2 => json::accessor::Type::Vec2,
            3 => json::accessor::Type::Vec3,
            _ => json::accessor::Type::Vec4,
        };
        let bounds = bounds.then(|| {
            let mut lo = vec![f32::INFINITY; N];
            let mut hi = vec![f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            (lo, hi)
        });
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|f| f.to_le_bytes())
            .collect();
        self.accessor(
            &bytes,
            data.len(),
            json::accessor::ComponentType::F32,
            type_,
            bounds,
            target,
        )
    }
}

/// One primitive's vertices: the head's vertices its triangles use, renumbered.
struct Subset {
    vertices: Vec<u32>,
    indices: Vec<u32>,
}

fn subset(triangles: &[[u32; 3]], n: usize) -> Subset {
    let mut new_index = vec![u32::MAX; n];
    let mut vertices = Vec::new();
    let mut indices = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for &v in t {
            if new_index[v as usize] == u32::MAX {
                new_index[v as usize] = vertices.len() as u32;
                vertices.push(v);
            }
            indices.push(new_index[v as usize]);
        }
    }
    Subset { vertices, indices }
}

/// The document and its binary buffer.
fn build(h: &GltfHead) -> Result<(json::Root, Vec<u8>), GltfError> {
    use json::buffer::Target::{ArrayBuffer, ElementArrayBuffer};
    let (head, model) = (h.head, h.model);
    let basis = &head.basis;
    let n = basis.n_vertices();
    let n_au = model.aus.len();
    // The base: neutral plus the SUs; every AU at 0.
    let mut base_params = h.params.clone();
    base_params.au.iter_mut().for_each(|a| *a = 0.0);
    let base = basis.shape(&base_params);
    let base_normals = vertex_normals(&base, &head.fans);
    let targets: Vec<(Vec<Vec3>, Vec<Vec3>)> = (0..n_au)
        .map(|u| {
            let d: Vec<Vec3> = (0..n).map(|v| basis.deltas[u * n + v]).collect();
            let moved: Vec<Vec3> = base.iter().zip(&d).map(|(p, d)| *p + *d).collect();
            let normals = vertex_normals(&moved, &head.fans);
            let dn = normals
                .iter()
                .zip(&base_normals)
                .map(|(a, b)| *a - *b)
                .collect();
            (d, dn)
        })
        .collect();

    let mut b = Builder {
        root: json::Root {
            asset: json::Asset {
                generator: Some(format!("facemirror {}", env!("CARGO_PKG_VERSION"))),
                version: "2.0".into(),
                ..Default::default()
            },
            ..Default::default()
        },
        bin: Vec::new(),
    };
    let mut png = Vec::new();
    h.texture
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(GltfError::Texture)?;
    let png_view = b.view(&png, None);
    let image = b.root.push(json::Image {
        buffer_view: Some(png_view),
        mime_type: Some(json::image::MimeType("image/png".into())),
        name: Some("face".into()),
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    let sampler = b.root.push(json::texture::Sampler {
        mag_filter: Some(Valid(json::texture::MagFilter::Linear)),
        min_filter: Some(Valid(json::texture::MinFilter::LinearMipmapLinear)),
        wrap_s: Valid(json::texture::WrappingMode::ClampToEdge),
        wrap_t: Valid(json::texture::WrappingMode::ClampToEdge),
        ..Default::default()
    });
    let texture = b.root.push(json::Texture {
        name: Some("face".into()),
        sampler: Some(sampler),
        source: image,
        extensions: None,
        extras: Default::default(),
    });
    let material =
        |name: &str, texture: Option<json::Index<json::Texture>>, roughness: f32| json::Material {
            name: Some(name.into()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_texture: texture.map(|index| json::texture::Info {
                    index,
                    tex_coord: 0,
                    extensions: None,
                    extras: Default::default(),
                }),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(roughness),
                ..Default::default()
            },
            ..Default::default()
        };
    let face_material = b.root.push(material("face", Some(texture), 0.6));
    let flat_material = b.root.push(material("skin and hair", None, 0.8));

    // Triangles whose corners all take the texture form the face; the rest are flat.
    let (face, flat): (Vec<[u32; 3]>, Vec<[u32; 3]>) = head
        .triangles
        .iter()
        .partition(|t| t.iter().all(|&v| head.surface[v as usize][0] < 0.5));
    let hair = head.hair();
    let mut primitives = Vec::new();
    for (tris, material, coloured) in [(face, face_material, false), (flat, flat_material, true)] {
        if tris.is_empty() {
            continue;
        }
        let s = subset(&tris, n);
        let pick = |data: &[Vec3]| -> Vec<[f32; 3]> {
            s.vertices
                .iter()
                .map(|&v| data[v as usize].to_array())
                .collect()
        };
        let mut attributes = std::collections::BTreeMap::new();
        let position = b.floats(&pick(&base), true, Some(ArrayBuffer));
        let normal = b.floats(&pick(&base_normals), false, Some(ArrayBuffer));
        attributes.insert(Valid(json::mesh::Semantic::Positions), position);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normal);
        // Both carry the texture coordinates and facemirror's own surface weights
        // (`_SURFACE`: material, hair, mouth, teeth; the hair as the hairline covers each
        // vertex), so a reader can rebuild the head as the renderer draws it.
        let uv: Vec<[f32; 2]> = s
            .vertices
            .iter()
            .map(|&v| head.uvs[v as usize].to_array())
            .collect();
        let uv = b.floats(&uv, false, Some(ArrayBuffer));
        attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), uv);
        let surface: Vec<[f32; 4]> = s
            .vertices
            .iter()
            .map(|&v| {
                let [material, _, mouth, teeth] = head.surface[v as usize];
                [material, hair[v as usize], mouth, teeth]
            })
            .collect();
        let surface = b.floats(&surface, false, Some(ArrayBuffer));
        attributes.insert(
            Valid(json::mesh::Semantic::Extras("SURFACE".into())),
            surface,
        );
        if coloured {
            let colours: Vec<[f32; 3]> = s
                .vertices
                .iter()
                .map(|&v| {
                    let [_, _, mouth, teeth] = head.surface[v as usize];
                    let c = h
                        .skin
                        .lerp(h.hair, hair[v as usize])
                        .lerp(MOUTH, mouth)
                        .lerp(TEETH, teeth);
                    c.clamp(Vec3::ZERO, Vec3::ONE).to_array()
                })
                .collect();
            let colour = b.floats(&colours, false, Some(ArrayBuffer));
            attributes.insert(Valid(json::mesh::Semantic::Colors(0)), colour);
        }
        let morphs = targets
            .iter()
            .map(|(d, dn)| json::mesh::MorphTarget {
                positions: Some(b.floats(&pick(d), true, Some(ArrayBuffer))),
                normals: Some(b.floats(&pick(dn), false, Some(ArrayBuffer))),
                tangents: None,
            })
            .collect();
        let bytes: Vec<u8> = s.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let indices = b.accessor(
            &bytes,
            s.indices.len(),
            json::accessor::ComponentType::U32,
            json::accessor::Type::Scalar,
            None,
            Some(ElementArrayBuffer),
        );
        primitives.push(json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: Some(morphs),
        });
    }
    let names: Vec<&str> = model.aus.iter().map(|u| u.name.as_str()).collect();
    let extras = serde_json::value::to_raw_value(&serde_json::json!({ "targetNames": names }))
        .map_err(GltfError::Json)?;
    let mesh = b.root.push(json::Mesh {
        extensions: None,
        extras: Some(extras),
        name: Some("CANDIDE-3 head".into()),
        primitives,
        weights: Some(
            h.params
                .au
                .iter()
                .take(n_au)
                .map(|w| w.clamp(-1.0, 1.0))
                .collect(),
        ),
    });
    let rotation = h
        .animation
        .and_then(|a| a.rotations.first().copied())
        .unwrap_or_else(|| head_rotation(h.params));
    let node = b.root.push(json::Node {
        mesh: Some(mesh),
        name: Some("head".into()),
        rotation: Some(json::scene::UnitQuaternion(rotation.to_array())),
        scale: Some([METRES_PER_UNIT; 3]),
        ..Default::default()
    });
    let scene = b.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("facemirror".into()),
        nodes: vec![node],
    });
    b.root.scene = Some(scene);
    if let Some(a) = h.animation.filter(|a| !a.is_empty()) {
        animate(&mut b, a, node, n_au);
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let length = b.bin.len();
    b.root.push(json::Buffer {
        byte_length: USize64::from(length),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    Ok((b.root, b.bin))
}

/// One animation: the morph weights and the node's rotation, sampled linearly at the
/// keyframes' times.
fn animate(b: &mut Builder, a: &Performance, node: json::Index<json::Node>, n_au: usize) {
    let times: Vec<[f32; 1]> = a.times.iter().map(|&t| [t]).collect();
    let input = b.floats(&times, true, None);
    let weights: Vec<[f32; 1]> = a
        .weights
        .iter()
        .flat_map(|w| (0..n_au).map(move |i| [w.get(i).copied().unwrap_or(0.0).clamp(-1.0, 1.0)]))
        .collect();
    let weights = b.floats(&weights, false, None);
    let rotations: Vec<[f32; 4]> = a.rotations.iter().map(|q| q.to_array()).collect();
    let rotations = b.floats(&rotations, false, None);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (output, path) in [
        (weights, json::animation::Property::MorphTargetWeights),
        (rotations, json::animation::Property::Rotation),
    ] {
        let sampler = json::Index::push(
            &mut samplers,
            json::animation::Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Valid(json::animation::Interpolation::Linear),
                output,
            },
        );
        channels.push(json::animation::Channel {
            sampler,
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node,
                path: Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    }
    b.root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some("performance".into()),
        samplers,
    });
}

/// A file name as a relative URI: every byte but RFC 3986's unreserved ones
/// percent-encoded (`my head.bin` → `my%20head.bin`).
fn uri_component(name: &str) -> String {
    name.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// Writes `path`: a `.glb`, or a `.gltf` with its buffer in a `.bin` beside it. Both are
/// written to temporary names and renamed into place; a device or FIFO is written a
/// `.glb` in place.
pub fn write_gltf(path: &Path, head: &GltfHead) -> Result<(), GltfError> {
    let (mut root, bin) = build(head)?;
    let write = |p: &Path, bytes: &[u8]| {
        crate::fileio::write_atomic(p, bytes).map_err(|source| GltfError::Write {
            path: p.to_path_buf(),
            source,
        })
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let ext = match ext {
        _ if crate::fileio::is_special(path) => Some("glb".to_string()),
        e => e,
    };
    match ext.as_deref() {
        Some("glb") => {
            let mut text = json::serialize::to_vec(&root).map_err(GltfError::Json)?;
            while !text.len().is_multiple_of(4) {
                text.push(b' ');
            }
            let total = 12 + 8 + text.len() + 8 + bin.len();
            let mut out = Vec::with_capacity(total);
            out.extend_from_slice(b"glTF");
            out.extend_from_slice(&2u32.to_le_bytes());
            out.extend_from_slice(&(total as u32).to_le_bytes());
            out.extend_from_slice(&(text.len() as u32).to_le_bytes());
            out.extend_from_slice(b"JSON");
            out.extend_from_slice(&text);
            out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&bin);
            write(path, &out)
        }
        Some("gltf") => {
            let bin_path = path.with_extension("bin");
            let name = bin_path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if let Some(buffer) = root.buffers.first_mut() {
                buffer.uri = Some(uri_component(&name));
            }
            let text = json::serialize::to_string_pretty(&root).map_err(GltfError::Json)?;
            write(&bin_path, &bin)?;
            write(path, text.as_bytes())
        }
        _ => Err(GltfError::Extension {
            path: path.to_path_buf(),
        }),
    }
}
