"""Export a trained generator (with its standardisation) to the b2h-robot ONNX form."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch

from b2h_robot.model import metadata as md
from b2h_robot.skeleton import arm_input
from b2h_robot.train.nets import StandardisedGenerator

OPSET = 17


class _BodyOnly(torch.nn.Module):
    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, arms_6d: torch.Tensor) -> torch.Tensor:
        return self.model(arms_6d)


def export_onnx(
    model: torch.nn.Module,
    out: str | Path,
    *,
    in_dim: int,
    image_dim: int,
    fps: float,
    window_frames: int,
    training_data: dict[str, Any],
    config: dict[str, Any],
    eval_scores: dict[str, Any] | None = None,
    representation: str = arm_input.LEGACY,
    ood: dict[str, Any] | None = None,
) -> Path:
    """Write ``model`` (network input ``(B, T, in_dim)`` -> raw 6D hands) as ONNX with b2h metadata.

    ``representation``: the arm input the model was trained on (:mod:`b2h_robot.skeleton.arm_input`);
    ``in_dim`` must be its channel count.  A model whose ``training_data`` holds a non-commercial dataset gets its
    notice printed on stderr, once, naming the file.

    ``model`` is usually a :class:`StandardisedGenerator`; the official-checkpoint converter passes
    its own wrapper with the skeleton mapping in the graph.  The batch axis is dynamic, the window
    length is fixed.  ``ood``: the out-of-distribution statistics (:meth:`OodStats.to_dict`) for
    ``b2h.ood``; without them the runtime's prior is off for this model.
    """
    out = Path(out)
    if arm_input.input_dim(representation) != in_dim:
        raise ValueError(f"in_dim={in_dim} but arm input {representation!r} has {arm_input.input_dim(representation)}")
    was_training = model.training
    model.eval()
    x = torch.zeros(1, window_frames, in_dim)
    names = [md.INPUT_NAME]
    dyn = {md.INPUT_NAME: {0: "batch"}, md.OUTPUT_NAME: {0: "batch"}}
    if image_dim > 0:
        args: tuple = (x, torch.zeros(1, window_frames, image_dim))
        names.append(md.IMAGE_INPUT_NAME)
        dyn[md.IMAGE_INPUT_NAME] = {0: "batch"}
        wrapped: torch.nn.Module = model
    else:
        args = (x,)
        wrapped = _BodyOnly(model).eval()  # a new Module starts in train mode; the exporter restores it
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notice
        torch.onnx.export(
            wrapped,
            args,
            buf,
            dynamo=False,
            input_names=names,
            output_names=[md.OUTPUT_NAME],
            dynamic_axes=dyn,
            opset_version=OPSET,
            do_constant_folding=True,
        )
    model.train(was_training)
    proto = onnx.load_from_string(buf.getvalue())
    set_metadata(
        proto,
        md.encode_metadata(
            fps=fps,
            window_frames=window_frames,
            image_dim=image_dim,
            training_data=training_data,
            config=config,
            eval_scores=eval_scores,
            representation=representation,
            ood=ood,
        ),
    )
    proto.producer_name = "b2h-robot"
    onnx.checker.check_model(proto)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(proto, out)
    from b2h_robot.formats.datasets import non_commercial_notice

    notice = non_commercial_notice(training_data)  # once per file written, by export, train --export, import-official
    if notice:
        print(f"{out}: {notice}", file=sys.stderr)
    return out


def save_model(proto: onnx.ModelProto, path: str | Path) -> Path:
    """Write ``proto`` to ``path`` whole or not at all: into a temporary file next to it (``NAME.<pid>.tmp``, in the
    same folder so that the rename stays on one file system), flushed to disk, then ``os.replace``'d over ``path``.
    A write that fails (a full disk, a file size limit) or is interrupted (Ctrl-C, SIGTERM) removes the temporary
    and leaves an existing ``path`` as it was; the OSError names ``path``.  A ``path`` that is a symbolic link is
    written through (its target replaced), and an existing file's permissions are kept.  Every ONNX file this module
    writes goes through here."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    existed = target.is_file()
    tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            onnx.save(proto, f)
            f.flush()
            os.fsync(f.fileno())
        if existed:
            shutil.copymode(target, tmp)
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            kept = "the existing file is unchanged" if existed else "nothing was written"
            raise OSError(f"{path}: the ONNX model could not be written ({e.strerror or e}); {kept}") from e
        raise
    return path


