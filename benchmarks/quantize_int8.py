"""An int8 copy of a generator (onnxruntime static quantization) and its cost beside the float original.

Issue 14 asked for the generator at a third of its cost; one way would have been to keep the larger
network and quantize it.  This makes that copy, so that its streamed quality can be measured by the
same benchmark as every other candidate (the model card, "Streaming window", has the result):

    python benchmarks/quantize_int8.py --model M_w32.onnx --calib CORPUS/speaker_00 ... --out M_int8.onnx \
        [--keep-float decoder.10,decoder.6] [--compare SMALLER.onnx]
    cd benchmarks && python stream_window.py --model M_int8.onnx --data /tmp/perfcorpus --windows 32

Quantization: QDQ format, convolutions only, weights int8 per output channel, activations uint8 per
tensor, ranges calibrated (min/max) on ``--windows`` windows of the calibration clips cut at the model's
streaming window (``b2h.stream_window_frames``; training data, never evaluation clips); ``--reduce-range``
(7-bit weights, on by default) avoids the int16 saturation of the AVX2 u8s8 kernels.  Float16 weights
(``export --fp16-weights``) are widened to float32 first.  ``--keep-float`` leaves the named layers'
convolutions in float32.  The metadata (``b2h.*``) is copied unchanged.

Cost: the node's call on each file through ``HandGenerator`` (one thread; one window at the streaming window,
its last L + 2 = 6 frames when the graph can crop), thread CPU time as ``stream_window.py`` measures it, the
two files alternating, median of the rounds.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np


def calibration_windows(gen, paths: list[str], window: int, count: int, seed: int = 0) -> np.ndarray:
    """``count`` network-input windows ``(count, window, C)`` cut from the clips under ``paths``."""
    from b2h_robot.evaluate.dataset import collect_clips, make_windows, resample_clip

    clips = collect_clips(paths)
    for c in clips:
        c.clip = resample_clip(c.clip, gen.fps)
    x, _, _ = make_windows(clips, window, window // 2, gen.arm_input)
    rng = np.random.default_rng(seed)
    return x[rng.permutation(len(x))[:count]].astype(np.float32)


def quantize(src: str, dst: str, calib: np.ndarray, keep_float: list[str], reduce_range: bool) -> None:
    """``dst``: the int8 copy of ``src`` (metadata copied unchanged)."""
    import onnx

    from b2h_robot.train.export import fp32_weights_copy

    with tempfile.TemporaryDirectory() as tmp:
        wide, pre = str(Path(tmp) / "wide.onnx"), str(Path(tmp) / "pre.onnx")
        fp32_weights_copy(src, wide)  # float16 storage (export --fp16-weights) back to float32 initializers
        _quantize_float(wide, pre, dst, calib, keep_float, reduce_range)
    out = onnx.load(dst)
    del out.metadata_props[:]
    out.metadata_props.extend(onnx.load(src).metadata_props)
    onnx.save(out, dst)


def _quantize_float(wide: str, pre: str, dst: str, calib: np.ndarray, keep_float: list[str],
                    reduce_range: bool) -> None:  # fmt: skip
    import onnx
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    model = onnx.load(wide)
    has_crop = any(i.name == "out_frames" for i in model.graph.input)

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.i = 0

        def get_next(self):
            if self.i >= len(calib):
                return None
            feed = {model.graph.input[0].name: calib[self.i : self.i + 8]}
            if has_crop:
                feed["out_frames"] = np.array([calib.shape[1]], np.int64)
            self.i += 8
            return feed

    quant_pre_process(wide, pre, skip_symbolic_shape=True)
    convs = [n.name for n in onnx.load(pre).graph.node if n.op_type == "Conv"]
    exclude = [c for c in convs if any(f"/{k}/" in c for k in keep_float)]
    missing = [k for k in keep_float if not any(f"/{k}/" in c for c in convs)]
    if missing:
        raise SystemExit(f"--keep-float: no convolution of layer(s) {missing}; the layers are {convs}")
    quantize_static(pre, dst, Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                    reduce_range=reduce_range, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    op_types_to_quantize=["Conv"], nodes_to_exclude=exclude)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True, help="the float generator (a streaming-window copy)")
    p.add_argument("--calib", nargs="+", required=True, help="training clips/folders for the calibration")
    p.add_argument("--out", required=True)
    p.add_argument("--windows", type=int, default=512, help="calibration windows (default 512)")
    p.add_argument("--keep-float", default="", help="comma list of layers kept float, e.g. decoder.10,decoder.6")
    p.add_argument("--no-reduce-range", action="store_true", help="8-bit weights (saturates on AVX2 u8s8)")
    p.add_argument("--lookahead", type=int, default=4)
    p.add_argument("--compare", default=None, help="another model timed in the same rounds (e.g. a smaller network)")
    a = p.parse_args(argv)

    from b2h_robot.model import HandGenerator

    gen = HandGenerator(a.model)
    window = gen.stream_window_frames
    calib = calibration_windows(gen, a.calib, window, a.windows)
    keep = [k for k in a.keep_float.split(",") if k]
    quantize(a.model, a.out, calib, keep, not a.no_reduce_range)
    from stream_window import node_call_ms  # the sibling benchmark's measurement (this script's folder)

    ms = node_call_ms([a.model, a.out] + ([a.compare] if a.compare else []), a.lookahead + 2)
    print(f"calibration: {len(calib)} windows of {window} frames; kept float: {keep or 'none'}")
    print(f"node call ({window}-frame window, last {a.lookahead + 2} frames), one thread, median of rounds:")
    print(f"  float {ms[0]:.3f} ms   int8 {ms[1]:.3f} ms   ratio {ms[1] / ms[0]:.2f}   ({a.out})")
    if a.compare:
        print(f"  {a.compare}: {ms[2]:.3f} ms (int8 / it: {ms[1] / ms[2]:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
