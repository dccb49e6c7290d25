#!/usr/bin/env python3
"""Detail transfer at the output size against the warp at that size and against
detail transfer at the model's size scaled up bicubically, all scored by PSNR against the real
frames at full size, on the held-out gaps of a model trained with `--holdout-gaps` (their inner
frames were never seen, so no candidate is the answer). Outside CI: needs `pip install pillow
numpy`.

    cargo build --release
    chad train --video LUNGE --crop 0,0,1080x1920 --res 128 --seed 1 \\
        --holdout-gaps 10:18,25:33,40:48,55:63,70:78,85:93 --out lunge_ho.chad
    python3 benches/detail_size.py lunge_ho.chad 10:18,25:33,40:48,55:63,70:78,85:93

Gaps are training-frame indices, which are the source frame numbers on a clip without held
frames (the lunge). Per gap: mean PSNR over its in-betweens; the pairs are mean ± s.e. of the
per-gap difference, and the gaps where the first is better.
"""
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

CHAD = os.environ.get("CHAD", "target/release/chad")
MODEL, GAPS = sys.argv[1], [tuple(map(int, g.split(":"))) for g in sys.argv[2].split(",")]
WORK = tempfile.mkdtemp(prefix="chad-detail-size-")


def chad(out, *args):
    r = subprocess.run([CHAD, "interpolate", "--model", MODEL, "--out", out, *args], capture_output=True, text=True)
    if r.returncode:
        sys.exit(r.stderr)


def frames(folder):
    names = sorted(f for f in os.listdir(folder) if f.endswith(".png"))
    return [np.asarray(Image.open(os.path.join(folder, n)), dtype=np.float64) for n in names]


def psnr(a, b):
    return 10 * np.log10(255.0**2 / np.mean((a - b) ** 2))


rows = {"detail at size": [], "warp at size": [], "detail at 128², scaled up": []}
for a, b in GAPS:
    d = os.path.join(WORK, f"{a}_{b}")
    n = b - a - 1
    keys = ",".join(f"{f}@{f - a}" for f in range(a, b + 1))
    chad(d + "/real", "--keys", keys, "--size", "source", "--path", "linear")
    real = frames(d + "/real")[1:-1]
    span = ["--from", str(a), "--to", str(b), "--frames", str(n), "--path", "linear"]
    chad(d + "/detail", *span, "--method", "detail", "--size", "source")
    chad(d + "/warp", *span, "--method", "warp", "--size", "source")
    chad(d + "/small", *span, "--method", "detail")
    size = (real[0].shape[1], real[0].shape[0])
    up = [np.asarray(Image.fromarray(f.astype(np.uint8)).resize(size, Image.BICUBIC), dtype=np.float64) for f in frames(d + "/small")]
    for name, got in [("detail at size", frames(d + "/detail")), ("warp at size", frames(d + "/warp")), ("detail at 128², scaled up", up)]:
        rows[name].append(np.mean([psnr(g, r) for g, r in zip(got, real)]))

for name, v in rows.items():
    print(f"{name}: {np.mean(v):.2f} dB (per gap: {', '.join(f'{x:.2f}' for x in v)})")
for other in ["warp at size", "detail at 128², scaled up"]:
    diff = np.array(rows["detail at size"]) - np.array(rows[other])
    se = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    print(f"detail at size − {other}: {diff.mean():+.2f} ± {se:.2f} dB ({(diff > 0).sum()}/{len(diff)})")
