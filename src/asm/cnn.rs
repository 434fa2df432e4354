//! The convolutional landmark network: a face crop placed by a similarity in, 68 points out.
//!
//! The crop is `S × S` grey pixels (`S` = [`LandmarkCnn::crop`]) over the square
//! `[−span, span]²` of the network's mean shape (100 units wide, centred), so crop pixel
//! `(u, v)` shows the image at `T((u − c)/k, (v − c)/k)` with `c = (S − 1)/2`,
//! `k = S / 2·span` and `T` the similarity that places the mean shape on the face. It is
//! sampled from the image pyramid at the level where one crop pixel is one to two level
//! pixels (bilinear), standardised to `(x − μ) / (σ + 4)` (σ with Bessel's correction,
//! as PyTorch's `std`), and run through 3 × 3 convolutions with zero padding, each
//! followed by ReLU (batch norm folded in by the trainer), and a head: one linear layer
//! whose 136 outputs are the points' offsets, in crop pixels, from the mean shape in the
//! crop (version 1), or a 1 × 1 convolution giving each point a score and an offset in
//! every cell of the last feature map (version 2, [`decode_cells`]), or two such sets of
//! cells, one for each of two annotation conventions, the face's points taken from one
//! or the other by how far it is turned (version 3, [`gate_weight`]).
//!
//! Each convolution is an im2col product: with `X` the `9·cᵢₙ × hw` matrix of each output
//! pixel's 3 × 3 input neighbourhoods, the output is `W·X + b` (`W` the `cₒᵤₜ × 9·cᵢₙ`
//! kernel matrix), then `max(0, ·)`; `X` is written straight into the panels the product
//! reads and `W` packed once at load ([`super::gemm`]). The trainer is `tools/train_cnn.py`.
//!
//! File: `b"FMCNN68\0"`, `u32` version, crop side, layer count, `f32` span, the mean
//! shape (`68 × 2 f32`), then per layer `u32` kind (0: 3 × 3 convolution, 1: linear,
//! 2: the cell head, version 2 or 3 and last only, `3·68` outputs, or `6·68` in version 3),
//! inputs, outputs, stride, its weights (`f32`, PyTorch's order) and biases; then the
//! `u64` FNV-1a checksum of everything before it, all little endian.

use std::path::{Path, PathBuf};

use super::descriptor::ImagePyramid;
use super::file::{asset_paths, sealed_body, ModelFileError, Reader};
use super::gemm::{multiply, multiply_vector, PackedWeights, Panels, NR};
use super::landmarks::{NOSE_TIP, N_POINTS, OUTER_EYE_CORNERS};
use super::procrustes::{align, Similarity};

const MAGIC: &[u8; 8] = b"FMCNN68\0";
/// The newest network file version this build reads (version 1 has no cell head,
/// version 2 one convention's cells).
pub const CNN_VERSION: u32 = 3;
/// Times a search from a box runs the network, each pass cropped by the last one's
/// points ([`LandmarkCnn::search`]).
pub const CNN_PASSES: usize = 2;
/// Times a tracked frame runs it, from the last frame's face.
pub const TRACK_CNN_PASSES: usize = 1;

/// What one layer computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerKind {
    /// 3 × 3 convolution, zero padding 1, then ReLU.
    Conv3x3 { stride: usize },
    /// Fully connected, no activation.
    Linear,
    /// The points head: a 1 × 1 convolution giving, per point and cell of the last
    /// feature map, a score and the point's offset from the cell's centre (in cells);
    /// decoded by [`decode_cells`]. With `6·68` outputs, two conventions' cells, blended
    /// by [`gate_weight`].
    PointCells,
}

/// One layer's weights: `outputs × inputs·taps` row-major, and one bias per output.
#[derive(Clone, PartialEq)]
pub struct Layer {
    pub kind: LayerKind,
    pub inputs: usize,
    pub outputs: usize,
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
    /// The weights in the order the product reads them (convolutions and the cell head).
    packed: Option<PackedWeights>,
}

/// The trained network and the crop it reads.
#[derive(Clone, PartialEq)]
pub struct LandmarkCnn {
    /// Crop side, pixels.
    pub crop: usize,
    /// Half the crop's side in mean-shape units.
    pub span: f64,
    /// The mean shape the crop is placed by (100 units wide, centred).
    pub mean: Vec<[f64; 2]>,
    pub layers: Vec<Layer>,
}

