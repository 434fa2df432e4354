#!/usr/bin/env python3
"""Trains facemirror's convolutional landmark model (`assets/cnn68.bin`) on 2 CPU cores.

Install once (not needed to build or run facemirror):

    pip install torch numpy pillow tqdm

Run from the repository root (the committed network: 71 minutes on one thread):

    python3 tools/train_cnn.py --threads 1 --out assets/cnn68.bin

The photos' network, every layer 1.5 times as wide (53 minutes on two threads):

    python3 tools/train_cnn.py --width 1.5 --threads 2 --out assets/cnn68_photo.bin --reference tests/data/cnn_photo_reference.json

The network sees a 112 x 112 grey crop of the face, placed by a similarity from the
mean shape (the face's position, size and roll, as a detector box or the last frame's
points give it) and standardised to zero mean and unit variance. By default its head
gives each point a score and an (x, y) offset in every cell of the 7 x 7 feature map
(`--head heatmap`, network file version 2), and the point is what the cells around the
best one say (`heat_decode`); `--head regress` regresses the 68 points' offsets from the
mean shape with one linear layer (version 1: `assets/cnn68_linear.bin`, made with
`--head regress --extra 0 --epochs 85 --reference tests/data/cnn_linear_reference.json`).
Crops are sampled exactly as facemirror
samples them at run time (`src/asm/cnn.rs`): from a pyramid of 2 x 2 box halvings, at the
level where one crop pixel is one to two level pixels, bilinear, clamped at the border.

Training faces: ../shared/data/faces68/train (300-W) and ../shared/data/aflw2000
(AFLW2000-3D, every head turn) less its validation blocks (numbers whose hundreds are
3 mod 7, as `facemirror eval` holds them out); turned faces are shown more often;
faces68/val is kept for choosing. Everything is seeded: the same command gives
the same weights file on the same machine and library versions.

Variants measured (docs/landmarks.md): `--extra N` more 3 x 3 layers at the last size,
`--width F` every layer's channels times F. `--init FILE` fine-tunes an exported
network (its batch norms, folded on export, stay frozen); `--wink P` closes one eye by a warp on a share P of the crops
(both on 0.3 P): the lid painted shut in the skin's shade with a lash line where the lids
meet, the lid points moved with it; `--eye-weight W` weighs the eyes' points W times;
`--no-aflw` trains on faces68/train alone; `--aflw-jaw-weight W` weighs the AFLW2000-3D
faces' jaw points (0-16, which follow the 3-D jaw rather than 300-W's outline) W times in
the cell head's loss; `--conventions 2` gives the head a second set of cells that learns
AFLW2000-3D's points while the first learns 300-W's from faces68 alone, the face's points
taken from one or the other by how far it is turned (network file version 3, `gated`);
`--f68-repeats N` shows each faces68 face N times an epoch; `--references-of FILE` only
writes an exported network's reference points for tests/cnn.rs.
"""

import argparse
import io
import math
import os
import struct
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image, ImageFilter
from tqdm import tqdm

CROP = 112
# Half the crop's side in mean-shape units (the mean shape is 100 units wide).
SPAN = 72.0
K = CROP / (2 * SPAN)  # crop pixels per mean-shape unit
MIRROR = [16, 15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0,
          26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 27, 28, 29, 30, 35, 34, 33, 32, 31,
          45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40,
          54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55, 64, 63, 62, 61, 60, 67, 66, 65]
# (out channels, stride) of the 3 x 3 convolutions; each is followed by batch norm
# (folded into it on export) and ReLU; then one linear layer to the 136 outputs.
LAYERS = [(8, 1), (16, 2), (32, 2), (32, 1), (64, 2), (64, 1), (128, 2), (128, 1)]
MAGIC = b"FMCNN68\0"


def read_pts(path):
    with open(path) as f:
        lines = f.read().split("{")[1].split("}")[0].split()
    v = np.array([float(x) for x in lines], dtype=np.float64).reshape(-1, 2)
    return v - 1.0  # 1-based file, 0-based pixel centres


def gray_of(path):
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.uint32)
    g = (rgb[..., 0] * 9798 + rgb[..., 1] * 19235 + rgb[..., 2] * 3735 + (1 << 14)) >> 15
    return g.astype(np.float32)


def pyramid(img):
    levels = [img]
    while True:
        last = levels[-1]
        h, w = last.shape[0] // 2, last.shape[1] // 2
        if min(w, h) < 16 or len(levels) >= 8:
            break
        l = last[: 2 * h, : 2 * w]
        levels.append(0.25 * (l[0::2, 0::2] + l[0::2, 1::2] + l[1::2, 0::2] + l[1::2, 1::2]))
    return levels


def align(src, dst):
    """Least-squares similarity (a, b, tx, ty) with dst ~ [[a, -b], [b, a]] src + t."""
    cs, cd = src.mean(0), dst.mean(0)
    x, y = src - cs, dst - cd
    xx = (x ** 2).sum()
    a = (x * y).sum() / xx
    b = (x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]).sum() / xx
    t = cd - np.array([a * cs[0] - b * cs[1], b * cs[0] + a * cs[1]])
    return a, b, t[0], t[1]


