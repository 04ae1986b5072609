#!/usr/bin/env python3
"""Export a trained checkpoint to ONNX (float32) and an INT8-quantized copy.

The float model has MiDaS small's signature (input `image`, 1x3x256x256 float32, ImageNet
normalization; output `depth`, 1x256x256 float32 relative inverse depth). The INT8 model is
ONNX Runtime's static quantization (QDQ, per-channel weights, activations calibrated on
renders from the training set), the compression the paper names as future work.
"""

import argparse
import hashlib
import os

import numpy as np
import onnx
import torch

import train as T


class Calibration:
    """ONNX Runtime's CalibrationDataReader over a few training images."""

    def __init__(self, folder, count, name):
        rgb, depth, _ = T.load(folder)
        idx = np.linspace(0, rgb.shape[0] - 1, count).astype(int)
        x, _, _ = T.batch_of(rgb, depth, idx, False, None)
        self.items = [{name: x[i : i + 1].numpy()} for i in range(count)]

    def get_next(self):
        return self.items.pop() if self.items else None


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--checkpoint", required=True, help="model.pt from train.py")
    ap.add_argument("--out", required=True, help="the float ONNX file to write")
    ap.add_argument("--int8", help="also write the INT8-quantized model here")
    ap.add_argument("--calibration", help="a dataset folder whose images calibrate the INT8 model")
    a = ap.parse_args()
    model = T.TinyDepth()
    model.load_state_dict(torch.load(a.checkpoint, map_location="cpu"))
    model.eval()
    dummy = torch.zeros(1, 3, 256, 256)
    torch.onnx.export(
        model,
        (dummy,),
        a.out,
        input_names=["image"],
        output_names=["depth"],
        opset_version=17,
        dynamo=False,
    )
    onnx.checker.check_model(onnx.load(a.out))
    print(f"wrote {a.out} ({os.path.getsize(a.out) / 1e6:.2f} MB, sha256 {sha256(a.out)})")
    if a.int8:
        from onnxruntime.quantization import QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process

        if not a.calibration:
            raise SystemExit("--int8 needs --calibration DATASET_FOLDER")
        pre = a.int8 + ".pre.onnx"
        quant_pre_process(a.out, pre)
        quantize_static(
            pre,
            a.int8,
            Calibration(a.calibration, 64, "image"),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            weight_type=QuantType.QInt8,
            activation_type=QuantType.QUInt8,
        )
        os.remove(pre)
        print(f"wrote {a.int8} ({os.path.getsize(a.int8) / 1e6:.2f} MB, sha256 {sha256(a.int8)})")


if __name__ == "__main__":
    main()
