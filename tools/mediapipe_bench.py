#!/usr/bin/env python3
"""Times MediaPipe's face mesh (detection + mesh, the reference tracker of issue 28's speed
goal) per frame of a clip, to compare with `facemirror eval-track`'s median track ms on
the same frames and core in the same run.

Needs (not for building or running facemirror):

    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.14 opencv-python-headless

Run, on one core, next to facemirror on the same core:

    taskset -c 1 /tmp/mp/bin/python tools/mediapipe_bench.py ../shared/data/video/talking_cap12.mp4
    taskset -c 1 target/release/facemirror eval-track \
        --input ../shared/data/video/talking_cap12.mp4 \
        --reference ../shared/data/video/reference/talking_cap12.dlib.jsonl

It prints the median milliseconds of `FaceMesh.process` per frame (video mode: detection
on the first frame and when the face is lost, the mesh tracked in between, as facemirror's
tracker does) over the frames after the first 10.
"""

import sys
import time

import cv2
import mediapipe as mp
import numpy as np


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: mediapipe_bench.py CLIP")
    cap = cv2.VideoCapture(sys.argv[1])
    if not cap.isOpened():
        sys.exit(f"{sys.argv[1]}: cannot open the clip")
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    mesh = mp.solutions.face_mesh.FaceMesh(static_image_mode=False, max_num_faces=1,
                                           refine_landmarks=False)
    ms, found = [], 0
    for f in frames:
        t = time.perf_counter()
        r = mesh.process(f)
        ms.append((time.perf_counter() - t) * 1e3)
        found += r.multi_face_landmarks is not None
    print(f"{sys.argv[1]}: {len(frames)} frames, face in {found}, "
          f"median {np.median(ms[10:]):.2f} ms per frame")


if __name__ == "__main__":
    main()
