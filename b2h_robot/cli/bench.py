"""``b2h-robot bench``: generator latency on one thread, onnxruntime vs PyTorch eager, size, RSS, FLOPs."""

from __future__ import annotations

import argparse
import json
import logging
import platform
import resource
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from b2h_robot.common.paths import CreatedFolders, named_path_arg

NAME = "bench"
HELP = ("benchmark the generator: one full trained window (64 frames for the shipped models) on one thread "
        "(onnxruntime vs PyTorch eager)")
DESCRIPTION = """Latency of one full window of the model's trained length (b2h.window_frames: 64 frames for the
shipped models; batch 1, every output frame) on one thread: p50/p99/mean over --runs runs after --warmup
runs, for onnxruntime (HandGenerator.predict_6d, and predict() with the axis-angle conversions) and,
when torch is installed, for PyTorch eager on the same weights (rebuilt from the ONNX file) in the
same process, interleaved in rounds so that machine noise hits both alike.  Also the model file
size, the process's peak RSS (runtime only, before any variant or torch is loaded, and at the end),
and the FLOPs per window.
This is not the streaming node's call: the node runs the shorter b2h.stream_window_frames window (32
frames for the shipped models) and computes only its last frames (benchmarks/cold_call.py and
benchmarks/node_latency.py time that; docs/performance.md).
With --variants, float32, float16-weight and int8 (dynamic quantisation) copies are written to a
temporary folder, removed at the end (--variants-dir keeps them), and timed too; a variant that cannot
be made or loaded is reported as skipped, with the reason, in the output.  Their accuracy cost is
measured with `b2h-robot eval --model` on the files kept with --variants-dir.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default=None,
                   help="ONNX generator file, or a shipped model: default, small (default: the shipped default)")
    p.add_argument("--runs", type=int, default=1000, help="timed runs per backend (>= 500 recommended)")
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--no-torch", action="store_true", help="skip the PyTorch eager comparison")
    p.add_argument("--variants", action="store_true", help="also time fp16-weight and int8 copies (needs onnx)")
    p.add_argument("--variants-dir", type=named_path_arg("folder"), default=None,
                   help="where to keep the variant files")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def check_variants_dir(folder: Path, made: CreatedFolders | None = None) -> Path:
    """``--variants-dir``: a folder (made if need be, noted in ``made``) that files can be written in; else a
    ValueError naming it."""
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--variants-dir {folder}: a file, expected a folder for the variant models")
    (made or CreatedFolders()).check_output_path(folder / "variant.onnx", "--variants-dir")  # makes it, tries a file
    return folder


def _rss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 1024.0 / 1024.0


def _stats(samples_s: list[float]) -> dict[str, float]:
    import numpy as np

    a = np.asarray(samples_s) * 1e3
    return {
        "p50_ms": round(float(np.percentile(a, 50)), 4),
        "p99_ms": round(float(np.percentile(a, 99)), 4),
        "mean_ms": round(float(a.mean()), 4),
        "min_ms": round(float(a.min()), 4),
        "runs": int(a.size),
    }


def _time_rounds(fns: dict, runs: int, warmup: int, rounds: int = 10) -> dict[str, list[float]]:
    """Interleave the backends in ``rounds`` blocks so drifting machine load affects all of them."""
    for f in fns.values():
        for _ in range(warmup):
            f()
    out: dict[str, list[float]] = {k: [] for k in fns}
    per = max(1, runs // rounds)
    done = 0
    while done < runs:
        n = min(per, runs - done)
        for k, f in fns.items():
            clock = time.perf_counter
            for _ in range(n):
                t0 = clock()
                f()
                out[k].append(clock() - t0)
        done += n
    return out


@contextmanager
def _quiet_root_logger() -> Iterator[None]:
    """onnxruntime's quantiser logs through the root logger ("WARNING:root:Please consider to run pre-processing
    ..."), which also gives the root logger a stderr handler when it has none: both undone afterwards."""
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    root.setLevel(logging.ERROR)
    try:
        yield
    finally:
        root.setLevel(level)
        root.handlers[:] = handlers


