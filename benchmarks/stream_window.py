"""Streaming error, realism and model cost against the streaming window (``stream.window_frames``).

Each clip is streamed exactly as the node runs it (60 Hz ticks, the default stream config, warm-up and
ease-in included: b2h_robot/node/lookahead.py) with the model running windows of W frames, and scored
with the paper's metric (mean 42-keypoint error after per-hand Procrustes, mm) and the realism measures
of b2h_robot/evaluate/realism.py against the ground truth; the model's CPU time per window is measured
in process (thread CPU time, median of repeated runs): "model ms" for the whole window's output, "node ms"
for the last ``L + 2`` frames only, what the streaming node asks for (cropped in the graph when the file
can).  The model needs a dynamic time axis for W below its trained window
(``b2h-robot export MODEL.onnx --out NEW.onnx --stream-window W``).

    python benchmarks/stream_window.py --model M.onnx --data /tmp/perfcorpus [--windows 64,32,24] [--json]
    python benchmarks/stream_window.py --model default --compare small OTHER.onnx --cost-only   # cost, alternating

Without --data: held-out procedural speakers (``sample_styles(n, seed=4242)``) as in node_lookahead.py;
the real clips in ../shared/data/real are scored too when present (--no-real skips them).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

HELD_OUT_STYLE_SEED = 4242


def _sets(gen, data: list[str] | None, clips: int, seconds: float, real: bool) -> dict[str, list]:
    from b2h_robot.evaluate.dataset import NamedClip, collect_clips, resample_clip

    sets: dict[str, list] = {}
    if data:
        held = collect_clips(data)
        for c in held:
            c.clip = resample_clip(c.clip, gen.fps)
        sets["held-out (" + ", ".join(data) + ")"] = held
    else:
        from b2h_robot.synth import generate_clip, sample_styles

        held = []
        for i, st in enumerate(sample_styles(clips, seed=HELD_OUT_STYLE_SEED)):
            clip = resample_clip(generate_clip(st, seconds=seconds, seed=9000 + i), gen.fps)
            held.append(NamedClip(f"synth_{i}", f"speaker_{i}", clip))
        sets["procedural (held-out speakers)"] = held
    if real:
        from node_lookahead import real_clips  # the sibling benchmark's loader (run from benchmarks/)

        rc = real_clips(gen.fps)
        if rc:
            sets["real clips (../shared/data/real)"] = rc
    return sets


def model_cpu_ms(gen, window: int, repeats: int = 200, last_frames: int | None = None) -> float:
    """Median thread CPU time of one network run at ``window`` frames (back to back, warm); with
    ``last_frames`` only that many output frames are asked for, as the streaming node does (``L + 2``)."""
    g = gen.with_window(window)
    x = g.network_input(np.zeros((window, 6, 3)) + 0.1)[None]
    for _ in range(20):
        g.predict_6d(x, last_frames=last_frames)
    ts = []
    for _ in range(repeats):
        c = time.thread_time()
        g.predict_6d(x, last_frames=last_frames)
        ts.append(time.thread_time() - c)
    return float(np.median(ts) * 1e3)


def node_call_ms(paths: list[str], out_frames: int, rounds: int = 7) -> list[float]:
    """Thread CPU time (ms) of the node's call on each file at its streaming window (:func:`model_cpu_ms` of
    the last ``out_frames`` frames, median of 200 calls), the files alternating round by round; the median
    of the rounds."""
    from b2h_robot.model import HandGenerator

    gens = [HandGenerator(p) for p in paths]
    times: list[list[float]] = [[] for _ in paths]
    for _ in range(rounds):
        for k, g in enumerate(gens):
            times[k].append(model_cpu_ms(g, g.stream_window_frames, last_frames=out_frames))
    return [float(np.median(t)) for t in times]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default=None, help="ONNX generator (default: the shipped model)")
    p.add_argument("--windows", default="64,32", help="comma list of window lengths (frames, multiples of 4)")
    p.add_argument("--lookahead", type=int, default=4)
    p.add_argument("--infer-every", default="0", metavar="K[,K...]",
                   help="comma list of stream.infer_every_ticks values to stream with (0 = the node's default, "
                        "one window per model frame; 4 = one per two model frames at 60 Hz)")
    p.add_argument("--speculate", default="auto", metavar="auto|off|on[,...]",
                   help="comma list of [stream] speculate values to stream with (default auto, the node's: on for "
                        "a model file at one window per model frame)")
    p.add_argument("--blend-ticks", default="0", metavar="B[,B...]",
                   help="comma list of stream.blend_ticks values, ticks (0 = the node's default: max(2, k), "
                        "1.05 times that with speculation)")
    p.add_argument("--data", nargs="+", default=None, help="held-out clips/folders (default: procedural speakers)")
    p.add_argument("--clips", type=int, default=3)
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--no-real", action="store_true")
    p.add_argument("--json", action="store_true")
    p.add_argument("--compare", nargs="+", default=[], metavar="ONNX",
                   help="also time these models' node call, alternating with --model round by round")
    p.add_argument("--rounds", type=int, default=7, help="rounds of the --compare timing (default 7)")
    p.add_argument("--cost-only", action="store_true", help="only the --compare timing, no streaming scores")
    a = p.parse_args(argv)
    if a.compare:
        from b2h_robot.model import model_path

        paths = [str(model_path(m)) for m in [a.model, *a.compare]]
        ms = node_call_ms(paths, a.lookahead + 2, a.rounds)
        print(f"node call (each file's streaming window, last {a.lookahead + 2} frames), one thread, "
              f"median of {a.rounds} alternating rounds:")  # fmt: skip
        for path, m in zip(paths, ms, strict=True):
            print(f"  {m:7.3f} ms  x{m / ms[0]:5.2f}  {path}")
        if a.cost_only:
            return 0
    elif a.cost_only:
        p.error("--cost-only needs --compare")

    from b2h_robot.evaluate.realism import realism_stats, summarise
    from b2h_robot.evaluate.report import evaluate
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.lookahead import StreamingPredictor
    from b2h_robot.node.stream import StreamConfig

    gen = HandGenerator(a.model)
    windows = [int(w) for w in a.windows.split(",")]
    everys = [int(k) for k in a.infer_every.split(",")]
    spec_values = {"off": False, "on": True, "auto": "auto"}
    specs = a.speculate.split(",")
    if not specs or any(x not in spec_values for x in specs):
        p.error(f"--speculate: expected a comma list of auto, off and on, got {a.speculate!r}")
    try:
        blends = [float(b) for b in a.blend_ticks.split(",")]
    except ValueError:
        p.error(f"--blend-ticks: expected a comma list of numbers, got {a.blend_ticks!r}")
    blends = [int(b) if b == int(b) else b for b in blends]
    variants = [(w, k, x, b) for w in windows for k in everys for x in specs for b in blends]

    def key(w: int, k: int, spec: str = "off", b: float = 0) -> str:
        return (f"W{w}" if k == 0 else f"W{w}k{k}") + {"off": "", "on": "s", "auto": "a"}[spec] + (f"b{b}" if b else "")

    sets = _sets(gen, a.data, a.clips, a.seconds, not a.no_real)
    out: dict = {"model": str(gen.path), "lookahead": a.lookahead, "sets": {}, "model_cpu_ms": {},
                 "model_cpu_ms_node": {}, "node_out_frames": a.lookahead + 2}  # fmt: skip
    for w in windows:
        out["model_cpu_ms"][w] = round(model_cpu_ms(gen, w), 3)
        # the node's own call: the window's last L + 2 frames (cropped in the graph when it can)
        out["model_cpu_ms_node"][w] = round(model_cpu_ms(gen, w, last_frames=a.lookahead + 2), 3)
    for name, clips in sets.items():
        preds = {
            key(w, k, x, b): StreamingPredictor(
                gen, a.lookahead,
                config=StreamConfig(window_frames=w, infer_every_ticks=k, speculate=spec_values[x], blend_ticks=b),
            )
            for w, k, x, b in variants
        }
        hands = {k: [pr(c.clip.arms) for c in clips] for k, pr in preds.items()}
        cached = {k: iter(v) for k, v in hands.items()}
        rep = evaluate(clips, {k: (lambda arms, it=cached[k]: next(it)) for k in preds})
        rows = {}
        for k in preds:
            err = np.concatenate([r.errors_mm[k] for r in rep.clips])
            steady = np.concatenate([r.errors_mm[k][64:] for r in rep.clips])
            real = summarise(realism_stats(h, c.clip.hands, gen.fps) for h, c in zip(hands[k], clips, strict=True))
            rows[k] = {"mm": round(float(err.mean()), 3), "steady_mm": round(float(steady.mean()), 3),
                       "speed_ratio": real.speed_ratio, "jerk_ratio": real.jerk_ratio,
                       "high_freq_pct": real.high_freq_pct, "out_of_range_pct": real.out_of_range_pct}  # fmt: skip
        out["sets"][name] = {"clips": len(clips), "frames": int(sum(c.clip.n_frames for c in clips)), "rows": rows}
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"model {out['model']}, lookahead {a.lookahead}, 60 Hz ticks, default stream config")
    for name, res in out["sets"].items():
        print(f"\n{name}: {res['clips']} clips, {res['frames']} frames")
        print(f"{'W':>4s} {'k':>2s} {'spec':>4s} {'b':>4s} {'model ms':>9s} {'node ms':>8s} {'error mm':>9s} "
              f"{'steady':>7s} {'speed':>6s} {'jerk':>6s} {'hf %':>6s} {'oor %':>6s}")
        for w, k, x, b in variants:
            r = res["rows"][key(w, k, x, b)]
            print(f"{w:4d} {k or '-':>2} {x:>4s} {b or '-'!s:>4} "
                  f"{out['model_cpu_ms'][w]:9.3f} {out['model_cpu_ms_node'][w]:8.3f} "
                  f"{r['mm']:9.3f} {r['steady_mm']:7.3f} {r['speed_ratio']:6.3f} {r['jerk_ratio']:6.3f} "
                  f"{r['high_freq_pct']:6.2f} {r['out_of_range_pct']:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
