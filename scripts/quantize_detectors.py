#!/usr/bin/env python3
"""Quantizes a trained 2D detector (ONNX, float32) to 8-bit integers for
ONNX Runtime's CPU kernels: static quantization with per-channel int8 weights
and uint8 activations whose ranges are calibrated on images the model will
see, in QDQ form (ONNX Runtime fuses each QuantizeLinear/DequantizeLinear pair
around a Conv into one integer convolution).

The box decoding at the head's end (the last Concat, the distribution-focal
Softmax and the Sigmoid of the class scores) stays in float: its outputs are
coordinates in pixels and scores, whose ranges 8 bits cannot hold well.

Calibration images come from training seeds, never from the held-out ones, and
are letterboxed as `handover-core`'s `letterbox` does (grey 114, centred,
bilinear, never enlarged when --no-scale-up):

    handover dataset sim --scenes 60 --seed 20000 --val-every 0 --out DATA/calib
    PY=~/.cache/handover/train-venv/bin/python   # onnx, onnxruntime, numpy, pillow
    $PY scripts/quantize_detectors.py --model models/camera.onnx \\
        --images DATA/calib/camera/images/train --canvas 320x256 --out models/camera.int8.onnx
    $PY scripts/quantize_detectors.py --model models/pseudo_view.onnx \\
        --images DATA/calib/pseudo_view/images/train --canvas 160x160 --no-scale-up \\
        --out models/pseudo_view.int8.onnx

Then check the accuracy on the held-out split with `handover dataset eval2d`
(the model card's table) before shipping a quantized model.
"""
import argparse
import pathlib
import random
import re

import numpy as np
import onnx
from PIL import Image
from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process


def letterbox(path, canvas, scale_up):
    """CHW float32 in 0..1, as `handover_core::onnx_detector::letterbox`."""
    image = Image.open(path).convert("RGB")
    (w, h), (cw, ch) = image.size, canvas
    scale = min(cw / w, ch / h)
    if not scale_up:
        scale = min(scale, 1.0)
    nw, nh = min(cw, round(w * scale)), min(ch, round(h * scale))
    if (nw, nh) != (w, h):
        image = image.resize((nw, nh), Image.BILINEAR)
    out = np.full((ch, cw, 3), 114, dtype=np.uint8)
    px, py = (cw - nw) // 2, (ch - nh) // 2
    out[py:py + nh, px:px + nw] = np.asarray(image)
    return (out.transpose(2, 0, 1).astype(np.float32) / 255.0)[None]


class Images(CalibrationDataReader):
    def __init__(self, input_name, paths, canvas, scale_up):
        self.input_name, self.paths, self.canvas, self.scale_up = input_name, list(paths), canvas, scale_up

    def get_next(self):
        if not self.paths:
            return None
        return {self.input_name: letterbox(self.paths.pop(), self.canvas, self.scale_up)}


def float_head_nodes(model):
    """The decoding after the last convolutions: every node downstream of the
    first Softmax/Sigmoid that feeds the output (they stay float)."""
    graph = model.graph
    consumers = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    start = [n for n in graph.node if n.op_type in ("Softmax", "Sigmoid") and not any(c.op_type == "Mul" for c in consumers.get(n.output[0], []))]
    keep, stack = set(), list(start)
    while stack:
        node = stack.pop()
        if node.name in keep:
            continue
        keep.add(node.name)
        for out in node.output:
            stack.extend(consumers.get(out, []))
    # The Concat/Split/Reshape that assemble the head's raw outputs feed the decoding too.
    for node in graph.node:
        if node.op_type in ("Concat", "Split", "Reshape", "Transpose", "Slice") and any(
            c.name in keep for out in node.output for c in consumers.get(out, [])
        ):
            keep.add(node.name)
    # The last 1x1 convolution of each branch (the one convolution not followed
    # by a SiLU) writes the raw box distributions and class logits, whose spread
    # 8 bits would clip; they are cheap in float.
    for node in graph.node:
        if node.op_type == "Conv" and not any(c.op_type == "Sigmoid" for c in consumers.get(node.output[0], [])):
            keep.add(node.name)
    return sorted(keep)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, type=pathlib.Path)
    parser.add_argument("--images", required=True, type=pathlib.Path, help="calibration images (training seeds)")
    parser.add_argument("--canvas", required=True, help="WIDTHxHEIGHT the images are letterboxed into")
    parser.add_argument("--no-scale-up", action="store_true", help="never enlarge an image (the pseudo-view model)")
    parser.add_argument("--count", type=int, default=300, help="calibration images, drawn with seed 0")
    parser.add_argument("--float-nodes", default=r"^/model\.(0|1)/", help="a regular expression: nodes whose names match stay in float too (default: the stem, the first two convolutions in ultralytics' naming, which see the image at full and half resolution)")
    parser.add_argument("--calibration", choices=["minmax", "percentile", "entropy"], default="minmax")
    parser.add_argument("--out", required=True, type=pathlib.Path)
    args = parser.parse_args()

    canvas = tuple(int(v) for v in args.canvas.lower().split("x"))
    paths = sorted(args.images.glob("*.png")) + sorted(args.images.glob("*.jpg"))
    if not paths:
        raise SystemExit(f"no images in {args.images}")
    random.Random(0).shuffle(paths)
    paths = paths[: args.count]

    prepared = args.out.with_suffix(".prepared.onnx")
    quant_pre_process(str(args.model), str(prepared), skip_symbolic_shape=True)
    model = onnx.load(str(prepared))
    input_name = model.graph.input[0].name
    excluded = float_head_nodes(model)
    if args.float_nodes:
        excluded = sorted(set(excluded) | {n.name for n in model.graph.node if re.search(args.float_nodes, n.name)})
    print(f"quantize: {args.model.name}: {len(paths)} calibration images, {len(excluded)} decoding nodes kept in float")
    quantize_static(
        str(prepared),
        str(args.out),
        Images(input_name, paths, canvas, not args.no_scale_up),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        calibrate_method={"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile, "entropy": CalibrationMethod.Entropy}[args.calibration],
        nodes_to_exclude=excluded,
    )
    prepared.unlink()
    # Keep the model's metadata (class names, input size) for the Rust loader.
    source, quantized = onnx.load(str(args.model)), onnx.load(str(args.out))
    del quantized.metadata_props[:]
    quantized.metadata_props.extend(source.metadata_props)
    onnx.save(quantized, str(args.out))
    print(f"quantize: wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
