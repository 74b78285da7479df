"""Why a window costs about three times more live than back to back: calls after an idle gap.

The streaming node runs one network window every 33-37 ms and sleeps between them.  This benchmark
times the same calls back to back (warm) and after an idle gap (``time.sleep``) or a busy gap (a Python
spin loop that touches almost no memory), each the median thread CPU time of one call:

- the node's network call (each model's streaming window, its last ``L + 2`` output frames), for each batch of
  ``--batches`` windows in one call (the node's speculative windows are a batch of 2);
- a one-node onnxruntime graph (``Relu`` on 192 x 32 floats): the fixed cost of ``InferenceSession.run``;
- a numpy add of 6 144 floats: a single small numpy call;
- six quaternions to axis-angle with numpy and in Python floats (the node's per-datagram arm conversion);
- a window's arms from quaternions to matrices through axis-angle, and by quaternion products (its input);
- a numpy sum over 4 MB of float32: reading as much memory as the default network's weights.

    python benchmarks/cold_call.py [--gap-ms 37] [--calls 60] [--models default,small] [--batches 1,2,3,4]

If the cold figures are several times the warm ones for the trivial calls too, the gap is the machine's
(caches, TLB and branch state lost while the core idles or is lent to another guest), not the node's own
work evicting the model: no session option or change of the node's code removes it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _median_ms(fn, calls: int, gap_s: float, spin: bool = False) -> float:
    ts = []
    for _ in range(calls):
        if gap_s > 0:
            if spin:
                t = time.perf_counter()
                while time.perf_counter() - t < gap_s:
                    pass
            else:
                time.sleep(gap_s)
        c = time.thread_time()
        fn()
        ts.append(time.thread_time() - c)
    return float(np.median(ts) * 1e3)


def _trivial_session():
    import onnxruntime as ort
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 192, 32])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 192, 32])
    graph = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "relu", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(model.SerializeToString(), opts, providers=["CPUExecutionProvider"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gap-ms", type=float, default=37.0, help="idle gap before each cold call (default 37 ms)")
    p.add_argument("--calls", type=int, default=60, help="calls per cold measurement (default 60)")
    p.add_argument("--models", default="default,small", help="comma list of models (names or paths)")
    p.add_argument("--lookahead", type=int, default=4)
    p.add_argument("--batches", default="1", help="comma list of windows per network call (default 1; the node: 2)")
    a = p.parse_args(argv)
    if a.gap_ms <= 0 or a.calls < 1:
        p.error("--gap-ms must be > 0 and --calls >= 1")
    try:
        batches = [int(v) for v in a.batches.split(",")]
    except ValueError:
        batches = [0]
    if min(batches) < 1:
        p.error(f"--batches must be a comma list of integers >= 1, got {a.batches!r}")
    from b2h_robot.model import HandGenerator

    gap = a.gap_ms / 1e3
    calls = {}
    for name in a.models.split(","):
        g = HandGenerator(name)
        g = g.with_window(g.stream_window_frames)
        x1 = g.network_input(np.zeros((g.window_frames, 6, 3)) + 0.1)[None]
        n = a.lookahead + 2
        for nb in batches:
            x = np.repeat(x1, nb, axis=0)
            label = f"network call, {name} ({g.window_frames} frames, last {n})" + (f", {nb} windows" if nb > 1 else "")
            calls[label] = lambda g=g, x=x, n=n: g.predict_6d(x, last_frames=n)
    sess = _trivial_session()
    xr = np.ones((1, 192, 32), np.float32)
    calls["onnxruntime run of one Relu node"] = lambda: sess.run(None, {"x": xr})
    b = np.ones(6144)
    calls["numpy add of 6 144 floats"] = lambda: b + b
    from b2h_robot.skeleton.rotations import unit_quat_to_aa, unit_quats_to_aa_floats

    q6 = np.tile([0.1, 0.2, 0.3, 0.9], (6, 1)) / np.linalg.norm([0.1, 0.2, 0.3, 0.9])
    q6_floats = [tuple(r) for r in q6.tolist()]
    calls["six quaternions to axis-angle, numpy"] = lambda: unit_quat_to_aa(q6)
    calls["six quaternions to axis-angle, Python floats"] = lambda: unit_quats_to_aa_floats(q6_floats)
    from b2h_robot.skeleton.rotations import finite_aa_to_matrix, finite_unit_quat_to_matrix

    qw = np.random.default_rng(0).normal(size=(32, 6, 4))
    qw /= np.linalg.norm(qw, axis=-1, keepdims=True)
    calls["window's 32 x 6 quaternions to matrices, via axis-angle"] = lambda: finite_aa_to_matrix(unit_quat_to_aa(qw))
    calls["the same by quaternion products"] = lambda: finite_unit_quat_to_matrix(qw)
    w4 = np.ones(1 << 20, np.float32)
    calls["numpy sum of 4 MB of float32 (a network's weights)"] = w4.sum
    for fn in calls.values():  # warm up
        for _ in range(20):
            fn()
    print(f"median thread CPU ms per call; cold = after a {a.gap_ms:g} ms gap, {a.calls} calls")
    print(f"{'call':52s} {'warm':>8s} {'after sleep':>12s} {'after spin':>11s} {'sleep / warm':>13s}")
    for label, fn in calls.items():
        warm = _median_ms(fn, 4 * a.calls, 0.0)
        slept = _median_ms(fn, a.calls, gap)
        spun = _median_ms(fn, a.calls, gap, spin=True)
        print(f"{label:52s} {warm:8.3f} {slept:12.3f} {spun:11.3f} {slept / warm:12.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