impl std::fmt::Debug for LandmarkCnn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "LandmarkCnn {{ crop: {}, layers: {}, parameters: {} }}",
            self.crop,
            self.layers.len(),
            self.parameters()
        )
    }
}

/// Where the committed network is looked for: `$FACEMIRROR_CNN`, `assets/cnn68.bin`, and
/// beside the executable.
pub fn default_cnn_paths() -> Vec<PathBuf> {
    asset_paths("FACEMIRROR_CNN", "assets/cnn68.bin")
}

/// Where the committed photo network is looked for: `$FACEMIRROR_PHOTO_CNN`,
/// `assets/cnn68_photo.bin`, and beside the executable.
pub fn default_photo_cnn_paths() -> Vec<PathBuf> {
    asset_paths("FACEMIRROR_PHOTO_CNN", "assets/cnn68_photo.bin")
}

impl LandmarkCnn {
    /// Weights and biases, all layers.
    pub fn parameters(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weights.len() + l.bias.len())
            .sum()
    }

    /// Whether the file at `path` starts as a network file does (an unreadable one is not).
    pub fn is_network_file(path: &Path) -> bool {
        use std::io::Read;
        let mut head = [0u8; 8];
        std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(&mut head))
            .is_ok_and(|_| &head == MAGIC)
    }

    /// Reads a network file.
    pub fn load(path: &Path) -> Result<LandmarkCnn, ModelFileError> {
        let bytes = std::fs::read(path).map_err(|source| ModelFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses network file bytes (`path` only names the file in errors). Every size is
    /// checked against the layers before it, so a network that loads runs without reading
    /// outside its buffers.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<LandmarkCnn, ModelFileError> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(ModelFileError::Foreign {
                path: path.to_path_buf(),
            });
        }
        if bytes.len() < MAGIC.len() + 8 {
            return Err(ModelFileError::Truncated {
                path: path.to_path_buf(),
                what: "the header",
            });
        }
        let mut r = Reader::new(sealed_body(bytes, path)?, path);
        r.take(MAGIC.len(), "the header")?;
        let version = r.u32("the header")?;
        if !(1..=CNN_VERSION).contains(&version) {
            return Err(r.invalid(format!(
                "network version {version}, this build reads version {CNN_VERSION}"
            )));
        }
        let crop = r.u32("the header")? as usize;
        let n_layers = r.u32("the header")? as usize;
        if !(8..=512).contains(&crop) || !(1..=64).contains(&n_layers) {
            return Err(r.invalid(format!("a {crop}-pixel crop and {n_layers} layers")));
        }
        let span = r.f32s(1, "the header")?[0] as f64;
        if span <= 0.0 {
            return Err(r.invalid(format!("crop span {span}")));
        }
        let mean = r
            .f32s(2 * N_POINTS, "the mean shape")?
            .chunks_exact(2)
            .map(|c| [c[0] as f64, c[1] as f64])
            .collect();
        let (mut channels, mut side, mut flat) = (1usize, crop, false);
        let mut layers = Vec::with_capacity(n_layers);
        for i in 0..n_layers {
            const W: &str = "a layer";
            let kind = r.u32(W)?;
            let inputs = r.u32(W)? as usize;
            let outputs = r.u32(W)? as usize;
            let stride = r.u32(W)? as usize;
            let (kind, taps) = match (kind, flat) {
                (0, false) if (1..=2).contains(&stride) => (LayerKind::Conv3x3 { stride }, 9),
                (1, _) => (LayerKind::Linear, 1),
                (2, false) if version >= 2 && i + 1 == n_layers => (LayerKind::PointCells, 1),
                _ => {
                    return Err(r.invalid(format!(
                        "layer {i}: kind {kind} with stride {stride}{}",
                        if flat { " after a linear layer" } else { "" }
                    )))
                }
            };
            let expected = match kind {
                LayerKind::Conv3x3 { .. } | LayerKind::PointCells => channels,
                LayerKind::Linear if flat => channels,
                LayerKind::Linear => channels * side * side,
            };
            let outputs_allowed = match kind {
                LayerKind::PointCells => {
                    outputs == 3 * N_POINTS || (version >= 3 && outputs == 6 * N_POINTS)
                }
                _ => outputs > 0 && outputs <= 4096,
            };
            if inputs != expected || !outputs_allowed {
                return Err(r.invalid(format!(
                    "layer {i} takes {inputs} inputs to {outputs} outputs, the layer before gives {expected}"
                )));
            }
            let weights = r.f32s(outputs * inputs * taps, W)?;
            let bias = r.f32s(outputs, W)?;
            match kind {
                LayerKind::Conv3x3 { stride } => side = (side - 1) / stride + 1,
                LayerKind::Linear => flat = true,
                LayerKind::PointCells => flat = true,
            }
            channels = match kind {
                LayerKind::PointCells => 2 * N_POINTS,
                _ => outputs,
            };
            let packed = (kind != LayerKind::Linear)
                .then(|| PackedWeights::new(&weights, &bias, outputs, inputs * taps));
            layers.push(Layer {
                kind,
                inputs,
                outputs,
                weights,
                bias,
                packed,
            });
        }
        if !flat || channels != 2 * N_POINTS {
            return Err(r.invalid(format!(
                "the network ends in {channels} values, not the 136 coordinates of 68 points"
            )));
        }
        if !r.at_end() {
            return Err(r.invalid("bytes after the last layer".into()));
        }
        Ok(LandmarkCnn {
            crop,
            span,
            mean,
            layers,
        })
    }

    /// Crop pixels per mean-shape unit.
    fn k(&self) -> f64 {
        self.crop as f64 / (2.0 * self.span)
    }

    /// The similarity that places the network's mean shape on `shape` (a start from a box,
    /// a previous frame's points): what [`Self::locate`] crops by.
    pub fn placing(&self, shape: &[[f64; 2]]) -> Similarity {
        align(&self.mean, shape)
    }

    /// The crop for similarity `t` (mean-shape units → image pixels), standardised.
    pub fn crop_at(&self, pyr: &ImagePyramid, t: &Similarity) -> Vec<f32> {
        let (s, k) = (self.crop, self.k());
        let step = t.scale() / k;
        let level = (step.log2().floor().max(0.0) as usize).min(pyr.levels.len() - 1);
        let img = &pyr.levels[level];
        let f = 1.0 / (1u64 << level) as f64;
        let c = (s as f64 - 1.0) / 2.0;
        // Level coordinates are affine in (u, v): origin plus u·du plus v·dv.
        let at = |u: f64, v: f64| {
            let p = t.apply([(u - c) / k, (v - c) / k]);
            [(p[0] + 0.5) * f - 0.5, (p[1] + 0.5) * f - 0.5]
        };
        let o = at(0.0, 0.0);
        let (du, dv) = (at(1.0, 0.0), at(0.0, 1.0));
        let (du, dv) = ([du[0] - o[0], du[1] - o[1]], [dv[0] - o[0], dv[1] - o[1]]);
        let mut out = Vec::with_capacity(s * s);
        for v in 0..s {
            let row = [o[0] + v as f64 * dv[0], o[1] + v as f64 * dv[1]];
            out.extend(
                (0..s).map(|u| img.sample(row[0] + u as f64 * du[0], row[1] + u as f64 * du[1])),
            );
        }
        standardise(&mut out);
        out
    }

    /// The 68 points, image pixels, that the network reads in the crop placed by `t`;
    /// `None` where it is sure of no cell for some point (a cell head that sees no face
    /// there: a crop off the face, a cut in a video).
    pub fn locate(&self, pyr: &ImagePyramid, t: &Similarity) -> Option<Vec<[f64; 2]>> {
        let out = self.forward(self.crop_at(pyr, t));
        if !out.iter().all(|v| v.is_finite()) {
            return None;
        }
        // An offset of d crop pixels is d/k mean-shape units.
        let k = self.k();
        Some(
            self.mean
                .iter()
                .zip(out.chunks_exact(2))
                .map(|(m, d)| t.apply([m[0] + d[0] as f64 / k, m[1] + d[1] as f64 / k]))
                .collect(),
        )
    }

    /// The points from a start shape in `passes` passes, the first cropped by the
    /// start's similarity, each later one by the points the pass before found (a crop
    /// centred, scaled and turned by the face itself); `None` where a pass saw no face
    /// ([`Self::locate`]).
    pub fn search(
        &self,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        passes: usize,
    ) -> Option<Vec<[f64; 2]>> {
        let mut shape = start.to_vec();
        for _ in 0..passes.max(1) {
            shape = self.locate(pyr, &self.placing(&shape))?;
        }
        Some(shape)
    }

    /// Runs the layers on a standardised crop: each point's offset from the mean shape,
    /// crop pixels (NaN for a point whose cells are none of them sure: [`decode_cells`]).
    pub fn forward(&self, crop: Vec<f32>) -> Vec<f32> {
        let mut x = crop;
        let mut side = self.crop;
        let mut cols = Panels::new();
        let mut y = Vec::new();
        for layer in &self.layers {
            match (layer.kind, &layer.packed) {
                (LayerKind::Conv3x3 { stride }, Some(w)) => {
                    let out_side = (side - 1) / stride + 1;
                    im2col(&x, layer.inputs, side, stride, out_side, &mut cols);
                    multiply(w, &cols, true, &mut y);
                    std::mem::swap(&mut x, &mut y);
                    side = out_side;
                }
                (LayerKind::PointCells, Some(w)) => {
                    multiply(
                        w,
                        &Panels::from_rows(&x, layer.inputs, side * side),
                        false,
                        &mut y,
                    );
                    let cell = self.crop as f64 / side as f64;
                    let (k, c) = (self.k(), (self.crop as f64 - 1.0) / 2.0);
                    let per = 3 * N_POINTS * side * side;
                    let first = decode_cells(&y[..per], side, cell);
                    let points = if y.len() == 2 * per {
                        gated(first, decode_cells(&y[per..], side, cell))
                    } else {
                        first
                    };
                    x = points
                        .iter()
                        .zip(&self.mean)
                        .flat_map(|(p, m)| match p {
                            Some(p) => [p[0] - (m[0] * k + c), p[1] - (m[1] * k + c)],
                            None => [f64::NAN; 2],
                        })
                        .map(|v| v as f32)
                        .collect();
                }
                (LayerKind::Linear, _) => x = multiply_vector(&layer.weights, &layer.bias, &x),
                (_, None) => unreachable!("every convolution is packed when the file loads"),
            }
        }
        x
    }
}

