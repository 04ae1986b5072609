#!/usr/bin/env python3
"""Train the project's own small depth network on renders from `air depth-dataset`.

The network follows MiDaS's conventions, so that `air run`, `air sim --depth-model` and
`air depth-threshold` treat it exactly as they treat MiDaS v2.1 small:

- one float32 NCHW RGB input, 1x3x256x256, normalized with ImageNet's mean and standard
  deviation (vision::depth::preprocess);
- one single-channel output, 1x256x256: relative inverse depth, larger is nearer, with an
  unknown scale and shift;
- trained with MiDaS's scale-and-shift-invariant loss (Ranftl et al., "Towards Robust
  Monocular Depth Estimation", eq. 5-7: prediction and target each shifted by their median
  and scaled by their mean absolute deviation, then compared with a trimmed L1) plus its
  multi-scale gradient-matching term (eq. 11), untrimmed (the renderer's depth is exact).

The model is a small encoder-decoder (a U-Net with five stride-2 stages) that works at half
the input's resolution: the graph's first operation averages 2x2 pixels, the decoder's
last map is 64x64 and is upsampled bilinearly to 256x256, as MiDaS small's output is smooth
at that scale anyway.

Run it in the venv of its own (models/depth/setup-venv.sh); see models/depth/README.md.
"""