def _variants(model_path: Path, folder: Path) -> tuple[dict[str, Path], dict[str, str]]:
    """float32, float16-weight and int8 (dynamic) copies of the model, all from its float32 form; and the variants
    that could not be made, with the reason."""
    from b2h_robot.train.export import constant_weights_proto, fp16_weights_copy, fp32_weights_copy

    folder.mkdir(parents=True, exist_ok=True)
    fp32 = fp32_weights_copy(model_path, folder / (model_path.stem + "_fp32.onnx"))
    out = {"fp32": fp32, "fp16_weights": fp16_weights_copy(fp32, folder / (model_path.stem + "_fp16w.onnx"))}
    skipped: dict[str, str] = {}
    try:
        from onnxruntime.quantization import QuantType, quantize_dynamic

        int8 = folder / (model_path.stem + "_int8.onnx")
        with _quiet_root_logger():
            quantize_dynamic(constant_weights_proto(fp32), str(int8), weight_type=QuantType.QInt8)
        out["int8_dynamic"] = int8
    except Exception as e:  # quantisation support differs between onnxruntime builds
        skipped["int8_dynamic"] = " ".join(str(e).split()) or type(e).__name__
        print(f"int8 variant skipped: {skipped['int8_dynamic']}", file=sys.stderr)
    return out, skipped


def run(args: argparse.Namespace) -> int:
    made = CreatedFolders()  # the --variants-dir folder made: removed again while empty if the benchmark fails
    with made.removed_on_failure(), tempfile.TemporaryDirectory(prefix="b2h_bench_") as scratch:
        return _bench(args, made, Path(scratch))  # the variants without --variants-dir: removed at the end