def mean_shape(shapes):
    """Procrustes mean, centred, 100 units wide."""
    ref = shapes[0] - shapes[0].mean(0)
    for _ in range(5):
        acc = np.zeros_like(ref)
        for s in shapes:
            a, b, tx, ty = align(s, ref)
            acc += s @ np.array([[a, b], [-b, a]]) + [tx, ty]
        ref = acc / len(shapes)
        ref -= ref.mean(0)
        ref *= 100.0 / (ref[:, 0].max() - ref[:, 0].min())
    return ref


def crop_grid():
    c = (CROP - 1) / 2.0
    v, u = np.mgrid[0:CROP, 0:CROP].astype(np.float64)
    return (u - c) / K, (v - c) / K  # mean-shape units


GRID_U, GRID_V = crop_grid()


def sample_crop(levels, sim):
    """The crop for similarity `sim` (mean-shape units -> image pixels), as src/asm/cnn.rs."""
    a, b, tx, ty = sim
    step = math.hypot(a, b) / K
    level = min(max(int(math.floor(math.log2(max(step, 1e-9)))), 0), len(levels) - 1)
    img = levels[level]
    f = 1.0 / (1 << level)
    x = (a * GRID_U - b * GRID_V + tx + 0.5) * f - 0.5
    y = (b * GRID_U + a * GRID_V + ty + 0.5) * f - 0.5
    return bilinear(img, x, y)


def to_crop(sim, pts):
    a, b, tx, ty = sim
    d = pts - [tx, ty]
    n = a * a + b * b
    r = np.stack([(a * d[:, 0] + b * d[:, 1]) / n, (-b * d[:, 0] + a * d[:, 1]) / n], 1)
    return r * K + (CROP - 1) / 2.0


def load_set(paths, desc):
    out = []
    for jpg in tqdm(paths, desc=desc, leave=False):
        pts = read_pts(jpg[:-4] + ".pts")
        out.append((pyramid(gray_of(jpg)), pts, os.path.basename(jpg)[:-4]))
    return out


def faces_in(folder, keep=lambda stem: True):
    names = sorted(n for n in os.listdir(folder) if n.endswith(".jpg"))
    return [os.path.join(folder, n) for n in names if keep(n[:-4])]


def yaw_bins(aflw):
    """stem -> |yaw| bin of every AFLW2000-3D face."""
    with open(os.path.join(aflw, "aflw2000.pose.tsv")) as f:
        rows = [l.rstrip("\n").split("\t") for l in f.readlines()[1:]]
    return {r[0]: r[4] for r in rows if len(r) >= 5}