import argparse
import json
import math
import os
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def conv(cin, cout, stride=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class Down(nn.Module):
    """A stride-2 convolution, then one more at the new size."""

    def __init__(self, cin, cout):
        super().__init__()
        self.body = nn.Sequential(conv(cin, cout, 2), conv(cout, cout))

    def forward(self, x):
        return self.body(x)


class Up(nn.Module):
    """Upsample by two, join the skip, fuse with a 1x1 then a 3x3 convolution."""

    def __init__(self, cin, cskip, cout):
        super().__init__()
        self.fuse = nn.Sequential(
            nn.Conv2d(cin + cskip, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            conv(cout, cout),
        )

    def forward(self, x, skip):
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.fuse(torch.cat([x, skip], 1))


class TinyDepth(nn.Module):
    WIDTHS = (16, 32, 48, 80, 112)

    def __init__(self):
        super().__init__()
        w = self.WIDTHS
        self.d1 = Down(3, w[0])  # 128 -> 64
        self.d2 = Down(w[0], w[1])  # 32
        self.d3 = Down(w[1], w[2])  # 16
        self.d4 = Down(w[2], w[3])  # 8
        self.d5 = Down(w[3], w[4])  # 4
        self.u4 = Up(w[4], w[3], w[3])
        self.u3 = Up(w[3], w[2], w[2])
        self.u2 = Up(w[2], w[1], w[1])
        self.u1 = Up(w[1], w[0], w[0])
        self.head = nn.Sequential(conv(w[0], 8), nn.Conv2d(8, 1, 3, padding=1))

    def half(self, x):
        """The map at a quarter of the input's size (64x64 for 256x256), as trained."""
        x = F.avg_pool2d(x, 2)
        e1 = self.d1(x)
        e2 = self.d2(e1)
        e3 = self.d3(e2)
        e4 = self.d4(e3)
        e5 = self.d5(e4)
        y = self.u4(e5, e4)
        y = self.u3(y, e3)
        y = self.u2(y, e2)
        y = self.u1(y, e1)
        # Positive, as MiDaS's output is (a softplus rather than MiDaS's ReLU, so that no
        # pixel's gradient dies while the scale-and-shift-invariant loss leaves the shift
        # free), scaled to the range of MiDaS small's numbers (hundreds to a few thousand).
        return F.softplus(self.head(y)) * 100.0

    def forward(self, x):
        y = self.half(x)
        y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return y[:, 0]


def normalize_ssi(d, mask):
    """Per image: minus the median, over the mean absolute deviation (MiDaS eq. 6)."""
    n = d.shape[0]
    flat = d.reshape(n, -1)
    m = mask.reshape(n, -1)
    out = []
    for i in range(n):
        v = flat[i][m[i]]
        t = v.median()
        s = (v - t).abs().mean().clamp_min(1e-6)
        out.append((flat[i] - t) / s)
    return torch.stack(out).reshape(d.shape)


def gradient_loss(pred, target, mask, scales=4):
    """MiDaS's multi-scale gradient matching (eq. 11) on the aligned maps."""
    total = 0.0
    for k in range(scales):
        step = 2**k
        p, t, m = pred[:, ::step, ::step], target[:, ::step, ::step], mask[:, ::step, ::step].float()
        r = (p - t) * m
        gx = (r[:, :, 1:] - r[:, :, :-1]).abs() * m[:, :, 1:] * m[:, :, :-1]
        gy = (r[:, 1:, :] - r[:, :-1, :]).abs() * m[:, 1:, :] * m[:, :-1, :]
        total = total + (gx.sum() + gy.sum()) / m.sum().clamp_min(1.0)
    return total


def ssi_loss(pred, target_inv, mask, trim=0.0, alpha=0.5):
    """Scale-and-shift-invariant L1 plus gradient matching. MiDaS trims the 20 % largest
    residuals against noisy ground truth; the renderer's depth is exact, and the pixels
    with the largest residuals are the near obstacles avoidance needs, so nothing is
    trimmed by default."""
    p = normalize_ssi(pred, mask)
    t = normalize_ssi(target_inv, mask)
    err = (p - t).abs()
    n = err.shape[0]
    losses = []
    for i in range(n):
        e = err[i][mask[i]]
        keep = max(1, int(math.ceil(e.numel() * (1.0 - trim))))
        losses.append(torch.topk(e, keep, largest=False).values.mean())
    return torch.stack(losses).mean() + alpha * gradient_loss(p, t, mask)


def floor_calibrated_loss(pred, target_inv, floor_inv, min_share=0.04, near_m=5.0):
    """What the flight does with the map, as a loss: each map is fitted to the floor's true
    inverse depth on the floor's pixels (`floor.npy`, the pixels `[avoidance.mask]
    floor_calibration` fits on in flight), by least squares, and the fitted map is then
    compared with the true inverse depth (1/m, L1) on every pixel nearer than `near_m`,
    where avoidance decides. The flight fits the map on the floor (raw = scale / z + shift)
    and divides; here the truth is fitted on the map (1/z = a raw + b), which needs no
    division and agrees with it when the floor is read right. The scale-and-shift-invariant
    loss alone lets a network read the floor nearly flat near a gate or a cylinder (its
    share of the image is small), and the flight's fit then amplifies everything else;
    this term is large exactly there. Images with less than `min_share` floor are left out,
    as the flight leaves them uncalibrated."""
    n = pred.shape[0]
    losses = []
    for i in range(n):
        f = floor_inv[i] > 0
        if f.float().mean() < min_share:
            continue
        x, y = pred[i][f], floor_inv[i][f]
        mx, my = x.mean(), y.mean()
        vx = ((x - mx) ** 2).mean().clamp_min(1e-6)
        a = ((x - mx) * (y - my)).mean() / vx
        b = my - a * mx
        near = target_inv[i] > 1.0 / near_m
        if near.any():
            losses.append(((a * pred[i][near] + b) - target_inv[i][near]).abs().mean())
    if not losses:
        return pred.sum() * 0.0
    return torch.stack(losses).mean()


def load(folder):
    rgb = np.load(os.path.join(folder, "rgb.npy"), mmap_mode="r")
    depth = np.load(os.path.join(folder, "depth.npy"), mmap_mode="r")
    path = os.path.join(folder, "floor.npy")
    floor = np.load(path, mmap_mode="r") if os.path.exists(path) else None
    return rgb, depth, floor


def batch_of(rgb, depth, idx, augment, rng, floor=None):
    x = torch.from_numpy(np.ascontiguousarray(rgb[idx])).permute(0, 3, 1, 2).float() / 255.0
    z = torch.from_numpy(np.ascontiguousarray(depth[idx])).float()
    f = torch.from_numpy(np.ascontiguousarray(floor[idx])).float() if floor is not None else torch.zeros_like(z)
    if augment:
        n = x.shape[0]
        # Light and contrast the renderer's families do not have.
        gain = torch.from_numpy(rng.uniform(0.7, 1.3, (n, 1, 1, 1))).float()
        tint = torch.from_numpy(rng.uniform(0.9, 1.1, (n, 3, 1, 1))).float()
        x = (x * gain * tint).clamp(0, 1)
        flip = rng.random(n) < 0.5
        if flip.any():
            k = torch.from_numpy(np.nonzero(flip)[0])
            x[k] = x[k].flip(-1)
            z[k] = z[k].flip(-1)
            f[k] = f[k].flip(-1)
    x = (x - MEAN) / STD
    return x, z, f


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a folder written by `air depth-dataset`")
    ap.add_argument("--out", required=True, help="where the checkpoint (model.pt) and log go")
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=55.0, help="stop after this long, whatever the epoch")
    ap.add_argument(
        "--floor-weight",
        type=float,
        default=1.0,
        help="weight of the floor-calibrated loss (floor_calibrated_loss; needs the set's floor.npy; 0: the scale-and-shift-invariant loss alone)",
    )
    ap.add_argument(
        "--stop-after",
        type=int,
        help="stop after this many epochs of the --epochs schedule (the learning rate is then not annealed to its end)",
    )
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    rgb, depth, floor = load(a.data)
    if a.floor_weight > 0 and floor is None:
        raise SystemExit(f"{a.data}/floor.npy is missing: render the set again with air depth-dataset, or pass --floor-weight 0")
    n = rgb.shape[0]
    model = TinyDepth()
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    steps = a.epochs * (n // a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.15)
    os.makedirs(a.out, exist_ok=True)
    log = open(os.path.join(a.out, "train.log"), "w")
    say = lambda s: (print(s, flush=True), log.write(s + "\n"), log.flush())
    say(
        f"{n} samples from {a.data}, {params} parameters, {a.epochs} epochs of {n // a.batch} steps, seed {a.seed}, floor weight {a.floor_weight}"
    )
    start = time.time()
    step = 0
    for epoch in range(a.epochs):
        model.train()
        order = rng.permutation(n)
        total, count = 0.0, 0
        for b in range(n // a.batch):
            idx = np.sort(order[b * a.batch : (b + 1) * a.batch])
            x, z, f = batch_of(rgb, depth, idx, True, rng, floor)
            target = 1.0 / z.clamp(0.1, 100.0)
            mask = torch.ones_like(target, dtype=torch.bool)
            pred = model.half(x)[:, 0]
            pred = F.interpolate(pred[:, None], size=target.shape[-2:], mode="bilinear", align_corners=False)[:, 0]
            loss = ssi_loss(pred, target, mask)
            if a.floor_weight > 0:
                loss = loss + a.floor_weight * floor_calibrated_loss(pred, target, f)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step < steps - 1:
                sched.step()
            step += 1
            total += loss.item()
            count += 1
            if b % 50 == 0:
                say(f"epoch {epoch + 1} step {b}/{n // a.batch} loss {total / count:.4f} ({(time.time() - start) / 60:.1f} min)")
        say(f"epoch {epoch + 1} done: mean loss {total / count:.4f} ({(time.time() - start) / 60:.1f} min)")
        torch.save(model.state_dict(), os.path.join(a.out, "model.pt"))
        if a.stop_after and epoch + 1 >= a.stop_after:
            say(f"stopping after {epoch + 1} epochs of the {a.epochs}-epoch schedule (--stop-after)")
            break
        if (time.time() - start) / 60 > a.minutes:
            say(f"stopping after {epoch + 1} epochs: past --minutes {a.minutes}")
            break
    meta = {
        "samples": int(n),
        "parameters": int(params),
        "epochs_run": epoch + 1,
        "epochs_scheduled": a.epochs,
        "batch": a.batch,
        "lr": a.lr,
        "seed": a.seed,
        "floor_weight": a.floor_weight,
        "minutes": round((time.time() - start) / 60, 1),
        "torch": torch.__version__,
    }
    with open(os.path.join(a.out, "train.json"), "w") as f:
        json.dump(meta, f, indent=2)
    say(json.dumps(meta))


if __name__ == "__main__":
    main()