def set_metadata(proto: onnx.ModelProto, values: dict[str, str]) -> None:
    """Replace or add ``metadata_props`` entries."""
    existing = {p.key: p for p in proto.metadata_props}
    for k, v in values.items():
        if k in existing:
            existing[k].value = v
        else:
            e = proto.metadata_props.add()
            e.key, e.value = k, v


def update_eval_scores(path: str | Path, scores: dict[str, Any], out: str | Path | None = None) -> Path:
    """Add evaluation scores to an exported model's ``b2h.eval`` metadata (in place by default).

    ``scores``: label -> that evaluation's entry.  What ``b2h.eval`` holds already is kept (the other labels, and
    anything else in it); an entry of the same label is replaced, and a note on stderr names the replaced labels."""
    import json

    proto = onnx.load(str(path))
    raw = next((p.value for p in proto.metadata_props if p.key == md.KEY_EVAL), "")
    merged: dict[str, Any] = {}
    if raw.strip():
        try:
            merged = json.loads(raw)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: its {md.KEY_EVAL} metadata is not JSON ({e.msg}); it would be lost, "
                             "nothing written") from None
        if not isinstance(merged, dict):
            raise ValueError(f"{path}: its {md.KEY_EVAL} metadata is a JSON {type(merged).__name__}, not an object "
                             "of evaluations by label; nothing written")
    replaced = [k for k in scores if k in merged]
    merged.update(scores)
    set_metadata(proto, {md.KEY_EVAL: json.dumps(merged, sort_keys=True)})
    target = Path(out) if out is not None else Path(path)
    save_model(proto, target)
    if replaced:
        kept = len(merged) - len(scores)
        print(f"note: {target}: {md.KEY_EVAL} scores replaced for {', '.join(map(repr, replaced))} "
              f"({kept} other entr{'y' if kept == 1 else 'ies'} kept)", file=sys.stderr)
    return target


def export_standardised(model: StandardisedGenerator, out: str | Path, **kw: Any) -> Path:
    cfg = model.generator.config
    return export_onnx(model, out, in_dim=cfg.in_dim, image_dim=cfg.image_dim, config=cfg.to_dict(), **kw)


def export_checkpoint(ckpt: str | Path, out: str | Path, eval_scores: dict[str, Any] | None = None) -> Path:
    """Export a :class:`~b2h_robot.train.trainer.Trainer` checkpoint (``best.pt`` / ``last.pt``) to ONNX."""
    from b2h_robot.train.trainer import load_checkpoint, model_from_checkpoint

    ck = load_checkpoint(ckpt)
    model, cfg = model_from_checkpoint(ck)
    training_data = dict(ck.get("data", {}))
    training_data.update(
        {
            "epochs": int(ck["epoch"]),
            "train_seconds": round(float(ck["train_seconds"]), 1),
            "best_val_l1_standardised": float(ck["best_val"]),
            "train_config": cfg.to_dict(),
        }
    )
    path = export_standardised(
        model,
        out,
        fps=cfg.fps,
        window_frames=cfg.window,
        training_data=training_data,
        eval_scores=eval_scores,
        representation=cfg.arm_input,
        ood=ck.get("ood"),
    )
    return path


#: Fewer fitting windows than this get a note from :func:`update_ood_stats` (the shipped models': 20 000).
FEW_OOD_WINDOWS = 500