def aflw_is_val(stem):
    return (int(stem.split("image")[1]) // 100) % 7 == 3


GRID = 7  # the points head's cells a side (the last feature map)
CELL = CROP / GRID  # crop pixels a cell
CENTRES = (np.arange(GRID) + 0.5) * CELL - 0.5  # cell centres, crop pixel coordinates
# A cell's say in the decoded point is its score less this: the cells that reach it lie
# within about 1.5 cells of the point, so the window moving with the best cell changes
# nothing (with the plain score, a still face's points jumped when it moved).
FLOOR = 0.2
HEAT_SIGMA = 0.8  # cells
# With two conventions (`--conventions 2`, network file version 3) the head has a second
# set of cells for AFLW2000-3D's points (its jaw follows the 3-D jaw, its brows and lids
# its 3-D model's), trained on those faces only, while the first set learns 300-W's
# outline from faces68 alone. A face's points are the first set's until the second set's
# turn of the nose from the eyes' midpoint, over the eye-corner distance, passes
# GATE_FROM (about 32 degrees of yaw, past nearly all 300-W faces), the second set's from
# GATE_TO (about 45 degrees) on, smoothly between (`gated`, src/asm/cnn.rs).
GATE_FROM, GATE_TO = 0.3, 0.5


class Net(nn.Module):
    def __init__(self, head="regress", extra=0, width=1.0, conventions=1):
        super().__init__()
        layers, cin = [], 1
        self.kind = head
        self.conventions = conventions
        plan = [(int(round(c * width)), st) for c, st in LAYERS]
        self.layer_plan = plan + [(plan[-1][0], 1)] * extra
        for cout, stride in self.layer_plan:
            layers += [nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                       nn.ReLU(inplace=True)]
            cin = cout
        self.features = nn.Sequential(*layers)
        side = CROP
        for _, s in self.layer_plan:
            side = (side + 2 - 3) // s + 1
        self.side = side
        if head == "heatmap":
            assert side == GRID
            # per point: a score per cell, then the point's x and y offsets from each
            # cell's centre, in cells
            self.head = nn.Conv2d(cin, 3 * 68 * conventions, 1)
            nn.init.normal_(self.head.weight, 0, 1e-3)
            nn.init.zeros_(self.head.bias)
            with torch.no_grad():
                for c in range(conventions):
                    self.head.bias[204 * c:204 * c + 68] = -4.0  # most cells hold no point
        else:
            self.head = nn.Linear(cin * side * side, 136)
            nn.init.zeros_(self.head.weight)
            nn.init.zeros_(self.head.bias)

    def forward(self, x):
        f = self.features(x)
        if self.kind == "heatmap":
            return self.head(f)
        return self.head(f.flatten(1))


def heat_targets(t):
    """Per point and cell (n, 68, G, G): the score a cell should give (a Gaussian of its
    centre's distance to the point, 1 at the nearest cell) and whether its offsets are
    trained (the 3 x 3 cells around the nearest)."""
    c = torch.from_numpy(CENTRES.astype(np.float32))
    dx = (c[None, None, :] - t[:, :, 0:1]) / CELL  # (n, 68, G) over columns
    dy = (c[None, None, :] - t[:, :, 1:2]) / CELL
    d2 = dy[..., :, None] ** 2 + dx[..., None, :] ** 2
    score = torch.exp(-d2 / (2 * HEAT_SIGMA ** 2))
    score = score / score.amax(dim=(2, 3), keepdim=True)
    ix = torch.clamp(torch.floor((t[:, :, 0] + 0.5) / CELL), 0, GRID - 1)
    iy = torch.clamp(torch.floor((t[:, :, 1] + 0.5) / CELL), 0, GRID - 1)
    g = torch.arange(GRID, dtype=torch.float32)
    near = ((g[None, None, :] - ix[..., None]).abs() <= 1)[..., None, :] & \
        ((g[None, None, :] - iy[..., None]).abs() <= 1)[..., :, None]
    return score, near


def heat_loss(out, t, w=None):
    """Binary cross-entropy of the scores against the Gaussian targets, summed over the
    cells, plus the wing loss (crop pixels) of each trained cell's point; with `w`
    (n × 68), each point's share weighted by it."""
    n = out.shape[0]
    if w is None:
        w = torch.ones(n, 68)
    out = out.reshape(n, 3, 68, GRID, GRID)
    score, near = heat_targets(t)
    bce = F.binary_cross_entropy_with_logits(out[:, 0], score, reduction="none")
    c = torch.from_numpy(CENTRES.astype(np.float32))
    px = c[None, None, None, :] + out[:, 1] * CELL
    py = c[None, None, :, None] + out[:, 2] * CELL
    ex = (px - t[:, :, 0, None, None])[near]
    ey = (py - t[:, :, 1, None, None])[near]
    wn = w[:, :, None, None].expand_as(near)[near]
    return ((bce.sum(dim=(2, 3)) * w).mean() / w.mean()
            + 0.5 * ((wing(ex) * wn).mean() + (wing(ey) * wn).mean()) / wn.mean())


def convention(out, c):
    """One convention's cells, (n, 204, G, G), of a head's output."""
    return out[:, 204 * c:204 * (c + 1)]


def gate_weight(pts):
    """The second convention's share for points (68, 2) in its own convention."""
    e = pts[45] - pts[36]
    n = np.linalg.norm(e)
    turn = abs(float((pts[30] - (pts[36] + pts[45]) / 2) @ e)) / (n * n)
    x = min(max((turn - GATE_FROM) / (GATE_TO - GATE_FROM), 0.0), 1.0)
    return x * x * (3 - 2 * x)


def gated(out):
    """A head's output -> (n, 68, 2) crop pixels as facemirror gives them: the one
    convention's points, or with two the blend `gate_weight` says."""
    out = np.asarray(out)
    first = heat_decode(convention(out, 0))
    if out.shape[1] == 204:
        return first
    second = heat_decode(convention(out, 1))
    w = np.array([gate_weight(p) for p in second])[:, None, None]
    return (1 - w) * first + w * second


def heat_decode(out):
    """(n, 204, G, G) -> (n, 68, 2) crop pixels: what the cells within two of the best one
    say, each weighted by its score less FLOOR (src/asm/cnn.rs `decode_cells`)."""
    out = np.asarray(out).reshape(out.shape[0], 3, 68, GRID, GRID)
    n = out.shape[0]
    res = np.zeros((n, 68, 2))
    for i in range(n):
        for p in range(68):
            s = out[i, 0, p]
            by, bx = np.unravel_index(np.argmax(s), s.shape)
            acc = np.zeros(2)
            wsum = 0.0
            for y in range(max(by - 2, 0), min(by + 3, GRID)):
                for x in range(max(bx - 2, 0), min(bx + 3, GRID)):
                    w = max(1.0 / (1.0 + math.exp(-float(s[y, x]))) - FLOOR, 0.0)
                    acc += w * np.array([CENTRES[x] + out[i, 1, p, y, x] * CELL,
                                         CENTRES[y] + out[i, 2, p, y, x] * CELL])
                    wsum += w
            if wsum == 0.0:  # no cell is sure (facemirror sees no face): the best one says
                res[i, p] = [CENTRES[bx] + out[i, 1, p, by, bx] * CELL,
                             CENTRES[by] + out[i, 2, p, by, bx] * CELL]
            else:
                res[i, p] = acc / wsum
    return res


def standardise(x):
    m = x.mean(dim=(1, 2, 3), keepdim=True)
    s = x.std(dim=(1, 2, 3), keepdim=True)
    return (x - m) / (s + 4.0)


class Augmenter:
    """Draws one training crop: the face's similarity perturbed as loose detector boxes
    and turned faces give it, mirrored half the time, then the light and the camera."""

    def __init__(self, mean, seed, wink=0.0):
        self.mean = mean
        self.rng = np.random.default_rng(seed)
        self.wink = wink

    def similarity(self, pts, kind):
        """`kind` 0: a detector box's start (roll anywhere within +-35 degrees half the time,
        as turned faces in upright boxes give); 1: a start from the network's own points or
        the last frame's (the second pass, tracking); 2: a loose box."""
        r = self.rng
        a, b, tx, ty = align(self.mean, pts)
        scale, angle = math.hypot(a, b), math.atan2(b, a)
        if kind == 1:
            dth, ds = r.normal(0, math.radians(2)), math.exp(r.normal(0, 0.02))
            shift = r.normal(0, 1.5, 2) * scale
        else:
            spread = 2.0 if kind == 2 else 1.0
            if r.random() < 0.5:
                dth = r.normal(0, math.radians(8))
            else:
                dth = r.uniform(-math.radians(35), math.radians(35))
            ds = math.exp(r.normal(0, 0.08 * spread))
            shift = r.normal(0, 6.0 * spread, 2) * scale
        ang, sc = angle + dth, scale * ds
        return sc * math.cos(ang), sc * math.sin(ang), tx + shift[0], ty + shift[1]

    def photometric(self, crop):
        r = self.rng
        img = crop
        if r.random() < 0.3:  # a lamp beside the face: light falling off across it
            th = r.uniform(0, 2 * math.pi)
            g = (np.cos(th) * GRID_U + np.sin(th) * GRID_V) / SPAN
            img = img * np.clip(1.0 + r.uniform(0.3, 0.9) * g, 0.1, 2.0)
        if r.random() < 0.25:  # a dim room: little light, then sensor noise and rounding
            img = img * r.uniform(0.08, 0.4)
            img = img + r.normal(0, r.uniform(1.0, 4.0), img.shape)
            img = np.round(np.clip(img, 0, 255))
        if r.random() < 0.5:  # gamma
            img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** math.exp(r.normal(0, 0.35))
        if r.random() < 0.3:  # occluding patch
            h = int(r.uniform(0.15, 0.45) * CROP)
            w = int(r.uniform(0.15, 0.45) * CROP)
            y, x = r.integers(0, CROP - h), r.integers(0, CROP - w)
            img = img.copy()
            img[y:y + h, x:x + w] = r.uniform(0, 255) + r.normal(0, r.uniform(0, 30), (h, w))
        pil = None
        if r.random() < 0.3:  # blur
            pil = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
            pil = pil.filter(ImageFilter.GaussianBlur(r.uniform(0.4, 1.6)))
        if r.random() < 0.3:  # JPEG
            pil = pil or Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
            buf = io.BytesIO()
            pil.save(buf, format="JPEG", quality=int(r.integers(15, 80)))
            pil = Image.open(buf)
        if pil is not None:
            img = np.asarray(pil, dtype=np.float32)
        if r.random() < 0.3:
            img = img + r.normal(0, r.uniform(1, 10), img.shape)
        return img.astype(np.float32)

    def sample(self, face):
        levels, pts, _ = face
        u = self.rng.random()
        sim = self.similarity(pts, 0 if u < 0.45 else 1 if u < 0.9 else 2)
        crop = sample_crop(levels, sim)
        target = to_crop(sim, pts)
        u = self.rng.random()
        if u < self.wink:  # one eye closed, as 300-W's faces seldom show
            first = 36 if self.rng.random() < 0.5 else 42
            crop, target = close_eye(crop, target, first, self.rng.uniform(0.4, 1.0))
        elif u < 1.3 * self.wink:  # a blink
            c = self.rng.uniform(0.4, 1.0)
            for first in (36, 42):
                crop, target = close_eye(crop, target, first, c)
        if self.rng.random() < 0.5:
            crop = crop[:, ::-1]
            target = target[MIRROR].copy()
            target[:, 0] = CROP - 1 - target[:, 0]
        return self.photometric(crop), target


def bilinear(img, x, y):
    h, w = img.shape
    x = np.clip(x, 0, w - 1)
    y = np.clip(y, 0, h - 1)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0).astype(np.float32)
    fy = (y - y0).astype(np.float32)
    top = img[y0, x0] + (img[y0, x1] - img[y0, x0]) * fx
    bot = img[y1, x0] + (img[y1, x1] - img[y1, x0]) * fx
    return top + (bot - top) * fy


