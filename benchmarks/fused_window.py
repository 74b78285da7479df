"""Experiment: the streaming node's window in one onnxruntime run, its conversions inside the graph.

The node's window call (``HandGenerator.predict_window_quat``) is the network plus three numpy steps: the
arms' axis-angle to the ``bonedirs-v1`` network input, the OOD prior's features and distance, and the 6D
output to quaternions.  After the node's idle gap between windows each numpy step costs about 0.3 ms
against 0.02-0.06 ms back to back (``benchmarks/cold_call.py``).  This builds, in memory, a copy of a
model's graph that does all three in the graph (input ``arms_aa (1, T, 6, 3)``; outputs ``hands_quat``,
``sixd_min_norm``, ``ood_distance``), in two variants: all four branches of matrix -> quaternion, and a lean
one with only the trace's branch (``trace_lead`` telling where another branch would be needed).  It checks
both against the numpy path on a procedural clip and times them, back to back and after a 37 ms idle gap,
alternating:

    python benchmarks/fused_window.py [--model default] [--calls 50]

Measured (docs/performance.md, "The same command on another machine"): about 0.27 ms less per window
after the gap with the lean quaternion branch (0.10-0.14 with all four), the same back to back; not enough for
the CPU targets and a second implementation of three conversions, so the node keeps the numpy path.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from b2h_robot.model import metadata as md

NODE_INPUT = "arms_aa"
QUAT_OUTPUT = "hands_quat"
MIN_NORM_OUTPUT = "sixd_min_norm"
OOD_OUTPUT = "ood_distance"
LEAD_OUTPUT = "trace_lead"

_THETA_FLOOR = 1e-8


class _Builder:
    """Nodes and constants appended to a graph, each with a fresh name."""

    def __init__(self, graph: Any, prefix: str = "b2h_node/") -> None:
        from onnx import helper, numpy_helper

        self.graph = graph
        self.helper = helper
        self.numpy_helper = numpy_helper
        self.prefix = prefix
        self.count = 0

    def name(self, hint: str) -> str:
        self.count += 1
        return f"{self.prefix}{hint}_{self.count}"

    def const(self, value: Any, hint: str = "c", dtype: Any = np.float32) -> str:
        name = self.name(hint)
        self.graph.initializer.append(self.numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs: Any) -> str:
        name = out or self.name(op_type.lower())
        self.graph.node.append(self.helper.make_node(op_type, list(inputs), [name], **attrs))
        return name

    def slice_last(self, x: str, start: int, stop: int) -> str:
        """``x[..., start:stop]``."""
        return self.op("Slice", x, self.const([start], "s", np.int64), self.const([stop], "e", np.int64),
                       self.const([-1], "a", np.int64))  # fmt: skip

    def comp(self, x: str, i: int) -> str:
        """``x[..., i:i + 1]`` (a component, the last axis kept)."""
        return self.slice_last(x, i, i + 1)


def _skew_map() -> np.ndarray:
    """``E (3, 9)``: ``v @ E`` = the 3 x 3 skew matrix of ``v`` (row-major)."""
    e = np.zeros((3, 9), np.float32)
    x, y, z = 0, 1, 2
    for (row, col), (k, sign) in {(0, 1): (z, -1), (0, 2): (y, 1), (1, 0): (z, 1), (1, 2): (x, -1),
                                  (2, 0): (y, -1), (2, 1): (x, 1)}.items():  # fmt: skip
        e[k, 3 * row + col] = sign
    return e


def _front_end(b: _Builder, arms: str, side_sign: np.ndarray, x_out: str) -> None:
    """``arms (1, T, 6, 3)`` axis-angle -> ``x_out (1, T, 12)`` bone directions (``bonedirs-v1``)."""
    theta2 = b.op("ReduceSum", b.op("Mul", arms, arms), b.const([-1], "ax", np.int64), keepdims=1)  # (1,T,6,1)
    theta = b.op("Max", b.op("Sqrt", theta2), b.const(_THETA_FLOOR))
    a = b.op("Div", b.op("Sin", theta), theta)  # sin(t) / t
    h = b.op("Div", b.op("Sin", b.op("Mul", theta, b.const(0.5))), theta)
    bb = b.op("Mul", b.const(2.0), b.op("Mul", h, h))  # (1 - cos t) / t^2 = 2 sin(t/2)^2 / t^2
    # R = (1 - b t^2) I + a K + b v v^T, as 9 row-major entries
    outer = b.op("Reshape", b.op("Mul", b.op("Unsqueeze", arms, b.const([-1], "ax", np.int64)),
                                 b.op("Unsqueeze", arms, b.const([-2], "ax", np.int64))),
                 b.const([1, -1, 6, 9], "shape", np.int64))  # fmt: skip
    skew = b.op("MatMul", arms, b.const(_skew_map(), "skew"))
    diag = b.op("Mul", b.op("Sub", b.const(1.0), b.op("Mul", bb, theta2)), b.const(np.eye(3).reshape(9), "eye"))
    r9 = b.op("Add", b.op("Add", diag, b.op("Mul", a, skew)), b.op("Mul", bb, outer))
    r = b.op("Reshape", r9, b.const([1, -1, 3, 2, 3, 3], "shape", np.int64))  # (1, T, joint, side, 3, 3)

    def joint(j: int) -> str:
        return b.op("Squeeze", b.op("Slice", r, b.const([j], "s", np.int64), b.const([j + 1], "e", np.int64),
                                    b.const([2], "a", np.int64)), b.const([2], "ax", np.int64))  # fmt: skip

    collar, shoulder, elbow = joint(0), joint(1), joint(2)  # (1, T, side, 3, 3)
    upper = b.op("MatMul", collar, shoulder)
    col0 = [b.const([0], "s", np.int64), b.const([1], "e", np.int64), b.const([-1], "a", np.int64)]
    upper_dir = b.op("Slice", upper, *col0)  # (1, T, side, 3, 1): the first column
    fore_dir = b.op("MatMul", upper, b.op("Slice", elbow, *col0))
    bones = b.op("Concat", b.op("Unsqueeze", upper_dir, b.const([2], "ax", np.int64)),
                 b.op("Unsqueeze", fore_dir, b.const([2], "ax", np.int64)), axis=2)  # (1, T, bone, side, 3, 1)
    sign = b.const(np.asarray(side_sign, np.float32).reshape(1, 1, 1, 2, 1, 1), "side_sign")
    b.op("Reshape", b.op("Mul", bones, sign), b.const([1, -1, 12], "shape", np.int64), out=x_out)


def _back_end(b: _Builder, y: str, lean: bool = False) -> tuple[str, str]:
    """``y (1, n, 192)`` 6D -> quaternions ``(1, n, 2, 16, 4)`` and the smallest column length ``(1,)``."""
    d = b.op("Reshape", y, b.const([1, -1, 2, 16, 6], "shape", np.int64))
    a1, a2 = b.slice_last(d, 0, 3), b.slice_last(d, 3, 6)

    def dot(u: str, v: str) -> str:
        return b.op("ReduceSum", b.op("Mul", u, v), b.const([-1], "ax", np.int64), keepdims=1)

    n1 = b.op("Sqrt", dot(a1, a1))
    b1 = b.op("Div", a1, n1)
    a2p = b.op("Sub", a2, b.op("Mul", dot(b1, a2), b1))
    n2 = b.op("Sqrt", dot(a2p, a2p))
    b2 = b.op("Div", a2p, n2)
    # b3 = b1 x b2 with the components rolled: b1[A] b2[B] - b1[B] b2[A], A = (1, 2, 0), B = (2, 0, 1)
    ia, ib = b.const([1, 2, 0], "idx", np.int64), b.const([2, 0, 1], "idx", np.int64)

    def roll(u: str, idx: str) -> str:
        return b.op("Gather", u, idx, axis=-1)

    b3 = b.op("Sub", b.op("Mul", roll(b1, ia), roll(b2, ib)), b.op("Mul", roll(b1, ib), roll(b2, ia)))
    cols = (b1, b2, b3)  # M[row, col] = cols[col][row]

    def m(row: int, col: int) -> str:
        return b.comp(cols[col], row)

    diag = [m(0, 0), m(1, 1), m(2, 2)]
    tr = b.op("Add", b.op("Add", diag[0], diag[1]), diag[2])
    one, two, quarter, zero = b.const(1.0), b.const(2.0), b.const(0.25), b.const(0.0)
    cands = []
    # case 3 (the trace largest): s = 2 sqrt(1 + tr); q = ((M21 - M12) / s, (M02 - M20) / s, (M10 - M01) / s, s / 4)
    s = b.op("Mul", b.op("Sqrt", b.op("Max", b.op("Add", one, tr), zero)), two)
    vec = [b.op("Div", b.op("Sub", m(2, 1), m(1, 2)), s), b.op("Div", b.op("Sub", m(0, 2), m(2, 0)), s),
           b.op("Div", b.op("Sub", m(1, 0), m(0, 1)), s)]  # fmt: skip
    trace_case = vec + [b.op("Mul", quarter, s)]
    if lean:  # the trace's branch alone, and by how much the trace leads the diagonal (> 0: that branch is right)
        quat = b.op("Concat", *trace_case, axis=-1)
        quat = b.op("Div", quat, b.op("Sqrt", dot(quat, quat)), out=QUAT_OUTPUT)  # w = s / 4 > 0
        lead = b.op("Sub", tr, b.op("Max", *diag))
        b.op("Reshape", b.op("ReduceMin", lead, keepdims=0), b.const([1], "shape", np.int64), out=LEAD_OUTPUT)
        min_norm = b.op("ReduceMin", b.op("Min", n1, n2), keepdims=0)
        min_norm = b.op("Reshape", min_norm, b.const([1], "shape", np.int64), out=MIN_NORM_OUTPUT)
        return quat, min_norm
    for i in range(3):  # case i (M_ii largest)
        j, k = (i + 1) % 3, (i + 2) % 3
        sc = b.op("Mul", b.op("Sqrt", b.op("Max", b.op("Sub", b.op("Sub", b.op("Add", one, diag[i]), diag[j]),
                                                        diag[k]), zero)), two)  # fmt: skip
        q: list[str | None] = [None, None, None, None]
        q[i] = b.op("Mul", quarter, sc)
        q[3] = b.op("Div", b.op("Sub", m(k, j), m(j, k)), sc)
        q[j] = b.op("Div", b.op("Add", m(j, i), m(i, j)), sc)
        q[k] = b.op("Div", b.op("Add", m(k, i), m(i, k)), sc)
        cands.append(b.op("Concat", *q, axis=-1))
    cands.append(b.op("Concat", *trace_case, axis=-1))
    # the case per joint: argmax of (M00, M11, M22, tr), the first on ties (as np.argmax)
    case = b.op("ArgMax", b.op("Concat", *diag, tr, axis=-1), axis=-1, keepdims=1, select_last_index=0)
    quat = cands[3]
    for c in (2, 1, 0):
        quat = b.op("Where", b.op("Equal", case, b.const([c], "case", np.int64)), cands[c], quat)
    norm = b.op("Sqrt", dot(quat, quat))
    quat = b.op("Div", quat, norm)
    w = b.comp(quat, 3)
    quat = b.op("Where", b.op("Less", w, zero), b.op("Neg", quat), quat, out=QUAT_OUTPUT)
    min_norm = b.op("ReduceMin", b.op("Min", n1, n2), keepdims=0)
    min_norm = b.op("Reshape", min_norm, b.const([1], "shape", np.int64), out=MIN_NORM_OUTPUT)
    return quat, min_norm


def _ood_distance(b: _Builder, x: str, ood: Any) -> str:
    """``model.ood.OodStats.distance`` of the whole window ``x (1, T, C)`` -> ``(1,)``."""
    from b2h_robot.model.ood import SPEED_FLOOR

    z = b.op("Div", b.op("Sub", x, b.const(ood.mean_x)), b.const(ood.std_x))
    mean = b.op("ReduceMean", z, axes=[1], keepdims=0)  # (1, C)
    big = np.iinfo(np.int64).max
    later = b.op("Slice", z, b.const([1], "s", np.int64), b.const([big], "e", np.int64), b.const([1], "a", np.int64))
    earlier = b.op("Slice", z, b.const([0], "s", np.int64), b.const([-1], "e", np.int64),
                   b.const([1], "a", np.int64))  # fmt: skip
    speed = b.op("ReduceMean", b.op("Abs", b.op("Sub", later, earlier)), axes=[1], keepdims=0)
    feat = b.op("Sub", b.op("Concat", mean, b.op("Log", b.op("Max", speed, b.const(SPEED_FLOOR))), axis=1),
                b.const(ood.feat_mean))  # fmt: skip
    w = b.op("MatMul", feat, b.const(np.asarray(ood.whiten).T))
    d2 = b.op("ReduceSum", b.op("Mul", w, w), b.const([1], "ax", np.int64), keepdims=0)
    return b.op("Sqrt", b.op("Div", d2, b.const(float(np.asarray(ood.feat_mean).shape[0]))), out=OOD_OUTPUT)


def node_graph_model(model_path: str, side_sign: np.ndarray, ood: Any | None = None, lean: bool = False) -> bytes:
    """The serialized graph of the node's window (the module doc) built from the model file ``model_path``.

    ``side_sign``: ``skeleton.arm_input``'s sign of the rest direction per side, shape ``(2, 1)``; ``ood``: the
    model's :class:`~b2h_robot.model.ood.OodStats` (adds ``ood_distance``), or None; ``lean``: the trace's
    quaternion branch only, and ``trace_lead``.
    Raises ValueError for a graph this cannot rewrite (no ``arms_6d`` input or ``hands_6d`` output).
    """
    import onnx
    from onnx import TensorProto, helper

    model = onnx.load(model_path)
    g = model.graph
    names = [i.name for i in g.input]
    if md.INPUT_NAME not in names or md.OUTPUT_NAME not in [o.name for o in g.output]:
        raise ValueError(f"{model_path}: no {md.INPUT_NAME!r} input or {md.OUTPUT_NAME!r} output to build the node's "
                         "graph around")  # fmt: skip
    b = _Builder(g)
    kept = [i for i in g.input if i.name != md.INPUT_NAME]
    del g.input[:]
    g.input.append(helper.make_tensor_value_info(NODE_INPUT, TensorProto.FLOAT, [1, "time", 6, 3]))
    g.input.extend(kept)
    nodes = list(g.node)
    del g.node[:]
    _front_end(b, NODE_INPUT, side_sign, md.INPUT_NAME)  # the network reads its input where it always did
    g.node.extend(nodes)
    _back_end(b, md.OUTPUT_NAME, lean=lean)
    g.output.append(helper.make_tensor_value_info(QUAT_OUTPUT, TensorProto.FLOAT, [1, "frames", 2, 16, 4]))
    g.output.append(helper.make_tensor_value_info(MIN_NORM_OUTPUT, TensorProto.FLOAT, [1]))
    if lean:
        g.output.append(helper.make_tensor_value_info(LEAD_OUTPUT, TensorProto.FLOAT, [1]))
    if ood is not None:
        _ood_distance(b, md.INPUT_NAME, ood)
        g.output.append(helper.make_tensor_value_info(OOD_OUTPUT, TensorProto.FLOAT, [1]))
    return model.SerializeToString()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="default", help="a shipped model's name or an ONNX path (bonedirs-v1 input)")
    p.add_argument("--calls", type=int, default=50, help="alternating rounds (default 50)")
    p.add_argument("--gap-ms", type=float, default=37.0)
    a = p.parse_args(argv)
    import onnxruntime as ort

    from b2h_robot.model import HandGenerator
    from b2h_robot.skeleton import arm_input
    from b2h_robot.synth import generate_clip, sample_styles

    g = HandGenerator(a.model)
    if g.arm_input != arm_input.BONEDIRS or g.image_dim:
        p.error(f"{g.path}: the experiment needs a body-only {arm_input.BONEDIRS} model")
    g = g.with_window(g.stream_window_frames)
    w, n = g.window_frames, 6
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sessions = {lean: ort.InferenceSession(node_graph_model(str(g.path), arm_input._SIDE_SIGN, g.ood, lean), opts,
                                           providers=["CPUExecutionProvider"]) for lean in (True, False)}  # fmt: skip
    clip = generate_clip(sample_styles(1, seed=4242)[0], seconds=30.0, seed=1)
    arms_all = np.asarray(clip.arms, dtype=np.float64)
    feeds = {md.OUT_FRAMES_NAME: np.array([n], dtype=np.int64)} if g.crops_output else {}

    def fused(lean: bool, win: np.ndarray) -> tuple[np.ndarray, float]:
        outs = sessions[lean].run([QUAT_OUTPUT, OOD_OUTPUT], {NODE_INPUT: win.astype(np.float32)[None], **feeds})
        return outs[0][0, -n:], float(outs[1][0])

    def numpy_path(win: np.ndarray) -> tuple[np.ndarray, float]:
        q, _ = g.predict_window_quat(win, slice(w - n, w), ood_from=None)
        x = arm_input.finite_arms_to_input(win, g.arm_input)
        return q, float(g.ood.distance(x[None])[0])

    dq = {True: 0.0, False: 0.0}
    dd = {True: 0.0, False: 0.0}
    for s0 in range(0, arms_all.shape[0] - w, 11):
        win = arms_all[s0 : s0 + w]
        qn, dn = numpy_path(win)
        for lean in (True, False):
            qf, df = fused(lean, win)
            dq[lean] = max(dq[lean], float(np.abs(qf - qn).max()))
            dd[lean] = max(dd[lean], abs(df - dn) / dn)
    for lean in (True, False):
        print(f"{'lean' if lean else 'full'} graph: {sum(1 for _ in sessions[lean].get_outputs())} outputs; against "
              f"numpy: quaternions within {dq[lean]:.1e}, OOD distance within {dd[lean]:.1e} (relative)")  # fmt: skip
    win = arms_all[:w]
    x = arm_input.finite_arms_to_input(win, g.arm_input)

    def numpy_call() -> None:
        g.predict_window_quat(win, slice(w - n, w), ood_from=0)

    def network_only() -> None:
        g.predict_6d(x[None], last_frames=n)

    calls = {
        "numpy path (the node's call)": numpy_call,
        "fused graph, lean quaternion branch": lambda: fused(True, win),
        "fused graph, four quaternion branches": lambda: fused(False, win),
        "network alone": network_only,
    }
    cold: dict[str, list[float]] = {k: [] for k in calls}
    warm: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(a.calls):
        for k, fn in calls.items():
            time.sleep(a.gap_ms / 1e3)
            c = time.thread_time()
            fn()
            cold[k].append(time.thread_time() - c)
            c = time.thread_time()
            fn()
            warm[k].append(time.thread_time() - c)
    print(f"median thread CPU ms per window ({w} frames, last {n}); cold = after a {a.gap_ms:g} ms gap, alternating")
    for k in calls:
        print(f"  {k:40s} cold {1e3 * np.median(cold[k]):6.3f}  warm {1e3 * np.median(warm[k]):6.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