/// The points, crop pixels, from the points head's `3·68 × g²` output (`g` cells a side,
/// `cell` crop pixels each; rows: the 68 scores, the 68 x offsets, the 68 y offsets).
///
/// Each cell `j` with centre `cⱼ` says the point is at `cⱼ + cell·oⱼ`; the point is the
/// mean of what the cells within two of the best-scoring one say, weighted by
/// `max(σ(sⱼ) − CELL_FLOOR, 0)`, and `None` where no cell clears the floor (the network
/// does not see that point: on faces the best cell scores about 0.9, off them below 0.2).
/// The cells trained to say where the point is are its nearest and their neighbours,
/// scored about 0.45 a cell away and 0.17 at 1.5, so the weights reach zero before the
/// window's edge and the point moves continuously when the best cell changes; with the
/// plain score over the best cell's 3 × 3, a still face's points jumped as it changed.
pub fn decode_cells(cells: &[f32], g: usize, cell: f64) -> Vec<Option<[f64; 2]>> {
    let n = g * g;
    let centre = |i: usize| (i as f64 + 0.5) * cell - 0.5;
    (0..N_POINTS)
        .map(|p| {
            let score = &cells[p * n..][..n];
            let (dx, dy) = (
                &cells[(N_POINTS + p) * n..][..n],
                &cells[(2 * N_POINTS + p) * n..][..n],
            );
            let best = (0..n).fold(0, |b, j| if score[j] > score[b] { j } else { b });
            let (by, bx) = (best / g, best % g);
            let (mut acc, mut total) = ([0.0f64; 2], 0.0f64);
            for y in by.saturating_sub(2)..(by + 3).min(g) {
                for x in bx.saturating_sub(2)..(bx + 3).min(g) {
                    let j = y * g + x;
                    let w = (1.0 / (1.0 + (-(score[j] as f64)).exp()) - CELL_FLOOR).max(0.0);
                    acc[0] += w * (centre(x) + dx[j] as f64 * cell);
                    acc[1] += w * (centre(y) + dy[j] as f64 * cell);
                    total += w;
                }
            }
            (total > 0.0).then(|| [acc[0] / total, acc[1] / total])
        })
        .collect()
}

