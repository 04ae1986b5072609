#!/usr/bin/env python3
"""The model card's figures: accuracy of an ONNX depth model on renders it was not trained on.

For each image the prediction (relative inverse depth) is aligned to the true inverse depth
by least squares in scale and shift (the paper's eq. 10, as MiDaS is evaluated), turned back
into depth (clamped to 0.1-100 m), and compared with the true depth:

- AbsRel = mean(|z_pred - z| / z);
- delta < 1.25 = share of pixels with max(z_pred / z, z / z_pred) < 1.25;

over all pixels and per distance band; and, where the set has the floor's pixels
(`floor.npy`), the map calibrated on the floor as the flight calibrates it, on the pixels
off the floor nearer than 3 m (what avoidance reads). Timing is bare ONNX Runtime (Python) on 1 and 2
threads, median of 50 runs; `cargo bench -p lab --features opencv,onnx --bench perception -- tiny_depth` measures
the same models through air's own path in the same run as bare ONNX Runtime from Rust.

    evaluate.py MODEL.onnx DATASET_DIR [DATASET_DIR ...] [--json OUT]
"""

import argparse
import json
import os
import time

import numpy as np
import onnxruntime as ort

MEAN = np.array([0.485, 0.456, 0.406], np.float32).reshape(1, 3, 1, 1)
STD = np.array([0.229, 0.224, 0.225], np.float32).reshape(1, 3, 1, 1)
BANDS = [(0.0, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, 1e9)]


def session(model, threads):
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    o.inter_op_num_threads = 1
    return ort.InferenceSession(model, o, providers=["CPUExecutionProvider"])


def aligned_depth(pred, z):
    """Least-squares scale and shift of `pred` onto 1/z, then back to depth."""
    target = 1.0 / z
    a = np.stack([pred.ravel(), np.ones(pred.size)], 1)
    (s, t), *_ = np.linalg.lstsq(a, target.ravel(), rcond=None)
    inv = np.clip(s * pred + t, 1.0 / 100.0, 1.0 / 0.1)
    return 1.0 / inv


def floor_calibrated_depth(pred, floor_inv, min_share=0.04):
    """As the flight calibrates a map (`[avoidance.mask] floor_calibration`): the line
    raw = scale / z + shift fitted on the floor's pixels, then inverted; None where the
    floor is too little or the fit is not inverse depth. The pixels are the floor's true
    ones (`floor.npy`), so nothing stands on them, and a least-squares fit trimmed three
    times at 2.5 median absolute residuals does; in flight the floor's pixels come from the
    geometry alone and common::avoidance::FloorView::fit starts from their lower envelope,
    because obstacles hide part of them."""
    f = floor_inv > 0
    if f.mean() < min_share:
        return None
    x, y = floor_inv[f], pred[f]
    keep = np.ones(x.size, bool)
    for k in range(4):
        if keep.sum() < 8:
            return None
        s, t = np.polyfit(x[keep], y[keep], 1)
        if k < 3:
            r = np.abs(y - (s * x + t))
            keep = r <= 2.5 * max(np.median(r[keep]), 1e-9)
    if not s > 0:
        return None
    inv = np.clip((pred - t) / s, 1.0 / 100.0, 1.0 / 0.1)
    return 1.0 / inv


def evaluate(sess, folder):
    rgb = np.load(os.path.join(folder, "rgb.npy"), mmap_mode="r")
    depth = np.load(os.path.join(folder, "depth.npy"), mmap_mode="r")
    floor_path = os.path.join(folder, "floor.npy")
    floor = np.load(floor_path, mmap_mode="r") if os.path.exists(floor_path) else None
    name = sess.get_inputs()[0].name
    sums = {"all": [0.0, 0.0, 0]}
    for band in BANDS:
        sums[band] = [0.0, 0.0, 0]
    # Floor-calibrated, what avoidance reads: pixels off the floor nearer than 3 m.
    cal = {"images": 0, "calibrated": 0, "abs_rel": 0.0, "delta_1_25": 0.0, "pixels": 0}
    for i in range(rgb.shape[0]):
        x = (rgb[i : i + 1].astype(np.float32).transpose(0, 3, 1, 2) / 255.0 - MEAN) / STD
        y = sess.run(None, {name: x})[0].reshape(256, 256).astype(np.float64)
        z = depth[i].astype(np.float64)
        # The prediction at the depth's size (mean of 2x2 pixels).
        h, w = z.shape
        f = y.shape[0] // h
        y = y.reshape(h, f, w, f).mean(axis=(1, 3))
        zp = aligned_depth(y, z)
        rel = np.abs(zp - z) / z
        good = np.maximum(zp / z, z / zp) < 1.25
        for key, sel in [("all", np.ones_like(z, bool))] + [(b, (z >= b[0]) & (z < b[1])) for b in BANDS]:
            s = sums[key]
            s[0] += rel[sel].sum()
            s[1] += good[sel].sum()
            s[2] += sel.sum()
        if floor is not None:
            fl = floor[i].astype(np.float64)
            cal["images"] += 1
            zc = floor_calibrated_depth(y, fl)
            if zc is not None:
                cal["calibrated"] += 1
                sel = (fl == 0) & (z < 3.0)
                cal["abs_rel"] += (np.abs(zc - z) / z)[sel].sum()
                cal["delta_1_25"] += (np.maximum(zc / z, z / zc) < 1.25)[sel].sum()
                cal["pixels"] += int(sel.sum())
    out = {}
    for key, (r, g, n) in sums.items():
        label = key if key == "all" else (f"{key[0]:g}-{key[1]:g} m" if key[1] < 1e8 else f">{key[0]:g} m")
        out[label] = {"abs_rel": r / max(n, 1), "delta_1_25": g / max(n, 1), "pixels": int(n)}
    out["images"] = int(rgb.shape[0])
    if floor is not None:
        n = max(cal["pixels"], 1)
        out["floor-calibrated, off the floor, < 3 m"] = {
            "abs_rel": cal["abs_rel"] / n,
            "delta_1_25": cal["delta_1_25"] / n,
            "pixels": cal["pixels"],
            "images_calibrated": cal["calibrated"],
            "images": cal["images"],
        }
    return out


def timing(model, threads, runs=50):
    sess = session(model, threads)
    name = sess.get_inputs()[0].name
    x = np.random.default_rng(1).standard_normal((1, 3, 256, 256)).astype(np.float32)
    for _ in range(5):
        sess.run(None, {name: x})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {name: x})
        times.append((time.perf_counter() - t) * 1000.0)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model")
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--no-timing", action="store_true", help="accuracy only (timing wants an idle machine)")
    a = ap.parse_args()
    sess = session(a.model, 2)
    result = {"model": os.path.basename(a.model), "onnxruntime": ort.__version__, "datasets": {}}
    for d in a.datasets:
        result["datasets"][os.path.basename(os.path.normpath(d))] = evaluate(sess, d)
    if not a.no_timing:
        result["bare_ms_median"] = {f"{t}_thread{'s' if t > 1 else ''}": timing(a.model, t) for t in (1, 2)}
    text = json.dumps(result, indent=2)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
