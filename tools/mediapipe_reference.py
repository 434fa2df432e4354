#!/usr/bin/env python3
"""Write MediaPipe Face Mesh's eye and iris points for every frame of a clip, or for
every photo of a folder.

A reference that facemirror did not write, for the gaze tests: what MediaPipe's iris
model (Face Mesh with `refine_landmarks`) finds on each frame, decoded by ffmpeg with
`-vsync 0` in frame order, like `../shared/data/video/reference/*.dlib.jsonl`.

Needs `pip install mediapipe==0.10.14` (training/measuring only; the product and CI
never run this). Usage:

    python3 tools/mediapipe_reference.py ../shared/data/video/talking_cap12.mp4 \
        > assets/reference/talking_cap12.mediapipe.jsonl

or, for the photos of a folder (each alone, up to four faces a photo):

    python3 tools/mediapipe_reference.py ../shared/data/faces68/val \
        > assets/reference/faces68_val.mediapipe.jsonl

One JSON line per frame: {"frame": i, "faces": [face]} (a photo: {"image": file name,
"faces": [face, ...]}; an empty list where MediaPipe
found none), 0-based pixel coordinates rounded to 0.01 px, eye 0 the eye of iBUG points
36-41 (the image's left eye in an unmirrored frame, the person's right):
  iris      [[x, y] eye 0, [x, y] eye 1]      iris centres (mesh points 468, 473)
  iris_r    [r0, r1]                          mean distance of the 4 iris edge points
  corners   [outer0, inner0, inner1, outer1]  eye corners (33, 133, 362, 263)
  lids      [upper0, lower0, upper1, lower1]  mid-lid points (159, 145, 386, 374)
  brows     [brow0, brow1]                    mid-brow points (105, 334)
"""
import json
import os
import subprocess
import sys

import mediapipe as mp
import numpy as np

IRIS = (468, 473)
IRIS_EDGES = ((469, 470, 471, 472), (474, 475, 476, 477))
CORNERS = (33, 133, 362, 263)
LIDS = (159, 145, 386, 374)
BROWS = (105, 334)


def size(path):
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries",
         "stream=width,height", "-of", "csv=p=0", path],
        capture_output=True, text=True, check=True).stdout
    w, h = out.strip().split(",")[:2]
    return int(w), int(h)


def face_of(lm, w, h):
    """One face's eye points, as the docstring lists them."""
    pt = lambda i: [round(lm[i].x * w, 2), round(lm[i].y * h, 2)]
    radius = []
    for centre, edges in zip(IRIS, IRIS_EDGES):
        c = np.array(pt(centre))
        radius.append(round(float(np.mean(
            [np.linalg.norm(np.array(pt(e)) - c) for e in edges])), 2))
    return {
        "iris": [pt(i) for i in IRIS],
        "iris_r": radius,
        "corners": [pt(i) for i in CORNERS],
        "lids": [pt(i) for i in LIDS],
        "brows": [pt(i) for i in BROWS],
    }


def photos(folder):
    from PIL import Image
    mesh = mp.solutions.face_mesh.FaceMesh(
        static_image_mode=True, max_num_faces=4, refine_landmarks=True)
    for name in sorted(os.listdir(folder)):
        if not name.lower().endswith((".jpg", ".jpeg", ".png")):
            continue
        img = np.array(Image.open(os.path.join(folder, name)).convert("RGB"))
        h, w = img.shape[:2]
        found = mesh.process(img)
        faces = [face_of(lm.landmark, w, h) for lm in found.multi_face_landmarks or []]
        print(json.dumps({"image": name, "faces": faces}, separators=(",", ":")))


def main(path):
    if os.path.isdir(path):
        return photos(path)
    w, h = size(path)
    dec = subprocess.Popen(
        ["ffmpeg", "-loglevel", "error", "-i", path, "-vsync", "0", "-f", "rawvideo",
         "-pix_fmt", "rgb24", "-"], stdout=subprocess.PIPE)
    mesh = mp.solutions.face_mesh.FaceMesh(
        static_image_mode=False, max_num_faces=1, refine_landmarks=True)
    frame = 0
    while True:
        raw = dec.stdout.read(w * h * 3)
        if len(raw) < w * h * 3:
            break
        found = mesh.process(np.frombuffer(raw, np.uint8).reshape(h, w, 3))
        faces = [face_of(lm.landmark, w, h) for lm in found.multi_face_landmarks or []]
        print(json.dumps({"frame": frame, "faces": faces}, separators=(",", ":")))
        frame += 1
    dec.wait()


if __name__ == "__main__":
    main(sys.argv[1])