def lid_curve(s_knots, t_knots, s):
    """The lid through the corners (s 0 and 1, t 0) and its two points, at s."""
    order = np.argsort(s_knots)
    return np.interp(s, [0.0, *np.asarray(s_knots)[order], 1.0], [0.0, *np.asarray(t_knots)[order], 0.0])


def close_eye(crop, target, first, c):
    """Closes the eye of points first..first+5 by c (0 open, 1 shut) in the crop: the upper
    lid's skin is drawn down over the eye and the lower lid up a little, the opening left
    between them squashed; the lid points move with them. Works in the eye's own frame
    (s along the corners, t across, + down), so a rolled crop closes its eye the same way."""
    p = target[first:first + 6]
    a, b = p[0], p[3]
    axis = b - a
    width = np.hypot(*axis)
    if width < 2:
        return crop, target
    u = axis / width
    n = np.array([-u[1], u[0]])
    local = lambda q: (((q - a) @ u) / width, (q - a) @ n)
    su, tu = zip(*[local(p[k]) for k in (1, 2)])
    sl, tl = zip(*[local(p[k]) for k in (5, 4)])
    gap = max(np.mean(tl) - np.mean(tu), 1.0)
    lo = np.floor(np.minimum(a, b) - 2.5 * gap).astype(int)
    hi = np.ceil(np.maximum(a, b) + 2.5 * gap).astype(int)
    lo, hi = np.clip(lo, 0, CROP - 1), np.clip(hi, 0, CROP - 1)
    ys, xs = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].astype(np.float64)
    d = np.stack([xs - a[0], ys - a[1]], -1)
    s = (d @ u) / width
    t = d @ n
    up, low = lid_curve(su, tu, s), lid_curve(sl, tl, s)
    g = np.maximum(low - up, 0.0)
    up2, low2 = up + 0.8 * c * g, low - 0.2 * c * g
    # The closed lid is skin: between the skin above the old upper lid (t_u − H) and
    # the skin below the lower lid (t_l + H/2), the lid's shade runs smoothly; the eye's
    # own content shows only in the opening left (squashed into it), and where the lids
    # meet, a lash line as dark as the eye's darkest.
    h_up, h_low = gap * 1.2, gap * 0.6
    inside = (s > 0) & (s < 1)
    pos = lambda tt: a + (s * width)[..., None] * u + tt[..., None] * n
    above = bilinear(crop, *np.moveaxis(pos(up - h_up), -1, 0))
    below = bilinear(crop, *np.moveaxis(pos(low + h_low), -1, 0))
    eye_dark = np.percentile(crop[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1], 10)
    span = np.maximum(low + h_low - (up - h_up), 1e-6)
    w = np.clip((t - (up - h_up)) / span, 0, 1)
    lid = above + (below - above) * w
    t_in = up + (t - up2) * (low - up) / np.maximum(low2 - up2, 1e-6)
    opening = bilinear(crop, *np.moveaxis(pos(t_in), -1, 0))
    region = inside & (t > up - h_up) & (t < low + h_low)
    in_open = (t >= up2) & (t < low2)
    out_vals = crop[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].copy()
    # Blend the painted lid in over the old eye (and fade it out at the region's edge).
    fade = np.clip(np.minimum(t - (up - h_up), low + h_low - t) / max(0.3 * gap, 1e-6), 0, 1)
    fade *= np.clip(np.minimum(s, 1 - s) * 6, 0, 1)
    painted = np.where(in_open, opening, lid)
    line = np.exp(-0.5 * ((t - 0.5 * (up2 + low2)) / 0.6) ** 2) * np.clip(g * c / max(gap, 1e-6), 0, 1)
    painted = painted + (eye_dark - painted) * 0.8 * line
    blend = np.where(region, fade * np.clip(c * 1.5, 0, 1), 0.0)
    out_vals = out_vals + (painted - out_vals) * blend
    out = crop.copy()
    out[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] = out_vals
    moved = target.copy()
    for k in (1, 2, 4, 5):
        sk, tk = local(p[k])
        uk, lk = lid_curve(su, tu, sk), lid_curve(sl, tl, sk)
        gk = max(lk - uk, 0.0)
        tk2 = tk + 0.8 * c * gk if k in (1, 2) else tk - 0.2 * c * gk
        moved[first + k] = a + sk * width * u + tk2 * n
    return out, moved


