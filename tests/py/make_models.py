#!/usr/bin/env python3
"""Builds the small ONNX models the tests and benchmarks use (no downloads, no weights from
anywhere: every tensor is made here).

    make_models.py OUT_DIR [--midas-small]

- tiny_depth.onnx: input `image` float [1,3,24,32] -> output `depth` float [1,24,32],
  depth = 1*c0 + 2*c1 + 3*c2 + 0.5 (a 1x1 convolution), so a test can compute the expected
  output by hand from the pre-processed input.
- two_inputs.onnx, rgb_output.onnx, int_input.onnx: wrong signatures, for refusal tests.
- midas_v21_small_arch.onnx (--midas-small): MiDaS v2.1 small's published architecture
  (MidasNet_small: EfficientNet-Lite3 encoder, decoder with 64 features and expansion,
  256x256 RGB in, 256x256 inverse depth out) with random weights, for benchmarks: it costs
  what the real model costs. Its parameter and multiply-accumulate counts go to stderr and
  midas_v21_small_arch.json.
"""
import json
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
    """An ONNX graph built layer by layer, counting parameters and multiply-accumulates."""

    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)
        self.nodes, self.inits, self.n, self.params, self.macs = [], [], 0, 0, 0

    def name(self, p):
        self.n += 1
        return f"{p}{self.n}"

    def const(self, array, prefix="c"):
        nm = self.name(prefix)
        self.inits.append(numpy_helper.from_array(array, nm))
        return nm

    def weight(self, shape, scale=None):
        fan_in = int(np.prod(shape[1:])) if len(shape) > 1 else 1
        sd = scale if scale is not None else np.sqrt(2.0 / fan_in)
        a = (self.rng.standard_normal(shape) * sd).astype(np.float32)
        self.params += a.size
        return self.const(a, "w")

    def conv(self, x, hw, cin, cout, k=1, stride=1, groups=1, act="relu", bias=True):
        """A convolution on an `hw` x `hw` input (BatchNorm folded into the bias, as an
        exported network has it); returns (output, output size)."""
        w = self.weight([cout, cin // groups, k, k])
        ins = [x, w] + ([self.weight([cout], scale=0.01)] if bias else [])
        y = self.name("conv")
        self.nodes.append(helper.make_node("Conv", ins, [y], kernel_shape=[k, k], strides=[stride, stride],
                                           pads=[k // 2] * 4, group=groups))
        out = (hw + 2 * (k // 2) - k) // stride + 1
        self.macs += cout * (cin // groups) * k * k * out * out
        return self.act(y, act), out

    def act(self, x, kind):
        if kind is None:
            return x
        z = self.name(kind)
        if kind == "relu6":  # EfficientNet-Lite's activation
            lo, hi = self.const(np.array(0.0, np.float32)), self.const(np.array(6.0, np.float32))
            self.nodes.append(helper.make_node("Clip", [x, lo, hi], [z]))
        else:
            self.nodes.append(helper.make_node("Relu", [x], [z]))
        return z

    def add(self, a, b):
        y = self.name("sum")
        self.nodes.append(helper.make_node("Add", [a, b], [y]))
        return y

    def up2(self, x, align_corners):
        scales = self.const(np.array([1, 1, 2, 2], dtype=np.float32), "scales")
        y = self.name("up")
        mode = "align_corners" if align_corners else "half_pixel"
        self.nodes.append(helper.make_node("Resize", [x, "", scales], [y], mode="linear",
                                           coordinate_transformation_mode=mode))
        return y


# EfficientNet-B0's stages (expansion, kernel, stride, channels, repeats), scaled for Lite3
# below: width x1.2 (channels rounded to multiples of 8), depth x1.4 (repeats rounded up)
# except the first and last stage, stem fixed at 32 channels, ReLU6, no squeeze-excite.
B0_STAGES = [(1, 3, 1, 16, 1), (6, 3, 2, 24, 2), (6, 5, 2, 40, 2), (6, 3, 2, 80, 3),
             (6, 5, 1, 112, 3), (6, 5, 2, 192, 4), (6, 3, 1, 320, 1)]


def round_channels(c, width=1.2, divisor=8):
    c *= width
    new = max(divisor, int(c + divisor / 2) // divisor * divisor)
    return new + divisor if new < 0.9 * c else new


def lite3_stages():
    out = []
    for i, (e, k, s, c, r) in enumerate(B0_STAGES):
        reps = r if i in (0, len(B0_STAGES) - 1) else int(np.ceil(r * 1.4))
        out.append((e, k, s, round_channels(c), reps))
    return out


def midas_small(out):
    """MiDaS v2.1 small (midas_v21_small_256) as published: MidasNet_small with an
    EfficientNet-Lite3 encoder and the 64-feature decoder with expansion, random weights."""
    net = Net(seed=1)
    x, hw = net.conv("image", 256, 3, 32, 3, 2, act="relu6")                 # stem, 128
    cin, layers = 32, []
    # MiDaS taps the encoder after blocks[0:2], [2:3], [3:5] and [5:9] (stages 1-2, 3,
    # 4-5 and 6-7): 32, 48, 136 and 384 channels at 1/4, 1/8, 1/16 and 1/32.
    taps = {1: 0, 2: 1, 4: 2, 6: 3}
    for si, (e, k, s, c, reps) in enumerate(lite3_stages()):
        for r in range(reps):
            stride = s if r == 0 else 1
            skip = x
            if e == 1:  # depthwise separable: dw kxk, pw 1x1
                h, hw2 = net.conv(x, hw, cin, cin, k, stride, groups=cin, act="relu6")
                h, hw2 = net.conv(h, hw2, cin, c, 1, act=None)
            else:       # inverted residual: expand 1x1, dw kxk, project 1x1
                mid = cin * e
                h, _ = net.conv(x, hw, cin, mid, 1, act="relu6")
                h, hw2 = net.conv(h, hw, mid, mid, k, stride, groups=mid, act="relu6")
                h, hw2 = net.conv(h, hw2, mid, c, 1, act=None)
            x = net.add(skip, h) if stride == 1 and cin == c else h
            cin, hw = c, hw2
        if si in taps:
            layers.append((x, hw, c))
    encoder_params, encoder_macs = net.params, net.macs

    features = 64  # expand: 64, 128, 256, 512 at the four scales
    rn = []
    for i, (t, thw, c) in enumerate(layers):
        y, _ = net.conv(t, thw, c, features * 2 ** i, 3, act=None, bias=False)   # scratch.layerN_rn
        rn.append((y, thw, features * 2 ** i))

    def rcu(x, hw, f):  # ResidualConvUnit_custom, bn=False: act, conv, act, conv, + x
        h = net.act(x, "relu")
        h, _ = net.conv(h, hw, f, f, 3, act="relu")
        h, _ = net.conv(h, hw, f, f, 3, act=None)
        return net.add(x, h)

    def fusion(x, hw, f, fout, skip=None):  # FeatureFusionBlock_custom
        if skip is not None:
            x = net.add(x, rcu(skip, hw, f))
        x = rcu(x, hw, f)
        x = net.up2(x, align_corners=True)
        y, _ = net.conv(x, hw * 2, f, fout, 1, act=None)
        return y, hw * 2

    (l1, h1, f1), (l2, h2, f2), (l3, h3, f3), (l4, h4, f4) = rn
    p, hw = fusion(l4, h4, f4, f4 // 2)                    # refinenet4: 8 -> 16, 256
    p, hw = fusion(p, hw, f3, f3 // 2, skip=l3)            # refinenet3: 16 -> 32, 128
    p, hw = fusion(p, hw, f2, f2 // 2, skip=l2)            # refinenet2: 32 -> 64, 64
    p, hw = fusion(p, hw, f1, f1, skip=l1)                 # refinenet1 (no expansion): 64 -> 128
    # output_conv: conv 64->32, upsample x2, conv 32->32, ReLU, conv 32->1, ReLU
    d, hw = net.conv(p, hw, f1, f1 // 2, 3, act=None)
    d = net.up2(d, align_corners=False)
    d, hw = net.conv(d, hw * 2, f1 // 2, 32, 3, act="relu")
    d, hw = net.conv(d, hw, 32, 1, 1, act="relu")
    axes = net.const(np.array([1], dtype=np.int64), "squeeze_axes")
    net.nodes.append(helper.make_node("Squeeze", [d, axes], ["depth"]))
    g = helper.make_graph(net.nodes, "midas_v21_small_256",
                          [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 256, 256])],
                          [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 256, 256])], net.inits)
    save(helper.make_model(g, opset_imports=OPSET), os.path.join(out, "midas_v21_small_arch.onnx"))
    # refinenet4's first residual unit exists in the PyTorch module but is never called
    # (refinenet4 has one input), so an exported graph, like this one, has no weights for it.
    unused = 2 * (f4 * f4 * 9 + f4)
    summary = {
        "model": "midas_v21_small_arch.onnx",
        "params_in_graph": net.params,
        "params_encoder": encoder_params,
        "params_module_incl_unused_refinenet4_rcu1": net.params + unused,
        "macs": net.macs,
        "macs_encoder": encoder_macs,
    }
    print(json.dumps(summary), file=sys.stderr)
    with open(os.path.join(out, "midas_v21_small_arch.json"), "w") as f:
        json.dump(summary, f)


if __name__ == "__main__":
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    tiny(out)
    if "--midas-small" in sys.argv:
        midas_small(out)
