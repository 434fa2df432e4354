#!/usr/bin/python3
"""Times our detector against OpenCV's on the same images, single-threaded both.

    /usr/bin/python3 tools/detect_bench.py [--repeat 3] [DATA_DIR]

Needs Debian's python3-opencv and a release build (`cargo build --release`). For every
cascade it runs OpenCV's detectMultiScale (scale 1.1, minNeighbors 3, minSize 30,
equalised input) and `facemirror detect --threads 1` over faces68/val and photos,
takes each image's fastest of the repeats (the detection call alone, decoding and
equalisation excluded for both), and prints the median per image and the ratio.
"""
import json
import os
import statistics
import subprocess
import sys
import time

import cv2

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
CASCADES = {
    "alt": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt.xml",
    "alt2": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml",
    "default": "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml",
    "lbp": "/usr/share/opencv4/lbpcascades/lbpcascade_frontalface_improved.xml",
}


def main():
    args = sys.argv[1:]
    repeat = 3
    if "--repeat" in args:
        i = args.index("--repeat")
        repeat = int(args[i + 1])
        del args[i : i + 2]
    data = args[0] if args else os.path.join(ROOT, "../shared/data")
    images = []
    for folder in ("faces68/val", "photos"):
        d = os.path.join(data, folder)
        images += [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".jpg")]
    cv2.setNumThreads(1)
    prepared = [cv2.equalizeHist(cv2.cvtColor(cv2.imread(p), cv2.COLOR_BGR2GRAY)) for p in images]
    exe = os.path.join(ROOT, "target/release/facemirror")
    print(f"{len(images)} images, best of {repeat} per image, single-threaded")
    print(f"{'cascade':<8} {'OpenCV ms':>10} {'ours ms':>10} {'ratio':>7}")
    for name, path in CASCADES.items():
        det = cv2.CascadeClassifier(path)
        theirs = [float("inf")] * len(images)
        ours = [float("inf")] * len(images)
        for _ in range(repeat):
            for i, img in enumerate(prepared):
                t = time.perf_counter()
                det.detectMultiScale(img, scaleFactor=1.1, minNeighbors=3, minSize=(30, 30))
                theirs[i] = min(theirs[i], (time.perf_counter() - t) * 1e3)
            out = subprocess.run([exe, "detect", "--threads", "1", "--cascade", name] + images,
                                 check=True, capture_output=True, text=True).stdout
            for i, line in enumerate(out.splitlines()):
                ours[i] = min(ours[i], json.loads(line)["ms"])
        a, b = statistics.median(theirs), statistics.median(ours)
        print(f"{name:<8} {a:>10.2f} {b:>10.2f} {b / a:>7.2f}")


if __name__ == "__main__":
    main()
