#!/usr/bin/env python3
"""OpenCV's DIS optical flow (medium preset) on the frame pairs that `chad bench flow` writes,
timed the same way (median of one-direction flows, grey images), for the side-by-side figure
against OpenCV. Outside CI: needs `pip install opencv-python-headless numpy`.

    chad bench flow --res 128 --pairs-out /tmp/pairs128 && python3 benches/opencv_flow.py /tmp/pairs128

`chad bench flow` times its default parameters and OpenCV's medium ones (`FlowParams::opencv_medium`);
the second is the like-for-like figure. CV_THREADS=1 times OpenCV on one thread (default 2).
"""
import glob
import os
import statistics
import sys
import time

import cv2

cv2.setNumThreads(int(os.environ.get("CV_THREADS", "2")))


def main(folder: str, reps: int = 5) -> None:
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    times = []
    for a_path in sorted(glob.glob(os.path.join(folder, "a_*.png"))):
        b_path = a_path.replace("a_", "b_")
        a = cv2.cvtColor(cv2.imread(a_path), cv2.COLOR_BGR2GRAY)
        b = cv2.cvtColor(cv2.imread(b_path), cv2.COLOR_BGR2GRAY)
        dis.calc(b, a, None)  # warm-up
        for _ in range(reps):
            t0 = time.perf_counter()
            dis.calc(b, a, None)
            times.append((time.perf_counter() - t0) * 1e3)
    if not times:
        sys.exit(f"no a_*.png / b_*.png pairs in {folder}: run `chad bench flow --pairs-out {folder}` first")
    print(f"OpenCV DIS medium, {len(times)} flows of {a.shape[1]}x{a.shape[0]}: median {statistics.median(times):.2f} ms, min {min(times):.2f} ms")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/chad-flow-pairs-128")