def eval_crops(faces, mean, seed):
    """Fixed crops of held-out faces, their similarity perturbed as a detector's would be."""
    aug = Augmenter(mean, seed)
    xs, ts, norms = [], [], []
    for levels, pts, _ in faces:
        a, b, tx, ty = align(mean, pts)
        s = math.hypot(a, b)
        r = aug.rng
        th = math.atan2(b, a) + r.normal(0, math.radians(5))
        sc = s * math.exp(r.normal(0, 0.06))
        sh = r.normal(0, 4.0, 2) * s
        sim = (sc * math.cos(th), sc * math.sin(th), tx + sh[0], ty + sh[1])
        xs.append(sample_crop(levels, sim))
        ts.append(to_crop(sim, pts))
        lo, hi = pts.min(0), pts.max(0)
        # the last: image pixels per crop pixel
        norms.append((np.linalg.norm(pts[36] - pts[45]), math.sqrt((hi - lo).prod()), sc / K))
    return np.stack(xs), np.stack(ts), np.array(norms)


def evaluate(net, crops, targets, norms, base, conv=None):
    """Each crop's error over the eye-corner distance and over sqrt(w h) of the points
    facemirror gives; with `conv`, also (second) the errors of that convention's cells
    alone, from the same pass."""
    net.eval()
    with torch.no_grad():
        x = standardise(torch.from_numpy(crops[:, None]))
        out = net(x).numpy()
    net.train()

    def errors(pts):
        img_err = np.linalg.norm(pts - targets, axis=2).mean(1) * norms[:, 2]  # image px
        return img_err / norms[:, 0], img_err / norms[:, 1]

    if net.kind != "heatmap":
        return errors(out.reshape(-1, 68, 2) + base)
    given = errors(gated(out))
    if conv is None:
        return given
    return given, errors(heat_decode(convention(out, conv)))