def update_ood_stats(path: str | Path, train_paths: list[str | Path], out: str | Path | None = None) -> Path:
    """Fit the out-of-distribution statistics of a model from its training clips and write ``b2h.ood``.

    For models whose checkpoint predates the statistics (the trainer now stores them, and
    :func:`export_checkpoint` writes them).  The clips are cut into the model's windows (hop half
    a window) and converted to the network input by the runtime itself
    (:class:`~b2h_robot.model.HandGenerator`), so the statistics follow whatever arm representation
    the model reads.  Standardisation: the channel mean and std of these frames (the trainer's
    formula); clips alternate into fitting and calibration (every fifth clip calibrates) so the
    easing thresholds come from windows the covariance was not fitted on.
    """
    import json

    import numpy as np

    from b2h_robot.evaluate.dataset import collect_clips, resample_clip, window_starts
    from b2h_robot.model import HandGenerator
    from b2h_robot.model.ood import fit_ood_stats

    gen = HandGenerator(path)
    w = gen.window_frames
    fit, cal = [], []
    for i, nc in enumerate(collect_clips(train_paths)):
        c = resample_clip(nc.clip, gen.fps)
        starts = window_starts(c.n_frames, w, w // 2)
        if not starts:
            continue
        x = gen.network_input(c.arms)
        (cal if i % 5 == 4 else fit).extend(x[s : s + w] for s in starts)
    if len(fit) < 2:
        raise ValueError(f"{train_paths}: fewer than 2 windows of {w} frames to fit the OOD statistics on")
    if len(fit) < FEW_OOD_WINDOWS:
        print(f"note: b2h.ood fitted on only {len(fit)} windows of {w} frames ({len(cal)} to calibrate; the shipped "
              "models' on 20 000): its distances, and so the easing toward the relaxed hand, will be noisy; give "
              "more of the model's training clips", file=sys.stderr)  # fmt: skip
    xf = np.stack(fit).astype(np.float64)
    flat = xf.reshape(-1, xf.shape[-1])
    mean_x, std_x = flat.mean(0), np.maximum(flat.std(0), 1e-3)
    zc = (np.stack(cal) - mean_x) / std_x if cal else None
    stats = fit_ood_stats((xf - mean_x) / std_x, mean_x, std_x, z_calibration=zc,
                          calibration="every fifth training clip, held out of the fit" if cal else None)
    proto = onnx.load(str(path))
    set_metadata(proto, {md.KEY_OOD: json.dumps(stats.to_dict())})
    target = Path(out) if out is not None else Path(path)
    save_model(proto, target)
    return target


def standardised_from_onnx(path: str | Path) -> StandardisedGenerator:
    """Rebuild the torch model from an exported b2h ONNX file (same weights; for benchmarks and checks).

    Works for models written by :func:`export_standardised` (the initialisers keep the parameter
    names; the exporter merges initialisers with identical values, so a freshly initialised,
    untrained network cannot be rebuilt); the official-checkpoint wrapper is not rebuilt.
    """
    import json

    import numpy as np
    from onnx import numpy_helper

    from b2h_robot.train.nets import Generator, GeneratorConfig

    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in proto.metadata_props}
    cfg_d = json.loads(meta.get(md.KEY_CONFIG, "{}"))
    if "adapter" in cfg_d:
        raise ValueError(f"{path}: built by {cfg_d['adapter']}; only models from `b2h-robot export` can be rebuilt")
    fields = GeneratorConfig.__dataclass_fields__
    cfg = GeneratorConfig.from_dict({k: v for k, v in cfg_d.items() if k in fields})
    gen = Generator(cfg)
    dims = {"mean_x": cfg.in_dim, "std_x": cfg.in_dim, "mean_y": cfg.out_dim, "std_y": cfg.out_dim}
    zeros = {k: torch.zeros(n) for k, n in dims.items()}
    model = StandardisedGenerator(gen, **zeros)
    sd = {}
    for init in proto.graph.initializer:
        name = init.name.removesuffix(FP16_SUFFIX).removeprefix("model.")
        sd[name] = torch.from_numpy(np.array(numpy_helper.to_array(init), dtype=np.float32))
    result = model.load_state_dict(sd, strict=False)
    missing = [k for k in result.missing_keys if not k.endswith("num_batches_tracked")]
    # skip1/skip2 are pruned from a graph exported with bottleneck_path=False (dead code there)
    if missing and cfg.bottleneck_path:
        raise ValueError(f"{path}: cannot rebuild the torch model, missing weights {missing[:6]}")
    return model.eval()


FP16_SUFFIX = "__fp16"


def fp16_weights_copy(src: str | Path, dst: str | Path, min_size: int = 1024) -> Path:
    """Copy of an exported model with its large float32 weights stored as float16.

    Each such initialiser becomes a float16 initialiser plus a ``Cast`` to float32, which
    onnxruntime folds at session start: the file is about half the size, compute stays float32, and
    the only change is the rounding of the weights to float16 (measure its cost with ``b2h-robot eval``).
    """
    import numpy as np
    from onnx import numpy_helper

    proto = onnx.load(str(src))
    inits, casts = [], []
    for init in proto.graph.initializer:
        arr = numpy_helper.to_array(init)
        if arr.dtype == np.float32 and arr.size >= min_size:
            half = numpy_helper.from_array(arr.astype(np.float16), init.name + FP16_SUFFIX)
            inits.append(half)
            casts.append(onnx.helper.make_node("Cast", [half.name], [init.name], to=onnx.TensorProto.FLOAT))
        else:
            inits.append(init)
    del proto.graph.initializer[:]
    proto.graph.initializer.extend(inits)
    nodes = list(proto.graph.node)
    del proto.graph.node[:]
    proto.graph.node.extend(casts + nodes)
    set_metadata(proto, {"b2h.weights": "float16 storage, float32 compute"})
    onnx.checker.check_model(proto)
    save_model(proto, dst)
    return Path(dst)