/// Where a two-convention head hands over: the second convention's share is 0 until the
/// turn of the nose tip from the outer eye corners' midpoint, along the corners' line
/// over their distance, passes [`GATE_FROM`] (about 32° of yaw on AFLW2000-3D's faces,
/// more than nearly all of 300-W's show), 1 from [`GATE_TO`] (about 45°), and smoothstep
/// between, so a head turning in a video changes convention without a jump. The turn is
/// read from the second convention's points (3-D ones, whose nose and eye corners keep
/// their places on a turned face).
///
/// The first convention is 300-W's, trained on faces68 alone: the jaw on the face's
/// outline. The second is AFLW2000-3D's: the jaw where the 3-D jaw line projects, the
/// hidden side's points where they would be. The trainer's `GATE_FROM`/`GATE_TO`.
pub fn gate_weight(second: &[Option<[f64; 2]>]) -> f64 {
    let (l, r) = OUTER_EYE_CORNERS;
    let (Some(l), Some(r), Some(nose)) = (second[l], second[r], second[NOSE_TIP]) else {
        return 0.0;
    };
    let e = [r[0] - l[0], r[1] - l[1]];
    let d2 = e[0] * e[0] + e[1] * e[1];
    if d2 <= 0.0 {
        return 0.0;
    }
    let mid = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0];
    let turn = ((nose[0] - mid[0]) * e[0] + (nose[1] - mid[1]) * e[1]).abs() / d2;
    let x = ((turn - GATE_FROM) / (GATE_TO - GATE_FROM)).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The nose's turn at which a two-convention head starts handing over ([`gate_weight`]).