def wing(x, w=4.0, eps=1.0):
    c = w - w * math.log(1 + w / eps)
    ax = x.abs()
    return torch.where(ax < w, w * torch.log(1 + ax / eps), ax - c)


def fnv1a64(data):
    """FNV-1a, 64 bits, the checksum facemirror checks (src/asm/file.rs)."""
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def export(net, mean, path):
    """Writes the weights with batch norm folded into the convolutions (little endian)."""
    net.eval()
    mods = list(net.features)
    blobs = []
    i = 0
    for cout, stride in net.layer_plan:
        conv, bn = mods[i], mods[i + 1]
        i += 3
        g = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        w = conv.weight * g[:, None, None, None]
        bias = bn.bias - bn.running_mean * g
        blobs.append((0, w.shape[1], cout, stride, w, bias))
    if net.kind == "heatmap":
        blobs.append((2, net.head.in_channels, 3 * 68 * net.conventions, 0, net.head.weight,
                      net.head.bias))
    else:
        blobs.append((1, net.head.in_features, 136, 0, net.head.weight, net.head.bias))
    f = io.BytesIO()
    if True:
        f.write(MAGIC)
        version = 1 if net.kind != "heatmap" else 2 if net.conventions == 1 else 3
        f.write(struct.pack("<III", version, CROP, len(blobs)))
        f.write(struct.pack("<f", SPAN))
        f.write(mean.astype("<f4").tobytes())
        for kind, cin, cout, stride, w, b in blobs:
            f.write(struct.pack("<IIII", kind, cin, cout, stride))
            f.write(w.detach().numpy().astype("<f4").tobytes())
            f.write(b.detach().numpy().astype("<f4").tobytes())
    body = f.getvalue()
    tmp = path + ".tmp"
    with open(tmp, "wb") as out:
        out.write(body)
        out.write(struct.pack("<Q", fnv1a64(body)))
    os.replace(tmp, path)
    net.train()


def load_exported(path):
    """A network file (`export`'s) as a Net whose batch norms are identities (their stats
    frozen: call `freeze_norms` after `train()`), and its mean shape: for fine-tuning."""
    raw = open(path, "rb").read()
    body, (check,) = raw[:-8], struct.unpack("<Q", raw[-8:])
    assert body[:8] == MAGIC and fnv1a64(body) == check, f"{path}: not a network file"
    version, crop, n = struct.unpack("<III", body[8:20])
    assert crop == CROP
    at = 24
    mean = np.frombuffer(body[at:at + 68 * 8], "<f4").reshape(68, 2).astype(np.float64)
    at += 68 * 8
    blobs = []
    for _ in range(n):
        kind, cin, cout, stride = struct.unpack("<IIII", body[at:at + 16])
        at += 16
        size = cout * cin * (9 if kind == 0 else 1 if kind == 2 else 1)
        if kind == 1:
            size = cout * cin
        w = np.frombuffer(body[at:at + 4 * size], "<f4").copy()
        at += 4 * size
        b = np.frombuffer(body[at:at + 4 * cout], "<f4").copy()
        at += 4 * cout
        blobs.append((kind, cin, cout, stride, w, b))
    convs = [x for x in blobs if x[0] == 0]
    width = convs[0][2] / LAYERS[0][0]
    head = "heatmap" if blobs[-1][0] == 2 else "regress"
    net = Net(head, len(convs) - len(LAYERS), width, blobs[-1][2] // 204 if head == "heatmap" else 1)
    mods = list(net.features)
    with torch.no_grad():
        for k, (_, cin, cout, _, w, b) in enumerate(convs):
            conv, bn = mods[3 * k], mods[3 * k + 1]
            conv.weight.copy_(torch.from_numpy(w.reshape(cout, cin, 3, 3)))
            bn.weight.fill_(1.0)
            bn.bias.copy_(torch.from_numpy(b))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)
        _, cin, cout, _, w, b = blobs[-1]
        net.head.weight.copy_(torch.from_numpy(w).reshape(net.head.weight.shape))
        net.head.bias.copy_(torch.from_numpy(b))
    return net, mean


