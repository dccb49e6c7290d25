#!/usr/bin/env python3
"""The same decoder and warp loss as `chad bench step`, in PyTorch, on the same CPU.

Not part of CI (PyTorch is large). Usage:

    python3 -m venv /tmp/torchenv && /tmp/torchenv/bin/pip install torch
    /tmp/torchenv/bin/python benches/torch_step.py --res 128
    cargo run --release -- bench step --res 128

Network (src/model/decoder.rs): Linear(|Z| -> 128*4*4), LeakyReLU(0.2); three blocks of
(bilinear x2 upsample, 3x3 conv, LeakyReLU(0.2)) with channels 128 -> 64 -> 32 -> 16; a 3x3
conv to 2 channels times res/16; bilinear upsample (half-pixel, edge-clamped) to res x res.
Loss (src/model/train/loss.rs): mean of the pairwise, summed-from-first and composed L1
reconstructions, with the warp D(f, u)(p) = f(p + u(p)) sampled bilinearly with clamped
borders (grid_sample, align_corners=True, padding_mode='border'); plus the default training's
flow distillation (src/model/train/distill.rs, weight 0.5) on the 32^2 steps.
"""
import argparse
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class Decoder(nn.Module):
    def __init__(self, z_dim=200, res=128, channels=(128, 64, 32, 16), base=4):
        super().__init__()
        self.res, self.base, self.c0 = res, base, channels[0]
        self.fc = nn.Linear(z_dim, channels[0] * base * base)
        self.ups = nn.ModuleList(nn.Conv2d(a, b, 3, padding=1) for a, b in zip(channels[:-1], channels[1:]))
        self.out = nn.Conv2d(channels[-1], 2, 3, padding=1)
        self.scale = res / 16.0

    def forward(self, z):
        h = F.leaky_relu(self.fc(z).view(z.shape[0], self.c0, self.base, self.base), 0.2)
        for conv in self.ups:
            h = F.leaky_relu(conv(F.interpolate(h, scale_factor=2, mode="bilinear", align_corners=False)), 0.2)
        low = self.out(h) * self.scale
        return low, F.interpolate(low, size=(self.res, self.res), mode="bilinear", align_corners=False)


def warp(img, field):
    b = max(img.shape[0], field.shape[0])
    _, _, h, w = field.shape
    ys, xs = torch.meshgrid(torch.arange(h, dtype=field.dtype), torch.arange(w, dtype=field.dtype), indexing="ij")
    px = (xs + field[:, 0]) / (w - 1) * 2 - 1
    py = (ys + field[:, 1]) / (h - 1) * 2 - 1
    grid = torch.stack([px, py], dim=-1).expand(b, h, w, 2)
    return F.grid_sample(img.expand(b, *img.shape[1:]), grid, mode="bilinear", padding_mode="border", align_corners=True)


def warp_loss(frames, fields):
    n = frames.shape[0]
    prev, nxt = frames[:-1], frames[1:]
    steps = fields[1:] - fields[:-1]
    pairwise = (warp(prev, steps) - nxt).abs().mean()
    summed = (warp(frames[:1], fields[1:] - fields[:1]) - nxt).abs().mean()
    g, comp = frames[:1], []
    for i in range(n - 1):
        g = warp(g, steps[i : i + 1])
        comp.append(g)
    composed = (torch.cat(comp) - nxt).abs().mean()
    return (pairwise + summed + composed) / 3


def distill_loss(low, targets, trust, eps=1e-3):
    """src/model/train/distill.rs: robust L1 of the learned steps against DIS flow targets."""
    steps = low[1:] - low[:-1]
    robust = ((steps - targets) ** 2 + eps * eps).sqrt()
    return (robust * trust).sum() / (trust.sum() * 2 + 1e-6)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    dec = Decoder(res=a.res)
    z = torch.randn(32, 200)
    frames = torch.rand(32, 3, a.res, a.res)
    targets = torch.randn(31, 2, 32, 32)
    trust = (torch.rand(31, 1, 32, 32) > 0.3).float()
    fwd, bwd = [], []
    for rep in range(a.reps + 1):
        t0 = time.perf_counter()
        low, fields = dec(z)
        loss = warp_loss(frames, fields) + 0.5 * distill_loss(low, targets, trust)
        loss.item()
        t1 = time.perf_counter()
        loss.backward()
        t2 = time.perf_counter()
        dec.zero_grad()
        if rep:
            fwd.append((t1 - t0) * 1e3)
            bwd.append((t2 - t1) * 1e3)
    tot = sorted(f + b for f, b in zip(fwd, bwd))
    med = lambda v: sorted(v)[len(v) // 2]
    print(f"PyTorch {torch.__version__}, {a.threads} threads, batch 32, {a.res}^2")
    print(f"forward (decoder + loss)     median {med(fwd):9.1f} ms   min {min(fwd):9.1f} ms")
    print(f"backward                     median {med(bwd):9.1f} ms   min {min(bwd):9.1f} ms")
    print(f"step (excl. Adam update)     median {med(tot):9.1f} ms   min {min(tot):9.1f} ms")


if __name__ == "__main__":
    main()
