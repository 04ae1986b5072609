#!/usr/bin/env python3
"""Builds the small ONNX models the tests and benchmarks use (no downloads, no weights from
anywhere: every tensor is made here).

    make_models.py OUT_DIR [--midas-like]

- tiny_depth.onnx: input `image` float [1,3,24,32] -> output `depth` float [1,24,32],
  depth = 1*c0 + 2*c1 + 3*c2 + 0.5 (a 1x1 convolution), so a test can compute the expected
  output by hand from the pre-processed input.
- two_inputs.onnx, rgb_output.onnx, int_input.onnx: wrong signatures, for refusal tests.
- midas_small_like.onnx (--midas-like): a network with MiDaS small's shape and cost, random
  weights: an EfficientNet-Lite3-like encoder (inverted residual blocks with depthwise
  convolutions) and a multi-scale decoder, 256x256 RGB in, 256x256 inverse depth out,
  about 21 M parameters.
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = [helper.make_opsetid("", 13)]


def save(model, path):
    onnx.checker.check_model(model)
    onnx.save(model, path)


def tiny(out):
    w = numpy_helper.from_array(np.array([1.0, 2.0, 3.0], dtype=np.float32).reshape(1, 3, 1, 1), "w")
    b = numpy_helper.from_array(np.array([0.5], dtype=np.float32), "b")
    axes = numpy_helper.from_array(np.array([1], dtype=np.int64), "axes")
    nodes = [helper.make_node("Conv", ["image", "w", "b"], ["c"]), helper.make_node("Squeeze", ["c", "axes"], ["depth"])]
    g = helper.make_graph(
        nodes, "tiny_depth",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 24, 32])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 24, 32])],
        [w, b, axes])
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "tiny_depth.onnx"))

    g = helper.make_graph(
        [helper.make_node("Add", ["a", "b"], ["c"])], "two_inputs",
        [helper.make_tensor_value_info("a", TensorProto.FLOAT, [1, 3, 8, 8]),
         helper.make_tensor_value_info("b", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("c", TensorProto.FLOAT, [1, 3, 8, 8])])
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "two_inputs.onnx"))

    g = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["rgb"])], "rgb_output",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, 8, 8])])
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "rgb_output.onnx"))

    g = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["out"])], "int_input",
        [helper.make_tensor_value_info("image", TensorProto.INT64, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("out", TensorProto.INT64, [1, 3, 8, 8])])
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "int_input.onnx"))


class Net:
    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)
        self.nodes, self.inits, self.n, self.params = [], [], 0, 0

    def name(self, p):
        self.n += 1
        return f"{p}{self.n}"

    def weight(self, shape):
        fan_in = int(np.prod(shape[1:]))
        a = (self.rng.standard_normal(shape) * np.sqrt(2.0 / fan_in)).astype(np.float32)
        nm = self.name("w")
        self.inits.append(numpy_helper.from_array(a, nm))
        self.params += a.size
        return nm

    def conv(self, x, cin, cout, k=1, stride=1, groups=1, act=True):
        w = self.weight([cout, cin // groups, k, k])
        b = self.weight([cout])
        y = self.name("conv")
        self.nodes.append(helper.make_node("Conv", [x, w, b], [y], kernel_shape=[k, k], strides=[stride, stride],
                                           pads=[k // 2] * 4, group=groups))
        if act:
            z = self.name("relu")
            self.nodes.append(helper.make_node("Relu", [y], [z]))
            return z
        return y

    def mbconv(self, x, cin, cout, stride, expand=6):
        mid = cin * expand
        h = self.conv(x, cin, mid, 1)
        h = self.conv(h, mid, mid, 3, stride, groups=mid)
        h = self.conv(h, mid, cout, 1, act=False)
        if stride == 1 and cin == cout:
            y = self.name("add")
            self.nodes.append(helper.make_node("Add", [x, h], [y]))
            return y
        return h

    def up2(self, x):
        scales = self.name("scales")
        self.inits.append(numpy_helper.from_array(np.array([1, 1, 2, 2], dtype=np.float32), scales))
        y = self.name("up")
        self.nodes.append(helper.make_node("Resize", [x, "", scales], [y], mode="linear"))
        return y

    def add(self, a, b):
        y = self.name("sum")
        self.nodes.append(helper.make_node("Add", [a, b], [y]))
        return y


def midas_like(out):
    net = Net(seed=1)
    x = net.conv("image", 3, 32, 3, 2)                                   # 128
    # (channels, repeats, stride) per stage, Lite3-like but widened to MiDaS small's cost.
    stages = [(24, 2, 1), (40, 3, 2), (72, 3, 2), (144, 5, 2), (200, 5, 1), (416, 6, 2)]
    cin, skips = 32, []
    for cout, reps, stride in stages:
        for r in range(reps):
            x = net.mbconv(x, cin, cout, stride if r == 0 else 1)
            cin = cout
        skips.append((x, cout))
    head = net.conv(x, cin, 1280, 1)                                     # 8x8
    feat = 256
    d = net.conv(head, 1280, feat, 1)
    # Decoder: fuse scales 8 -> 16 -> 32 -> 64 -> 128, like MiDaS's refine blocks.
    for skip, ch in [skips[4], skips[2], skips[1], skips[0]]:
        d = net.up2(d)
        s = net.conv(skip, ch, feat, 1)
        d = net.add(d, s)
        d = net.conv(d, feat, feat, 3)
        d = net.conv(d, feat, feat, 3)
    d = net.up2(d)                                                       # 256
    d = net.conv(d, feat, 32, 3)
    d = net.conv(d, 32, 1, 1, act=False)
    axes = numpy_helper.from_array(np.array([1], dtype=np.int64), "squeeze_axes")
    net.inits.append(axes)
    net.nodes.append(helper.make_node("Squeeze", [d, "squeeze_axes"], ["depth"]))
    g = helper.make_graph(net.nodes, "midas_small_like",
                          [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 256, 256])],
                          [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 256, 256])], net.inits)
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "midas_small_like.onnx"))
    print(f"midas_small_like.onnx: {net.params / 1e6:.1f} M parameters", file=sys.stderr)


if __name__ == "__main__":
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    tiny(out)
    if "--midas-like" in sys.argv:
        midas_like(out)