def fp32_weights_copy(src: str | Path, dst: str | Path) -> Path:
    """Undo :func:`fp16_weights_copy`: float32 initialisers (the float16-rounded values) and no Casts."""
    import numpy as np
    from onnx import numpy_helper

    proto = onnx.load(str(src))
    half = {i.name: i for i in proto.graph.initializer if i.name.endswith(FP16_SUFFIX)}
    keep_nodes, new_inits = [], [i for i in proto.graph.initializer if i.name not in half]
    for node in proto.graph.node:
        if node.op_type == "Cast" and len(node.input) == 1 and node.input[0] in half:
            arr = numpy_helper.to_array(half[node.input[0]]).astype(np.float32)
            new_inits.append(numpy_helper.from_array(arr, node.output[0]))
        else:
            keep_nodes.append(node)
    del proto.graph.initializer[:]
    proto.graph.initializer.extend(new_inits)
    del proto.graph.node[:]
    proto.graph.node.extend(keep_nodes)
    set_metadata(proto, {"b2h.weights": "float32"})
    onnx.checker.check_model(proto)
    save_model(proto, dst)
    return Path(dst)


def constant_weights_proto(path: str | Path) -> onnx.ModelProto:
    """The model at ``path`` with each ``Unsqueeze`` of an initialiser by constant axes folded into an initialiser:
    the decoder tail's convolutions run as 2D ones (train.export._as_2d_convs) on an unsqueezed weight, which
    onnxruntime folds at session start but its quantiser wants as an initialiser (``bench --variants``)."""
    from onnx import numpy_helper

    proto = onnx.load(str(path))
    g = proto.graph
    inits = {i.name: i for i in g.initializer}
    kept = []
    for node in g.node:
        if node.op_type == "Unsqueeze" and len(node.input) == 2 and all(i in inits for i in node.input):
            arr = numpy_helper.to_array(inits[node.input[0]])
            for axis in sorted(int(a) for a in numpy_helper.to_array(inits[node.input[1]]).ravel()):
                arr = np.expand_dims(arr, axis)
            g.initializer.append(numpy_helper.from_array(arr, node.output[0]))
        else:
            kept.append(node)
    del g.node[:]
    g.node.extend(kept)
    return proto


def is_onnx_model(path: str | Path) -> bool:
    """Whether ``path`` names an ONNX model rather than a training checkpoint: an .onnx name (any case), or a file
    whose bytes parse as an ONNX model with a graph (a protobuf starting with its ir_version field, 0x08: a
    checkpoint starts with a zip's ``PK`` or a pickle's 0x80)."""
    path = Path(path)
    if path.suffix.lower() == ".onnx":
        return True
    try:
        with path.open("rb") as f:
            if f.read(1) != b"\x08":
                return False
        return len(onnx.load(str(path), load_external_data=False).graph.node) > 0
    except Exception:  # not readable, not a protobuf, not ONNX: not an ONNX model (the checkpoint reader says what)
        return False


