#!/usr/bin/env python3
"""Full-size figures: the default in-between drawn at the source's own size
(`chad interpolate --size source`) against the same in-between at 256² (`--res 256`) scaled up
bicubically, both scored by PSNR against the real frames at full size, on held-out gaps of a
clip; and the time per in-between at several sizes. No model is needed (the straight-line
default warp draws from the video alone). Outside CI: needs `pip install pillow numpy`.

    cargo build --release
    python3 benches/full_size.py $DEV/body_lunge_pose2sim.mp4 0,200,1080
    SIZES=source,720x1280 ONLY_TIME=1 python3 benches/full_size.py $DEV/body_lunge_pose2sim.mp4 0,0,1080x1920

The real frames are every source frame as a key at full size (`--keys 0@0,1@1,…`), decoded by
chad itself, so both rows see the same decoder and colour conversion.
"""
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from PIL import Image

CHAD = os.environ.get("CHAD", "target/release/chad")
VIDEO, CROP = sys.argv[1], sys.argv[2]
FRAMES = int(sys.argv[3]) if len(sys.argv) > 3 else 100
WORK = tempfile.mkdtemp(prefix="chad-full-size-")


def chad(*args):
    r = subprocess.run([CHAD, "interpolate", "--video", VIDEO, "--crop", CROP, *args], capture_output=True, text=True)
    if r.returncode:
        sys.exit(r.stderr)


def load(folder, i, size=None):
    im = Image.open(os.path.join(folder, f"frame_{i:04d}.png"))
    return np.asarray(im.resize(size, Image.BICUBIC) if size else im, dtype=np.float64)


def psnr(a, b):
    return 10 * np.log10(255**2 / np.mean((a - b) ** 2))


real = os.path.join(WORK, "real")
if not os.environ.get("ONLY_TIME"):
    chad("--keys", ",".join(f"{i}@{i}" for i in range(FRAMES)), "--size", "source", "--out", real)
    side = Image.open(os.path.join(real, "frame_0001.png")).size
    for gap in (4, 8, 16):
        diffs, full_db, low_db = [], [], []
        for a in range(4, FRAMES - gap, 12 if gap < 16 else 16):
            full, low = os.path.join(WORK, "full"), os.path.join(WORK, "low")
            for d in (full, low):
                shutil.rmtree(d, ignore_errors=True)
            chad("--from", str(a), "--to", str(a + gap), "--frames", str(gap - 1), "--size", "source", "--out", full)
            chad("--from", str(a), "--to", str(a + gap), "--frames", str(gap - 1), "--res", "256", "--out", low)
            f = np.mean([psnr(load(full, j), load(real, a + j + 1)) for j in range(1, gap)])
            l = np.mean([psnr(load(low, j, side), load(real, a + j + 1)) for j in range(1, gap)])
            full_db.append(f)
            low_db.append(l)
            diffs.append(f - l)
        d = np.array(diffs)
        print(
            f"gap {gap}: full size {np.mean(full_db):.2f} dB, 256² scaled up {np.mean(low_db):.2f} dB, "
            f"difference {d.mean():+.2f} ± {d.std(ddof=1) / np.sqrt(len(d)):.2f} dB ({(d > 0).sum()}/{len(d)})"
        )


def seconds(size, n):
    t0 = time.perf_counter()
    chad("--from", "10", "--to", "30", "--frames", str(n), "--size", size, "--out", os.path.join(WORK, f"t{size}_{n}"))
    return time.perf_counter() - t0


for size in os.environ.get("SIZES", "source,720,256").split(","):
    per = sorted((seconds(size, 17) - seconds(size, 1)) / 16 * 1000 for _ in range(3))
    print(f"--size {size}: {per[1]:.0f} ms per in-between (runs {', '.join(f'{p:.0f}' for p in per)})")
shutil.rmtree(WORK)