pub const GATE_FROM: f64 = 0.3;
/// The nose's turn from which it gives the second convention's points alone.
pub const GATE_TO: f64 = 0.5;

/// Each point blended by [`gate_weight`]; a point is seen where every convention with a
/// share in it sees it.
fn gated(first: Vec<Option<[f64; 2]>>, second: Vec<Option<[f64; 2]>>) -> Vec<Option<[f64; 2]>> {
    let w = gate_weight(&second);
    first
        .into_iter()
        .zip(second)
        .map(|(a, b)| match (a, b) {
            (Some(a), Some(b)) => Some([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]),
            (Some(a), None) if w == 0.0 => Some(a),
            (None, Some(b)) if w == 1.0 => Some(b),
            _ => None,
        })
        .collect()
}

/// What a cell's score must pass to have a say in its point ([`decode_cells`]; the
/// trainer's `FLOOR`).
pub const CELL_FLOOR: f64 = 0.2;

/// `(x − mean) / (std + 4)`, std with Bessel's correction: the trainer's normalisation,
/// which leaves a flat crop's noise small instead of blowing it up.
fn standardise(x: &mut [f32]) {
    let n = x.len() as f64;
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let scale = 1.0 / (var.sqrt() + 4.0);
    x.iter_mut()
        .for_each(|v| *v = ((*v as f64 - mean) * scale) as f32);
}

