#!/usr/bin/python3
"""Writes OpenCV's face boxes for the detector parity tests (tests/data/opencv_faces.json).

Run with Debian's python3-opencv (`apt-get install python3-opencv`, /usr/bin/python3):

    /usr/bin/python3 tools/opencv_reference.py [DATA_DIR] > tests/data/opencv_faces.json

For every image of DATA_DIR/faces68/val and DATA_DIR/photos it converts to grayscale,
equalises the histogram and runs CascadeClassifier.detectMultiScale with scale 1.1,
minNeighbors 3, minSize 30x30, for the alt, alt2, default and LBP frontal-face cascades.
It also records the sum and squared sum of the grayscale image so that a test can tell a JPEG decoder
difference from a detector difference.
"""
import json
import os
import sys

import cv2

CASCADES = {
    "alt": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt.xml",
    "alt2": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml",
    "default": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml",
    "lbp": "/usr/share/opencv4/lbpcascades/lbpcascade_frontalface_improved.xml",
}


def images(data):
    for folder in ("faces68/val", "photos"):
        for name in sorted(os.listdir(os.path.join(data, folder))):
            if name.lower().endswith((".jpg", ".jpeg", ".png")):
                yield f"{folder}/{name}"


def main():
    data = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "../../shared/data")
    cv2.setNumThreads(1)
    detectors = {k: cv2.CascadeClassifier(v) for k, v in CASCADES.items()}
    out = {
        "opencv": cv2.__version__,
        "params": {"scale_factor": 1.1, "min_neighbors": 3, "min_size": 30, "equalize": True},
        "images": {},
    }
    for rel in images(data):
        bgr = cv2.imread(os.path.join(data, rel))
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        eq = cv2.equalizeHist(gray)
        entry = {
            "width": int(gray.shape[1]),
            "height": int(gray.shape[0]),
            "gray_sum": int(gray.sum(dtype="int64")),
            "gray_sq_sum": int((gray.astype("int64") ** 2).sum()),
            "faces": {},
        }
        for k, det in detectors.items():
            boxes = det.detectMultiScale(eq, scaleFactor=1.1, minNeighbors=3, minSize=(30, 30))
            entry["faces"][k] = sorted([[int(v) for v in b] for b in boxes])
        out["images"][rel] = entry
    json.dump(out, sys.stdout, indent=None, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