def dynamic_time_copy(src: str | Path, dst: str | Path, stream_window_frames: int | None = None) -> Path:
    """Copy of an exported model whose time axis is dynamic, optionally recommending a streaming window.

    Only the declared shapes change (``time`` instead of the window length on the inputs and the output):
    the network is convolutional with a scale-2 ``Resize``, so it runs any multiple of 4 frames, and at the
    trained window it computes what the original does to float32 rounding (checked here, also for the last
    few frames alone, which is all the cropped decoder tail computes when asked).  ``stream_window_frames``
    goes into the metadata (``b2h.stream_window_frames``): the window the streaming node then runs by
    default; choose it by scoring the streaming error at several windows (``benchmarks/stream_window.py``).
    """
    import numpy as np
    import onnxruntime as ort

    proto = onnx.load(str(src))
    meta = {p.key: p.value for p in proto.metadata_props}
    window = int(meta[md.KEY_WINDOW])
    for v in list(proto.graph.input) + list(proto.graph.output):
        dims = v.type.tensor_type.shape.dim
        if len(dims) >= 2:
            dims[1].ClearField("dim_value")
            dims[1].dim_param = "time"
    _crop_decoder_tail(proto)
    if stream_window_frames is not None:
        sw = int(stream_window_frames)
        if sw <= 0 or sw % 4 or sw > window:
            raise ValueError(f"stream_window_frames must be a positive multiple of 4 up to {window}, got {sw}")
        set_metadata(proto, {md.KEY_STREAM_WINDOW: str(sw)})
    onnx.checker.check_model(proto)
    new = ort.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    old = ort.InferenceSession(str(src), providers=["CPUExecutionProvider"])
    feeds = {i.name: np.random.default_rng(0).standard_normal((1, window, i.shape[2])).astype(np.float32) * 0.3
             for i in old.get_inputs()}  # fmt: skip
    ref = old.run(None, feeds)[0]
    full = new.run(None, {**feeds, md.OUT_FRAMES_NAME: np.array([window], np.int64)})[0]
    if not np.allclose(full, ref, rtol=1e-5, atol=1e-5):  # float32 rounding (the tail runs as 2D convolutions)
        raise ValueError(f"{src}: the graph with a dynamic time axis computes something else at {window} frames")
    for n in sorted({1, 6, window // 2, window - 3, window - 1}):
        last = new.run(None, {**feeds, md.OUT_FRAMES_NAME: np.array([n], np.int64)})[0]
        if last.shape[1] != n or not np.allclose(last, ref[:, -n:], rtol=1e-5, atol=1e-5):  # float32 rounding
            raise ValueError(f"{src}: the graph's last {n} output frames differ from the full window's")
    if stream_window_frames is not None:  # and at the streaming window: its last frames alone against all of it
        short = {k: v[:, -sw:] for k, v in feeds.items()}
        whole = new.run(None, {**short, md.OUT_FRAMES_NAME: np.array([sw], np.int64)})[0]
        last = new.run(None, {**short, md.OUT_FRAMES_NAME: np.array([6], np.int64)})[0]
        if not np.allclose(last, whole[:, -6:], rtol=1e-5, atol=1e-5):
            raise ValueError(f"{src}: at {sw} frames the graph's last 6 output frames differ from the window's")
    out = Path(dst)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(proto, out)
    return out


#: per-frame operations the decoder tail may have between two convolutions (they commute with a crop in time)
_PER_FRAME_OPS = frozenset({"Relu", "LeakyRelu", "BatchNormalization", "Identity"})


def _is_same_conv(node: onnx.NodeProto) -> bool:
    from onnx import helper

    a = {x.name: helper.get_attribute_value(x) for x in node.attribute}
    k = a.get("kernel_shape", [0])[0]
    return len(a.get("kernel_shape", [])) == 1 and k % 2 == 1 and a.get("pads") == [k // 2, k // 2] \
        and a.get("strides", [1]) == [1] and a.get("dilations", [1]) == [1] and a.get("group", 1) == 1


def _decoder_tail(g: onnx.GraphProto) -> list[onnx.NodeProto]:
    """The last Conv and the stride-1 'same' Convs before it that reach it through per-frame ops only, last first."""
    producer = {o: n for n in g.node for o in n.output}
    uses: dict[str, int] = {}
    for n in g.node:
        for i in n.input:
            uses[i] = uses.get(i, 0) + 1
    convs = [n for n in g.node if n.op_type == "Conv"]
    if not convs or not _is_same_conv(convs[-1]):
        name = convs[-1].name if convs else "(none)"
        raise ValueError(f"the last Conv ({name}) is not a stride-1 'same' convolution: cannot crop it")
    chain = [convs[-1]]
    while True:
        x = chain[-1].input[0]
        p = producer.get(x)
        while p is not None and p.op_type in _PER_FRAME_OPS and uses.get(p.output[0], 0) == 1:
            p = producer.get(p.input[0])
        if p is None or p.op_type != "Conv" or not _is_same_conv(p) or uses.get(p.output[0], 0) != 1:
            return chain
        chain.append(p)


def _crop_decoder_tail(proto: onnx.ModelProto) -> None:
    """Let the graph compute only its last ``out_frames`` output frames in its decoder tail.

    The streaming node reads a window's last few frames only, and the decoder tail (the out_dim x out_dim x 7
    final convolution and the convolution before it, both at full time resolution, with per-frame ops
    between) is most of a small network's cost.  Each of those convolutions gets half its kernel of zero
    frames on the left (what its own left padding was) and is sliced to the last ``out_frames + extra + half``
    frames, where ``extra`` is what the convolutions after it need beyond ``out_frames``; with right padding
    only, each then yields exactly the last frames of the original (all of them when the slice reaches the
    start).  A new int64 input ``out_frames`` (shape [1]) selects the count.
    """
    from onnx import TensorProto, helper, numpy_helper

    g = proto.graph
    if any(i.name == md.OUT_FRAMES_NAME for i in g.input):
        raise ValueError(f"the graph already has an {md.OUT_FRAMES_NAME!r} input (already a streaming copy): "
                         "make the copy from the exported full-window file")  # fmt: skip
    tail = _decoder_tail(g)
    g.input.append(helper.make_tensor_value_info(md.OUT_FRAMES_NAME, TensorProto.INT64, [1]))
    g.initializer.extend([
        numpy_helper.from_array(np.array([np.iinfo(np.int64).max], np.int64), "b2h_crop_end"),
        numpy_helper.from_array(np.array([2], np.int64), "b2h_crop_axis"),
    ])  # fmt: skip
    extra = 0
    for j, conv in enumerate(tail):
        half = helper.get_attribute_value(next(a for a in conv.attribute if a.name == "kernel_shape"))[0] // 2
        p = f"b2h_crop{j}"
        g.initializer.extend([
            numpy_helper.from_array(np.array([0, 0, half, 0, 0, 0], np.int64), f"{p}_pads"),
            numpy_helper.from_array(np.array([extra + half], np.int64), f"{p}_more"),
        ])  # fmt: skip
        nodes = [
            helper.make_node("Pad", [conv.input[0], f"{p}_pads"], [f"{p}_padded"], mode="constant"),
            helper.make_node("Add", [md.OUT_FRAMES_NAME, f"{p}_more"], [f"{p}_len"]),
            helper.make_node("Neg", [f"{p}_len"], [f"{p}_start"]),
            helper.make_node("Slice", [f"{p}_padded", f"{p}_start", "b2h_crop_end", "b2h_crop_axis"], [f"{p}_x"]),
        ]
        conv.input[0] = f"{p}_x"
        for a in conv.attribute:
            if a.name == "pads":
                a.CopyFrom(helper.make_attribute("pads", [0, half]))
        i = list(g.node).index(conv)
        for n in reversed(nodes):
            g.node.insert(i, n)
        extra += half
    _as_2d_convs(proto, {c.name for c in tail})


def _as_2d_convs(proto: onnx.ModelProto, names: set[str]) -> None:
    """Run the named 1D convolutions as 2D ones over a height of 1 (the same arithmetic).

    onnxruntime's CPU provider gives 2D convolutions its blocked (NCHWc) kernels, which are about twice as
    fast on the few output frames of the cropped tail as its 1D path (measured on AVX2: 0.61 -> 0.46 ms per
    streaming window of the P = 128 model with the crop).  Unsqueeze/Squeeze around each one.
    """
    from onnx import helper, numpy_helper

    g = proto.graph
    g.initializer.append(numpy_helper.from_array(np.array([2], np.int64), "b2h_height_axis"))
    for conv in [n for n in g.node if n.op_type == "Conv" and n.name in names]:
        a = {x.name: helper.get_attribute_value(x) for x in conv.attribute}
        y = conv.output[0]
        x4, w4, y4 = f"{conv.name}_x2d", f"{conv.name}_w2d", f"{conv.name}_y2d"
        before = [  # the weight's Unsqueeze is folded into a constant when the session loads
            helper.make_node("Unsqueeze", [conv.input[0], "b2h_height_axis"], [x4]),
            helper.make_node("Unsqueeze", [conv.input[1], "b2h_height_axis"], [w4]),
        ]
        after = helper.make_node("Squeeze", [y4, "b2h_height_axis"], [y])
        conv.input[0], conv.input[1], conv.output[0] = x4, w4, y4
        del conv.attribute[:]
        conv.attribute.extend([
            helper.make_attribute("kernel_shape", [1, a["kernel_shape"][0]]),
            helper.make_attribute("pads", [0, a["pads"][0], 0, a["pads"][1]]),
            helper.make_attribute("strides", [1, 1]),
        ])  # fmt: skip
        i = list(g.node).index(conv)
        g.node.insert(i + 1, after)
        for n in reversed(before):
            g.node.insert(i, n)