def freeze_norms(net):
    """Batch norms in inference mode: a loaded net's folded statistics stay as they are."""
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.eval()


def turned_reference_face(net, mean, faces):
    """The first of `faces` whose points a two-convention head takes from both
    conventions (the gate's share between 0.2 and 0.8), for the Rust test of the blend;
    None if there is none (a short run)."""
    for levels, pts, stem in faces:
        crop = sample_crop(levels, align(mean, pts))
        net.eval()
        with torch.no_grad():
            out = net(standardise(torch.from_numpy(crop[None, None].copy()))).numpy()
        if 0.2 < gate_weight(heat_decode(convention(out, 1))[0]) < 0.8:
            return levels, pts, stem
    return None


def write_reference(net, mean, face, path, folder="faces68/val"):
    """What PyTorch finds on one photo, for the Rust inference test (tests/cnn.rs)."""
    import json
    levels, pts, stem = face
    sim = align(mean, pts)
    crop = sample_crop(levels, sim)
    net.eval()
    with torch.no_grad():
        x = standardise(torch.from_numpy(crop[None, None].copy()))
        out = net(x).numpy()
    out = gated(out)[0] if net.kind == "heatmap" else \
        out.reshape(68, 2) + mean * K + (CROP - 1) / 2.0
    net.train()
    a, b, tx, ty = sim
    r = (out - (CROP - 1) / 2.0) / K
    img = np.stack([a * r[:, 0] - b * r[:, 1] + tx, b * r[:, 0] + a * r[:, 1] + ty], 1)
    with open(path, "w") as f:
        json.dump({"photo": stem, "folder": folder, "similarity": [a, b, tx, ty],
                   "crop_mean": float(crop.mean()), "points": img.tolist()}, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=os.environ.get("FACEMIRROR_DATA", "../shared/data"))
    ap.add_argument("--out", default="assets/cnn68.bin")
    ap.add_argument("--reference", default="tests/data/cnn_reference.json",
                    help="where PyTorch's points on one val photo go, for tests/cnn.rs")
    ap.add_argument("--epochs", type=int, default=80)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-aflw", action="store_true", help="train on faces68/train alone")
    ap.add_argument("--aflw-jaw-weight", type=float, default=1.0,
                    help="the AFLW2000-3D faces' jaw points (which follow the 3-D jaw) weigh this much")
    ap.add_argument("--head", choices=["regress", "heatmap"], default="heatmap")
    ap.add_argument("--conventions", type=int, choices=[1, 2], default=1,
                    help="2: a second set of cells for AFLW2000-3D's points (file version 3)")
    ap.add_argument("--split-jaw", action="store_true",
                    help="with --conventions 2, only the jaw's points differ between the two "
                         "sets of cells: their other points learn from every face")
    ap.add_argument("--f68-repeats", type=int, default=1,
                    help="times an epoch shows each faces68/train face")
    ap.add_argument("--extra", type=int, default=2, help="more 3 x 3 layers at the last size")
    ap.add_argument("--width", type=float, default=1.0, help="every layer's channels times this")
    ap.add_argument("--limit", type=int, default=0, help="first N training faces (a quick run)")
    ap.add_argument("--init", help="fine-tune this network file (its layout and mean shape)")
    ap.add_argument("--references-of",
                    help="only write this network file's reference points (--reference, and "
                         "for two conventions a turned AFLW2000-3D face's beside it) and stop")
    ap.add_argument("--eye-weight", type=float, default=1.0,
                    help="the eye points' weight in the loss, against 1 for the others")
    ap.add_argument("--wink", type=float, default=0.0,
                    help="share of crops with one eye closed by a warp (and 0.3 of it both)")
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)

    f68 = os.path.join(args.data, "faces68")
    aflw = os.path.join(args.data, "aflw2000")
    train_paths = faces_in(os.path.join(f68, "train"))
    if not args.no_aflw:
        train_paths += faces_in(aflw, lambda s: not aflw_is_val(s))
    if args.limit:
        train_paths = train_paths[: args.limit]
    train = load_set(train_paths, "train faces")
    val = load_set(faces_in(os.path.join(f68, "val")), "faces68/val")
    aval = load_set(faces_in(aflw, aflw_is_val), "aflw2000 val")
    print(f"{len(train)} training faces, {len(val)} faces68/val, {len(aval)} aflw2000 val",
          flush=True)
    if args.references_of:
        net, mean = load_exported(args.references_of)
        write_reference(net, mean, val[0], args.reference)
        write_turned_reference(net, mean, aval, args.reference)
        return

    if args.init:
        net, mean = load_exported(args.init)
    else:
        net = None
        mean = mean_shape([p for _, p, n in train if not n.startswith("aflw")] or
                          [p for _, p, _ in train])
    base = (mean * K + (CROP - 1) / 2.0).astype(np.float32)
    vx, vt, vn = eval_crops(val, mean, 7)
    ax, at, an = eval_crops(aval, mean, 8)

    if net is None:
        net = Net(args.head, args.extra, args.width, args.conventions)
    net = net.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    # Turned faces are few (446 of the AFLW2000-3D faces past 30 degrees of yaw against
    # ~2500 near-frontal ones): each epoch shows those past 30 degrees twice, past 60
    # three times.
    bins = yaw_bins(aflw)
    repeats = {"30-60": 2, "60-90": 3}
    epoch_faces = [i for i, (_, _, n) in enumerate(train)
                   for _ in range(repeats.get(bins.get(n), 1) if n.startswith("aflw")
                                  else args.f68_repeats)]
    print(f"{len(epoch_faces)} crops an epoch", flush=True)
    steps_per_epoch = len(epoch_faces) // args.batch
    total = steps_per_epoch * args.epochs
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, args.lr, total_steps=total,
                                                pct_start=0.05)
    aug = Augmenter(mean, args.seed, args.wink)
    order_rng = np.random.default_rng(args.seed + 1)
    base_t = torch.from_numpy(base.reshape(-1))
    # The eyes' points weigh `--eye-weight` times the others (a wink moves only four of
    # the 136 coordinates: at weight 1 it is a sliver of the loss); normalised so the
    # mean weight is 1.
    point_weights = torch.ones(68, 2)
    point_weights[36:48] = args.eye_weight
    point_weights = (point_weights / point_weights.mean()).reshape(-1)
    started = time.time()
    if args.init:
        v, _ = evaluate(net, vx, vt, vn, base)
        print(f"loaded {args.init}: faces68/val NME mean {v.mean():.4f} median {np.median(v):.4f}",
              flush=True)
    for epoch in range(args.epochs):
        net.train()
        if args.init:
            freeze_norms(net)
        order = [epoch_faces[i] for i in order_rng.permutation(len(epoch_faces))]
        losses = []
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{args.epochs}",
                   leave=False, file=sys.stderr)
        for s in bar:
            batch = [aug.sample(train[i]) for i in order[s * args.batch:(s + 1) * args.batch]]
            x = torch.from_numpy(np.stack([b[0] for b in batch])[:, None])
            x = standardise(x).contiguous(memory_format=torch.channels_last)
            t = torch.from_numpy(np.stack([b[1] for b in batch]).astype(np.float32))
            if net.kind == "heatmap":
                names = [train[i][2] for i in order[s * args.batch:(s + 1) * args.batch]]
                conv = torch.tensor([1 if n.startswith("aflw") else 0 for n in names])
                w = torch.ones(len(batch), 68)
                w[conv == 1, :17] = args.aflw_jaw_weight
                out = net(x)
                if net.conventions == 2 and args.split_jaw:
                    # each set learns its own data's jaw and every face's other points
                    out = out.reshape(len(batch), 2, 204, GRID, GRID)
                    w0, w1 = w.clone(), w.clone()
                    w0[conv == 1, :17] = 0.0
                    w1[conv == 0, :17] = 0.0
                    loss = 0.5 * (heat_loss(out[:, 0], t, w0) + heat_loss(out[:, 1], t, w1))
                else:
                    if net.conventions == 2:  # each face trains its own data's cells
                        out = out.reshape(len(batch), 2, 204, GRID, GRID)[torch.arange(len(batch)), conv]
                    loss = heat_loss(out, t, w)
            else:
                loss = (wing(net(x) - (t.reshape(len(batch), -1) - base_t)) * point_weights).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
        own = ""
        if net.kind == "heatmap" and net.conventions == 2:
            (v, _), (v0, _) = evaluate(net, vx, vt, vn, base, 0)
            (_, a), (_, a1) = evaluate(net, ax, at, an, base, 1)
            own = f"  own cells: faces68/val median {np.median(v0):.4f}, aflw val {a1.mean():.4f}"
        else:
            v, _ = evaluate(net, vx, vt, vn, base)
            _, a = evaluate(net, ax, at, an, base)
        print(f"epoch {epoch + 1}: loss {np.mean(losses):.3f}  faces68/val NME mean "
              f"{v.mean():.4f} median {np.median(v):.4f} fail>0.08 {(v > 0.08).mean():.3f}  "
              f"aflw val /sqrt(wh) {a.mean():.4f}{own}  {time.time() - started:.0f} s", flush=True)
        export(net, mean, args.out)
        write_reference(net, mean, val[0], args.reference)
    write_turned_reference(net, mean, aval, args.reference)
    print(f"wrote {args.out} in {time.time() - started:.0f} s")


def write_turned_reference(net, mean, aval, path):
    """With two conventions, the reference points of a turned AFLW2000-3D val face
    (`*_turned.json` beside `path`); nothing with one."""
    if net.kind == "heatmap" and net.conventions == 2:
        face = turned_reference_face(net, mean, aval)
        if face is None:
            print("no AFLW2000-3D val face in the gate's middle: no turned reference", flush=True)
        else:
            write_reference(net, mean, face, path.replace(".json", "_turned.json"), "aflw2000")


if __name__ == "__main__":
    main()
