#!/usr/bin/env python3
"""γ (or detail onto γ) at the footage's own size against the same in-betweens drawn at the
model's size and scaled up bicubically (what an artist had before: export at the model's size,
then scale), both scored by PSNR against the real frames at full size, on a model's held-out
gaps. Paired per gap: mean ± s.e. of full size − scaled up, and the gaps where full size is
better. Needs only ffmpeg (no numpy):

    cargo build --release
    python3 benches/gan_full_size.py MODEL 100:108,150:166,200:232 [gan|detail]

MODEL must have γ (`chad train --gan`); the gaps are its held-out ones (`chad info MODEL`).
The real frames are every source frame as a key at full size (`--keys a@0,a+1@1,…`), decoded by
chad itself, so all rows see the same decoder and colour conversion.
"""
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile

CHAD = os.environ.get("CHAD", "target/release/chad")
MODEL = sys.argv[1]
GAPS = [tuple(map(int, g.split(":"))) for g in sys.argv[2].split(",")]
METHOD = sys.argv[3] if len(sys.argv) > 3 else "gan"
WORK = tempfile.mkdtemp(prefix="chad-gan-full-size-")
EXTRA = ["--method", METHOD, "--path", "linear"] + (["--structure", "gan"] if METHOD == "detail" else [])


def chad(*args):
    r = subprocess.run([CHAD, "interpolate", "--model", MODEL, *args], capture_output=True, text=True)
    if r.returncode:
        sys.exit(r.stderr)


def rgb(png, size=None):
    scale = ["-vf", f"scale={size[0]}:{size[1]}:flags=bicubic"] if size else []
    cmd = ["ffmpeg", "-loglevel", "error", "-i", png, *scale, "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    return subprocess.run(cmd, capture_output=True, check=True).stdout


def dims(png):
    with open(png, "rb") as f:
        return struct.unpack(">II", f.read(24)[16:24])


def psnr(a, b):
    se = sum((x - y) * (x - y) for x, y in zip(a, b))
    return 10 * math.log10(255 * 255 * len(a) / max(se, 1e-9))


rows = []
for a, b in GAPS:
    n = b - a - 1
    real, full, low = (os.path.join(WORK, d) for d in ("real", "full", "low"))
    for d in (real, full, low):
        shutil.rmtree(d, ignore_errors=True)
    chad("--keys", ",".join(f"{i}@{i - a}" for i in range(a, b + 1)), "--size", "source", "--out", real)
    chad("--from", str(a), "--to", str(b), "--frames", str(n), "--size", "source", "--out", full, *EXTRA)
    chad("--from", str(a), "--to", str(b), "--frames", str(n), "--size", "model", "--out", low, *EXTRA)
    side = dims(os.path.join(real, "frame_0001.png"))
    f = l = 0.0
    for j in range(1, n + 1):
        truth = rgb(os.path.join(real, f"frame_{j + 1:04d}.png"))
        f += psnr(rgb(os.path.join(full, f"frame_{j:04d}.png")), truth) / n
        l += psnr(rgb(os.path.join(low, f"frame_{j:04d}.png"), side), truth) / n
    rows.append((b - a, f, l))
    print(f"{a}:{b} ({side[0]}×{side[1]}): full size {f:.2f} dB, scaled up {l:.2f} dB, {f - l:+.2f}", flush=True)

for gap in sorted({r[0] for r in rows}):
    d = [r[1] - r[2] for r in rows if r[0] == gap]
    m = sum(d) / len(d)
    se = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d)) if len(d) > 1 else 0.0
    full = sum(r[1] for r in rows if r[0] == gap) / len(d)
    low = sum(r[2] for r in rows if r[0] == gap) / len(d)
    print(f"gap {gap}: {full:.2f} against {low:.2f} dB: {m:+.2f} ± {se:.2f} ({sum(x > 0 for x in d)}/{len(d)})")
shutil.rmtree(WORK, ignore_errors=True)