def _bench(args: argparse.Namespace, made: CreatedFolders, scratch: Path) -> int:
    import numpy as np
    import onnxruntime as ort

    from b2h_robot.model import HandGenerator
    from b2h_robot.model import metadata as md
    from b2h_robot.model.cost import flops_per_window, macs_per_window
    from b2h_robot.model.generator import open_generator

    if args.runs < 1:
        raise ValueError(f"--runs must be >= 1, got {args.runs}")
    if args.warmup < 0:
        raise ValueError(f"--warmup must be >= 0, got {args.warmup}")
    vdir = args.variants_dir
    if vdir is not None and not args.variants:  # it would be ignored: the variants are made only with --variants
        raise ValueError(f"--variants-dir {vdir}: only with --variants (the folder keeps the variant models it "
                         "writes); add --variants or leave --variants-dir out")  # fmt: skip
    if vdir is not None:
        check_variants_dir(vdir, made)  # before the timing
    gen = open_generator(args.model, intra_op_threads=1)
    w = gen.window_frames
    rng = np.random.default_rng(0)
    arms_aa = np.cumsum(rng.normal(0, 0.03, (w, 6, 3)), axis=0)
    x = gen.network_input(arms_aa)[None]
    cfg = gen.metadata.get(md.KEY_CONFIG, {})
    result: dict = {
        "model": str(gen.path),
        "model_file_mb": round(gen.path.stat().st_size / 1e6, 3),
        "window_frames": w,  # the trained window, every output frame: what is timed
        "stream_window_frames": int(gen.stream_window_frames),  # the node's window (not timed here)
        "threads": 1,
        "flops_per_window": flops_per_window(cfg, w),
        "macs_per_window": macs_per_window(cfg, w),
        "onnxruntime_version": ort.__version__,
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "cpu_count": __import__("os").cpu_count(),
    }
    fns = {"onnxruntime": lambda: gen.predict_6d(x), "onnxruntime_predict_aa": lambda: gen.predict(arms_aa)}
    for _ in range(max(1, args.warmup)):
        gen.predict(arms_aa)
    result["peak_rss_mb_runtime_only"] = round(_rss_mb(), 1)  # numpy + onnxruntime + the model, after warm-up
    variant_gens = {}
    if args.variants:
        kept = args.variants_dir is not None
        result["variants_dir"] = str(args.variants_dir) if kept else None
        if not kept:
            result["variants_note"] = "written to a temporary folder, removed at the end (--variants-dir keeps them)"
        paths, skipped = _variants(gen.path, args.variants_dir if kept else scratch)
        for name, path in paths.items():
            try:
                vg = HandGenerator(path, intra_op_threads=1)
            except ValueError as e:
                print(f"variant {name} not loadable: {e}", file=sys.stderr)
                skipped[name] = f"not loadable: {e}"
                continue
            variant_gens[name] = vg
            fns[f"onnxruntime_{name}"] = lambda vg=vg: vg.predict_6d(x)
            y0 = gen.predict_6d(x)
            result[f"{name}_file_mb"] = round(path.stat().st_size / 1e6, 3)
            result[f"{name}_max_abs_diff_6d"] = float(np.abs(vg.predict_6d(x) - y0).max())
            if kept:
                result[f"{name}_path"] = str(path)
        for name, why in skipped.items():
            result[f"{name}_skipped"] = why
    torch_note = None
    if not args.no_torch:
        try:
            import torch

            from b2h_robot.train.export import standardised_from_onnx
        except ImportError:
            torch_note = "torch not installed: eager comparison skipped (pip install 'b2h-robot[train]')"
        else:
            try:
                model = standardised_from_onnx(gen.path)
            except ValueError as e:
                torch_note = f"eager comparison skipped: {e}"
            else:
                torch.set_num_threads(1)
                xt = torch.from_numpy(x)
                with torch.inference_mode():
                    diff = float(np.abs(model(xt).numpy() - gen.predict_6d(x)).max())

                def eager() -> None:
                    with torch.inference_mode():
                        model(xt)

                fns["torch_eager"] = eager
                result["torch_version"] = torch.__version__
                result["torch_vs_onnxruntime_max_abs_diff"] = diff
    timings = _time_rounds(fns, args.runs, args.warmup)
    for k, v in timings.items():
        result[k] = _stats(v)
    if "torch_eager" in result:
        ratio = result["torch_eager"]["p50_ms"] / result["onnxruntime"]["p50_ms"]
        result["eager_over_onnxruntime_p50"] = round(ratio, 2)
    if torch_note:
        result["torch_note"] = torch_note
    result["peak_rss_mb"] = round(_rss_mb(), 1)
    result["frame_budget_60hz_ms"] = round(1000.0 / 60.0, 3)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"model {result['model']} ({result['model_file_mb']} MB), one full {w}-frame window (every output frame; "
          f"the node streams {result['stream_window_frames']}-frame windows), 1 thread")
    print(f"FLOPs per window: {result['flops_per_window'] / 1e6:.1f} M")
    for k in timings:
        s = result[k]
        line = f"p50 {s['p50_ms']:.3f} ms  p99 {s['p99_ms']:.3f} ms  mean {s['mean_ms']:.3f} ms ({s['runs']} runs)"
        print(f"{k:>28}: {line}")
    if "eager_over_onnxruntime_p50" in result:
        print(f"PyTorch eager / onnxruntime (p50): {result['eager_over_onnxruntime_p50']}x")
    if torch_note:
        print(torch_note)
    for k in sorted(k for k in result if k.endswith("_skipped")):
        print(f"variant {k.removesuffix('_skipped')} skipped: {result[k]}")
    if result.get("variants_note"):
        print(f"variants: {result['variants_note']}")
    print(f"peak RSS: {result['peak_rss_mb_runtime_only']} MB runtime only, {result['peak_rss_mb']} MB at the end")
    return 0
