#!/usr/bin/env python3
"""A clip in which the two eyes differ, made from a real one, and how the tracker reads it.

The person in `talking_cap12.mp4` never winks. This copies, into every frame, the
person's left eye (iBUG 42-47, the image's right) from one open-eyed frame, moved and
scaled onto that frame's eye corners (dlib's points, `video/reference/`) and feathered in:
the right eye blinks as filmed, the left stays open. The truth is then known: the left
eye's aspect ratio is the reference frame's, the right eye's dlib's.

    python3 tools/one_eye_clip.py make OUT.mp4            # writes OUT.mp4 and OUT.truth.json
    facemirror track --input OUT.mp4 --out run.csv [--no-lid-reading]
    python3 tools/one_eye_clip.py measure OUT.mp4 run.csv [run2.csv ...]

Needs numpy and OpenCV's Python module (Debian: python3-opencv; or `pip install numpy
opencv-python-headless`), and ffmpeg for the H.264 file.
"""
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "video"
CLIP = "talking_cap12"


def ratio(eye):
    """The eye aspect ratio of six iBUG eye points."""
    return (np.linalg.norm(eye[1] - eye[5]) + np.linalg.norm(eye[2] - eye[4])) / (
        2 * np.linalg.norm(eye[0] - eye[3])
    )


def make(out):
    ref = [json.loads(l) for l in open(DATA / "reference" / f"{CLIP}.dlib.jsonl")]
    points = [np.array(r["faces"][0]["points"], float) if r["faces"] else None for r in ref]
    cap = cv2.VideoCapture(str(DATA / f"{CLIP}.mp4"))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    h, w = frames[0].shape[:2]
    ratios = np.array(
        [[ratio(p[36:42]), ratio(p[42:48])] if p is not None else [np.nan] * 2 for p in points]
    )
    # The reference: the first 100 frames' most open left eye, the right eye near its median.
    median_right = np.nanmedian(ratios[:, 0])
    r0 = max(
        (i for i in range(100) if points[i] is not None),
        key=lambda i: ratios[i, 1] - abs(ratios[i, 0] - median_right),
    )
    p0, source = points[r0], frames[r0]
    raw = str(out) + ".raw.mp4"
    writer = cv2.VideoWriter(raw, cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
    truth = []
    for i, frame in enumerate(frames):
        p = points[i]
        if p is None:
            writer.write(frame)
            truth.append(None)
            continue
        a0, b0, a1, b1 = p0[42], p0[45], p[42], p[45]
        v0, v1 = b0 - a0, b1 - a1
        scale = np.linalg.norm(v1) / np.linalg.norm(v0)
        turn = np.arctan2(v1[1], v1[0]) - np.arctan2(v0[1], v0[0])
        m = np.array(
            [[scale * np.cos(turn), -scale * np.sin(turn), 0], [scale * np.sin(turn), scale * np.cos(turn), 0]]
        )
        m[:, 2] = (a1 + b1) / 2 - m[:, :2] @ ((a0 + b0) / 2)
        moved = cv2.warpAffine(source, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        width, centre = np.linalg.norm(v1), (a1 + b1) / 2
        mask = np.zeros((h, w), np.float32)
        cv2.ellipse(
            mask,
            (int(round(centre[0])), int(round(centre[1]))),
            (int(0.85 * width), int(0.5 * width)),
            float(np.degrees(np.arctan2(v1[1], v1[0]))),
            0,
            360,
            1.0,
            -1,
        )
        mask = cv2.GaussianBlur(mask, (0, 0), 0.15 * width)[..., None]
        writer.write((mask * moved + (1 - mask) * frame).round().clip(0, 255).astype(np.uint8))
        truth.append({"right": ratios[i, 0], "left": ratios[r0, 1]})
    writer.release()
    subprocess.run(
        ["ffmpeg", "-v", "error", "-y", "-i", raw, "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18", str(out)],
        check=True,
    )
    Path(raw).unlink()
    Path(str(out) + ".truth.json").write_text(json.dumps({"reference_frame": r0, "frames": truth}))
    print(f"{out}: {len(frames)} frames, the left eye from frame {r0} (ratio {ratios[r0, 1]:.3f})")


def measure(clip, runs):
    truth = json.loads(Path(str(clip) + ".truth.json").read_text())["frames"]
    right = np.array([t["right"] if t else np.nan for t in truth])
    for run in runs:
        rows = list(__import__("csv").DictReader(open(run)))
        left_unit = np.array([float(r["au_Eyes_closed_left"]) for r in rows])
        right_unit = np.array([float(r["au_Eyes_closed_right"]) for r in rows])
        ok = np.array([r["success"] == "1" for r in rows]) & ~np.isnan(right)
        ok[:30] = False  # the calibration
        r = lambda a, b: np.corrcoef(a[ok], b[ok])[0, 1]
        shut, open_ = ok & (right < 0.2), ok & (right > 0.26)
        print(
            f"{run}: Eyes closed right ~ the right eye r {-r(right_unit, right):.2f}, "
            f"Eyes closed left ~ the right eye r {-r(left_unit, right):.2f}, "
            f"left minus right ~ the truth's r {r(left_unit - right_unit, right):.2f}; "
            f"the {shut.sum()} frames the right eye is shut: left {left_unit[shut].mean():+.2f}, "
            f"right {right_unit[shut].mean():+.2f} (open: {left_unit[open_].mean():+.2f}, "
            f"{right_unit[open_].mean():+.2f})"
        )


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "make":
        make(Path(sys.argv[2]))
    elif len(sys.argv) >= 4 and sys.argv[1] == "measure":
        measure(Path(sys.argv[2]), sys.argv[3:])
    else:
        sys.exit(__doc__)
