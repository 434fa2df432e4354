#!/usr/bin/env python3
"""Gaze of a `facemirror track --json` run against MediaPipe's irises.

    facemirror track --input ../shared/data/video/talking_cap12.mp4 --json --out run.jsonl
    python3 tools/gaze_eval.py run.jsonl assets/reference/talking_cap12.mediapipe.jsonl

Prints, over the frames both tracked (from --skip on: the calibration's first frames
use a typical resting gaze): the median iris-centre distance to MediaPipe's (over its
eye-corner distance), and the correlation of the eyes' mean yaw and pitch in the head
with MediaPipe's iris offset from its eye corners (image right, image up). Needs only
the standard library.
"""
import argparse
import json
import math
import statistics


def pearson(a, b):
    ma, mb = statistics.fmean(a), statistics.fmean(b)
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b))
    va = sum((x - ma) ** 2 for x in a)
    vb = sum((y - mb) ** 2 for y in b)
    return cov / math.sqrt(va * vb)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("reference")
    ap.add_argument("--skip", type=int, default=100)
    a = ap.parse_args()
    ref = [json.loads(l) for l in open(a.reference)]
    errors, yaw, pitch, off_x, off_y, ms = [], [], [], [], [], []
    for line in open(a.run):
        r = json.loads(line)
        if r["frame"] < a.skip or not r["success"] or r["frame"] >= len(ref):
            continue
        faces = ref[r["frame"]]["faces"]
        eyes = (r.get("gaze") or {}).get("eyes") or [None, None]
        if not faces:
            continue
        f = faces[0]
        c, iris = f["corners"], f["iris"]
        d = math.dist(c[0], c[3])
        for k, e in enumerate(eyes):
            if e is not None:
                errors.append(math.dist(e["iris"], iris[k]) / d)
        if eyes[0] is None or eyes[1] is None:
            continue
        ms.append(r["ms"]["gaze"])
        yaw.append((eyes[0]["yaw"] + eyes[1]["yaw"]) / 2)
        pitch.append((eyes[0]["pitch"] + eyes[1]["pitch"]) / 2)
        mid = [[(c[0][i] + c[1][i]) / 2, (c[2][i] + c[3][i]) / 2] for i in range(2)]
        off_x.append((iris[0][0] - mid[0][0] + iris[1][0] - mid[0][1]) / 2 / d)
        off_y.append(-(iris[0][1] - mid[1][0] + iris[1][1] - mid[1][1]) / 2 / d)
    print(f"frames {len(yaw)}, irises {len(errors)}")
    print(f"iris error median {statistics.median(errors):.4f} of the eye-corner distance")
    print(f"yaw r {pearson(yaw, off_x):.3f}, pitch r {pearson(pitch, off_y):.3f}")
    print(f"MediaPipe's offset std x {statistics.pstdev(off_x):.4f}, y {statistics.pstdev(off_y):.4f}")
    print(f"gaze ms median {statistics.median(ms):.3f}")


if __name__ == "__main__":
    main()