/// Writes the `9·channels × out_side²` matrix whose column `j` holds the 3 × 3
/// neighbourhood (zero outside the image) that output pixel `j` reads, row
/// `c·9 + ky·3 + kx` for input channel `c` and tap `(kx, ky)`, into `cols` (every value
/// of every panel written, so panels kept from the last layer need no clearing).
///
/// The input is first copied into planes with a zero border, `side + 2` wide, so that
/// output pixel `(ox, oy)` reads tap `(kx, ky)` at padded `(ox·stride + kx,
/// oy·stride + ky)` with no test. A panel's pixels within one output row then read
/// consecutive values (stride 1) or every second one (stride 2); a panel across rows
/// reads each pixel's own.
fn im2col(x: &[f32], channels: usize, side: usize, stride: usize, out: usize, cols: &mut Panels) {
    let w = side + 2;
    let mut padded = vec![0f32; channels * w * w];
    for (dst, src) in padded
        .chunks_exact_mut(w * w)
        .zip(x.chunks_exact(side * side))
    {
        for (d, s) in dst[w + 1..].chunks_mut(w).zip(src.chunks_exact(side)) {
            d[..side].copy_from_slice(s);
        }
    }
    let n = out * out;
    cols.reset(channels * 9, n);
    for q in 0..n.div_ceil(NR) {
        let mut offs = [0usize; NR];
        for (l, o) in offs.iter_mut().enumerate() {
            // Lanes past the last pixel read the last pixel's (never read back).
            let j = (q * NR + l).min(n - 1);
            *o = (j / out) * stride * w + (j % out) * stride;
        }
        let in_row = offs[NR - 1] == offs[0] + stride * (NR - 1);
        let panel = cols.panel_mut(q);
        for (plane, rows) in padded
            .chunks_exact(w * w)
            .zip(panel.chunks_exact_mut(9 * NR))
        {
            for (t, dst) in rows.chunks_exact_mut(NR).enumerate() {
                let at = offs[0] + (t / 3) * w + t % 3;
                match (in_row, stride) {
                    (true, 1) => dst.copy_from_slice(&plane[at..at + NR]),
                    (true, _) => {
                        let src = &plane[at..=at + 2 * (NR - 1)];
                        for (l, d) in dst.iter_mut().enumerate() {
                            *d = src[2 * l];
                        }
                    }
                    _ => {
                        for (d, &o) in dst.iter_mut().zip(&offs) {
                            *d = plane[o + at - offs[0]];
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cells that all say where the point is give that point, wherever the best cell is,
    /// and the scores only choose among what the cells say.
    #[test]
    fn cells_that_agree_give_their_point_and_the_best_cell_chooses() {
        let (g, cell) = (7usize, 16.0f64);
        let n = g * g;
        let centre = |i: usize| (i as f64 + 0.5) * cell - 0.5;
        let mut cells = vec![0f32; 3 * N_POINTS * n];
        let truth: Vec<[f64; 2]> = (0..N_POINTS)
            .map(|p| [3.0 + 1.5 * p as f64, 100.0 - 1.3 * p as f64])
            .collect();
        for (p, t) in truth.iter().enumerate() {
            for j in 0..n {
                let (y, x) = (j / g, j % g);
                let d2 = ((centre(x) - t[0]).powi(2) + (centre(y) - t[1]).powi(2)) / (cell * cell);
                cells[p * n + j] = (4.0 - 3.0 * d2) as f32;
                cells[(N_POINTS + p) * n + j] = ((t[0] - centre(x)) / cell) as f32;
                cells[(2 * N_POINTS + p) * n + j] = ((t[1] - centre(y)) / cell) as f32;
            }
        }
        for (got, want) in decode_cells(&cells, g, cell).iter().zip(&truth) {
            let got = got.expect("every point has sure cells");
            assert!(
                (got[0] - want[0]).abs() < 1e-3 && (got[1] - want[1]).abs() < 1e-3,
                "{got:?} {want:?}"
            );
        }
        // Point 0's far corner cell says (90, 90) and now scores best: the point is
        // what it and its neighbours say, weighted by their scores.
        let far = n - 1;
        cells[far] = 50.0;
        cells[N_POINTS * n + far] = ((90.0 - centre(g - 1)) / cell) as f32;
        cells[2 * N_POINTS * n + far] = ((90.0 - centre(g - 1)) / cell) as f32;
        let p0 = decode_cells(&cells, g, cell)[0].unwrap();
        assert!(p0[0] > 60.0 && p0[1] > 60.0, "the best cell leads: {p0:?}");
        // Point 1 with no cell sure of it (every score below the floor) is not seen; the
        // others still are.
        cells[n..2 * n].iter_mut().for_each(|s| *s = -2.0);
        let seen = decode_cells(&cells, g, cell);
        assert!(seen[1].is_none() && seen[2].is_some(), "{:?}", &seen[..3]);
    }

    /// Points with the nose tip `turn` eye-corner distances along the corners' line from
    /// their midpoint, the whole face rolled by `roll` radians.
    fn turned_face(turn: f64, roll: f64) -> Vec<Option<[f64; 2]>> {
        let (c, s) = (roll.cos(), roll.sin());
        let mut pts = vec![[0.0, 30.0]; N_POINTS];
        let (l, r) = OUTER_EYE_CORNERS;
        pts[l] = [-40.0, 0.0];
        pts[r] = [40.0, 0.0];
        pts[NOSE_TIP] = [80.0 * turn, 35.0];
        pts.iter()
            .map(|p| Some([c * p[0] - s * p[1] + 50.0, s * p[0] + c * p[1] + 60.0]))
            .collect()
    }

    /// The second convention's share is 0 on a face looking ahead, 1 on one turned past
    /// the gate, halfway at its middle, the same either way and at any roll, and it rises
    /// without a jump as the head turns.
    #[test]
    fn the_gate_hands_over_with_the_turn_and_only_with_it() {
        assert_eq!(gate_weight(&turned_face(0.0, 0.0)), 0.0);
        assert_eq!(gate_weight(&turned_face(GATE_FROM - 0.01, 0.3)), 0.0);
        assert_eq!(gate_weight(&turned_face(GATE_TO + 0.01, -0.4)), 1.0);
        let mid = (GATE_FROM + GATE_TO) / 2.0;
        for roll in [-0.6, 0.0, 0.5] {
            for turn in [mid, -mid] {
                let w = gate_weight(&turned_face(turn, roll));
                assert!((w - 0.5).abs() < 1e-9, "turn {turn} roll {roll}: {w}");
            }
        }
        let sweep: Vec<f64> = (0..=700)
            .map(|i| gate_weight(&turned_face(i as f64 * 0.001, 0.2)))
            .collect();
        assert!(sweep.windows(2).all(|w| w[1] >= w[0] && w[1] - w[0] < 0.01));
        // Without the nose or an eye corner there is no turn to read: the first convention.
        let mut blind = turned_face(0.6, 0.0);
        blind[NOSE_TIP] = None;
        assert_eq!(gate_weight(&blind), 0.0);
    }

    /// Blended points lie between the conventions' by the gate's share, and a point is
    /// seen only where every convention with a share in it sees it.
    #[test]
    fn gated_points_blend_by_the_share_and_need_each_sharing_convention() {
        let ahead = turned_face(0.0, 0.0);
        let mut first: Vec<_> = ahead
            .iter()
            .map(|p| p.map(|p| [p[0] + 4.0, p[1]]))
            .collect();
        first[5] = None;
        // Looking ahead: the first convention's points, and its unseen point unseen.
        let mut second = ahead.clone();
        second[7] = None;
        let g = gated(first.clone(), second);
        assert_eq!(g[0], first[0]);
        assert!(g[5].is_none() && g[7].is_some());
        // Halfway through the turn: the mean, and a point either convention misses is
        // not seen.
        let mid = turned_face((GATE_FROM + GATE_TO) / 2.0, 0.0);
        let mut second = mid.clone();
        second[7] = None;
        let g = gated(first.clone(), second);
        let (a, b) = (first[0].unwrap(), mid[0].unwrap());
        let want = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let got = g[0].unwrap();
        assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
        assert!(g[5].is_none() && g[7].is_none());
        // Turned past the gate: the second convention's, whatever the first missed.
        let past = turned_face(GATE_TO + 0.1, 0.0);
        let g = gated(first, past.clone());
        assert_eq!(g, past);
    }

    /// A point moving steadily across cell boundaries, scored as the head was trained to
    /// score it (a Gaussian of each cell's distance, σ 0.8 cells) by cells that each say
    /// it a little wrongly (up to ±2 px, as a trained head's cells disagree), moves
    /// without a jump when the best cell changes.
    #[test]
    fn a_point_crossing_cells_moves_without_jumps() {
        let (g, cell) = (7usize, 16.0f64);
        let n = g * g;
        let centre = |i: usize| (i as f64 + 0.5) * cell - 0.5;
        let bias = |j: usize| 2.0 * ((j * 7919 % 13) as f64 / 6.0 - 1.0);
        let decode_at = |t: [f64; 2]| {
            let mut cells = vec![0f32; 3 * N_POINTS * n];
            for j in 0..n {
                let (y, x) = (j / g, j % g);
                let d2 = ((centre(x) - t[0]).powi(2) + (centre(y) - t[1]).powi(2)) / (cell * cell);
                let target = (-d2 / (2.0 * 0.64)).exp().clamp(1e-4, 1.0 - 1e-4);
                cells[j] = (target / (1.0 - target)).ln() as f32;
                cells[N_POINTS * n + j] = ((t[0] + bias(j) - centre(x)) / cell) as f32;
                cells[2 * N_POINTS * n + j] = ((t[1] - bias(j + 3) - centre(y)) / cell) as f32;
            }
            decode_cells(&cells, g, cell)[0].unwrap()
        };
        let path: Vec<[f64; 2]> = (0..=400)
            .map(|i| decode_at([30.0 + 0.1 * i as f64, 52.0 + 0.02 * i as f64]))
            .collect();
        let steps: Vec<f64> = path
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .collect();
        let largest = steps.iter().cloned().fold(0.0, f64::max);
        // The point itself moves 0.102 px a step; the cells' errors fade in and out.
        assert!(
            largest < 0.2,
            "a jump of {largest:.3} px on a 0.102 px step"
        );
        let end = path[400];
        assert!(
            (end[0] - 70.0).abs() < 2.0 && (end[1] - 60.0).abs() < 2.0,
            "{end:?}"
        );
    }
}
