"""``b2h-robot demo``: the main job on built-in defaults, no hardware, no download."""

from __future__ import annotations

import argparse

NAME = "demo"
HELP = "the demo: a generated arm-motion clip through the default model to a simulated upper-body robot"
DESCRIPTION = """\
Generates an arm-motion clip with the project's procedural gesture generator (fixed seed), streams it
through the node exactly as a live source would (windowed inference with the default lookahead,
blending, retargeting and safety for both LEAP hands), drives the MuJoCo upper-body robot
(mujoco:upper_body?hand=leap: its arms follow the input arms, its hands the retargeted commands) when
mujoco is installed, and writes to --out:

  input_arms.npz      the generated arm clip (the demo's input)
  recording.npz       the node's recording: arms, predicted hands, LEAP joint commands (record sink)
  recording.mcap      the same as ROS 2 messages (JointState, TFMessage, metrics): open it in Foxglove
                      (needs the mcap extra; docs/ros2.md)
  demo.mp4            the robot gesturing, 1280 x 720, the input arms as an inset (needs the sim extra)
  demo_frame.png      one frame of demo.mp4
  demo_plot.png       arms, predicted finger flexion and robot joint commands over time
  metrics.json        the node's metrics (latency per stage, counters)

Runs on virtual time (as fast as the CPU allows), well under a minute on a laptop. --out must be a new or
empty folder or a previous demo's output (its files are replaced); any other folder is refused before the run.
"""

DEMO_STYLE_SEED = 7
DEMO_CLIP_SEED = 2024
DEMO_STYLE_INDEX = 0
DEMO_VIDEO = {"width": 1280, "height": 720, "fps": 24}
DEMO_FRAME_AT = 0.39  # demo_frame.png: the video frame at this share of its length
#: What the demo writes into --out (and the temporary files it writes them through).
DEMO_OUTPUTS = ("input_arms.npz", "recording.npz", "recording.mcap", "demo.mp4", "demo_frame.png", "demo_plot.png",
                "metrics.json")
_DEMO_TEMPORARY = ("input_arms.npz.tmp.npz", "recording.npz.tmp.npz", "metrics.json.tmp")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--seconds", type=float, default=12.0, help="length of the generated clip (default 12 s)")
    p.add_argument("--no-sim", action="store_true", help="skip the MuJoCo scene even when mujoco is installed")
    p.add_argument("--rate", type=float, default=30.0, help="node tick rate in Hz (default 30)")


def demo_clip(seconds: float):
    """The demo's arm-motion clip: the procedural generator at a fixed style and seed."""
    from b2h_robot.synth import generate_clip, sample_styles

    style = sample_styles(DEMO_STYLE_INDEX + 1, seed=DEMO_STYLE_SEED)[DEMO_STYLE_INDEX]
    clip = generate_clip(style, seconds=seconds, seed=DEMO_CLIP_SEED)
    clip.meta = dict(clip.meta, demo={"style_seed": DEMO_STYLE_SEED, "clip_seed": DEMO_CLIP_SEED})
    clip.hands = None  # the demo's input is arms only; the node predicts the hands
    return clip


def plot_recording(rec_path, out_png, title: str = "b2h-robot demo") -> None:
    """Arms, predicted finger flexion and robot joint commands of a recording, over time."""
    import numpy as np

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise RuntimeError("the demo plot needs matplotlib: pip install 'b2h-robot[viz]'") from None
    from b2h_robot.formats.clip import load_clip
    from b2h_robot.skeleton.anatomy import decompose_hand
    from b2h_robot.skeleton.joints import ARM_JOINTS, FINGERS
    from b2h_robot.skeleton.rotations import rotation_angle

    clip = load_clip(rec_path)
    t = clip.extra["t_s"]
    robot_keys = sorted(k for k in clip.extra if k.startswith("robot_"))
    n_rows = 3 + len(robot_keys)
    fig, axes = plt.subplots(n_rows, 1, figsize=(11, 2.2 * n_rows), sharex=True)
    ax = axes[0]
    ang = np.degrees(rotation_angle(clip.arms.astype(np.float64)))
    for j, name in enumerate(ARM_JOINTS):
        ax.plot(t, ang[:, j], lw=1, label=name)
    ax.set_ylabel("arm rotation (deg)")
    ax.legend(ncol=3, fontsize=7, loc="upper right")
    ax.set_title(title)
    for side in (0, 1):
        ax = axes[1 + side]
        flex, _, _ = decompose_hand(clip.hands[:, side].astype(np.float64), side)
        for f, name in enumerate(FINGERS):
            ax.plot(t, np.degrees(flex[:, f].sum(axis=-1)), lw=1, label=name)
        ax.set_ylabel(f"{'left' if side == 0 else 'right'} flexion\n(deg, sum of 3 joints)", fontsize=8)
        ax.legend(ncol=5, fontsize=7, loc="upper right")
    status = clip.extra.get("status")
    for k, key in enumerate(robot_keys):
        ax = axes[3 + k]
        q = clip.extra[key]
        names = clip.meta.get(key, [str(i) for i in range(q.shape[1])])
        for j in range(q.shape[1]):
            ax.plot(t, np.degrees(q[:, j]), lw=0.8, label=names[j])
        ax.set_ylabel(f"{key[6:]}\ncommand (deg)", fontsize=8)
        ax.legend(ncol=8, fontsize=6, loc="upper right")
    if status is not None:
        not_ok = status != 0
        for a in axes:
            a.fill_between(t, 0, 1, where=not_ok, color="0.85", transform=a.get_xaxis_transform(), lw=0)
    axes[-1].set_xlabel("time (s); grey = warm-up / stall / resume")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def _is_demo_output(out) -> bool:
    """Whether the folder ``out`` was written by the demo: its input clip or its metrics carry the demo's marker."""
    import json

    from b2h_robot.formats.clip import load_clip

    try:
        if isinstance(load_clip(out / "input_arms.npz").meta.get("demo"), dict):
            return True
    except (OSError, ValueError):
        pass
    try:
        m = json.loads((out / "metrics.json").read_text())
        return isinstance(m, dict) and isinstance(m.get("demo"), dict)
    except (OSError, ValueError):
        return False


def out_folder_problem(out_arg: str) -> str | None:
    """Why ``--out`` cannot take the demo's files (checked before the run), or None.

    Refused (an empty path is refused before, by :func:`~b2h_robot.common.paths.check_named_path`): a demo output
    path that is a folder or not a regular file, and a folder that holds files but is not a previous demo's output
    (its files would be overwritten).  A previous demo's --out (``scripts/demo.sh`` writes demo_out/ again and
    again) is reused.
    """
    from pathlib import Path

    out = Path(out_arg)
    if not out.is_dir():
        return None  # a new folder (output_folder refuses a file)
    for name in DEMO_OUTPUTS + _DEMO_TEMPORARY:
        f = out / name
        if (f.exists() or f.is_symlink()) and not f.is_file():
            kind = "a folder" if f.is_dir() else "not a regular file"
            return f"--out {out}: {f} is {kind}; the demo writes the file {name} there (move it, or another --out)"
    try:
        held = sorted(q.name for q in out.iterdir())
    except OSError as e:
        return f"--out {out}: cannot list the folder ({e.strerror or e})"
    if not held or _is_demo_output(out):
        return None
    clash = [n for n in DEMO_OUTPUTS if n in held]
    shown = ", ".join(held[:5]) + (", ..." if len(held) > 5 else "")
    would = f"; the demo would overwrite {', '.join(clash)}" if clash else ""
    entries = f"{len(held)} entr{'y' if len(held) == 1 else 'ies'}"
    return (f"--out {out}: the folder is not empty and is not a previous demo's output (it holds {entries}: "
            f"{shown}{would}); give a new or empty folder, or a previous demo's --out")


def run(args: argparse.Namespace) -> int:
    from b2h_robot.common.signals import signals_interrupt

    # SIGTERM (``kill``, ``timeout``) stops the demo as Ctrl-C does, a KeyboardInterrupt: the node's shutdown closes
    # the recordings (without it the process died with a recording.mcap cut in the middle of a record, unreadable,
    # and no recording.npz)
    with signals_interrupt():
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    import json
    import os
    import time
    from pathlib import Path

    from b2h_robot.cli.run import write_metrics
    from b2h_robot.common.paths import check_named_path, output_folder
    from b2h_robot.formats.clip import save_clip
    from b2h_robot.node.build import load_generator
    from b2h_robot.node.config import load_config
    from b2h_robot.node.log import setup_logging
    from b2h_robot.node.loop import RATE_RANGE_HZ, LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sim._mj import available as mujoco_available
    from b2h_robot.sinks.record import RecordSink
    from b2h_robot.sinks.record_mcap import available as mcap_available
    from b2h_robot.sinks.registry import make_sink
    from b2h_robot.sources.replay import ReplaySource

    t_start = time.perf_counter()
    if not 1.0 <= args.seconds <= 600:  # a wrong value: b2h_robot.cli.main reports the ValueError, exit 2
        raise ValueError(f"--seconds must be in [1, 600], got {args.seconds}")
    lo, hi = RATE_RANGE_HZ
    if not lo <= args.rate <= hi:  # the bounds of [node] rate_hz (b2h-robot run)
        raise ValueError(f"--rate must be a number of Hz in [{lo:g}, {hi:g}], got {args.rate}")
    check_named_path(args.out, "--out", "folder", default="demo_out")  # "" would be the current folder
    problem = out_folder_problem(args.out)
    if problem is not None:
        raise ValueError(problem)
    with output_folder(args.out, "--out") as out:  # a file there is refused; no empty folder is left if this fails
        for name in DEMO_OUTPUTS:  # a previous demo's files go first: a run without the video (--no-sim, no
            (out / name).unlink(missing_ok=True)  # mujoco) must not leave the last run's video beside its outputs
        setup_logging("warning", "text")
        cfg = load_config(None)  # the default stream settings (lookahead, blending, stall handling)
        clip = demo_clip(args.seconds)
        input_path = save_clip(clip, out / "input_arms.npz")
    print(f"demo: generated {clip.n_frames} frames ({clip.duration_s:.1f} s) of arm motion -> {input_path}")

    gen = load_generator(cfg.model_path, cfg.model_threads)
    rec = RecordSink(out / "recording.npz", hands=("leap_left", "leap_right"), fps=args.rate)
    sinks = [rec]
    if mcap_available():
        mcap_rec = make_sink(f"record:{out / 'recording.mcap'}")
        mcap_rec.set_rate(args.rate)
        sinks.append(mcap_rec)
    video = None
    if not args.no_sim and mujoco_available():
        os.environ.setdefault("MUJOCO_GL", "egl")
        video = out / "demo.mp4"
        v = DEMO_VIDEO
        sinks.append(make_sink(f"mujoco:upper_body?hand=leap&render={video}&rate={args.rate:g}&fps={v['fps']}"
                               f"&width={v['width']}&height={v['height']}"))  # fmt: skip
    elif not args.no_sim:
        print("demo: mujoco not installed (pip install 'b2h-robot[sim]'): recording and plot only")
    stream = StreamingInference(gen, cfg.stream, rate_hz=args.rate)
    driver = StreamDriver(ReplaySource(clip, speed=0.0, name="replay:demo"), stream)
    node = Node(driver, sinks, LoopConfig(rate_hz=args.rate, status_every_s=0.0))
    metrics = node.run()
    metrics["demo"] = {
        "model": str(gen.path),
        "lookahead_frames": cfg.stream.lookahead_frames,
        "clip_seconds": clip.duration_s,
        "wall_s_total": None,
    }
    plot = out / "demo_plot.png"
    try:
        title = f"b2h-robot demo ({gen.path.name}, lookahead L={cfg.stream.lookahead_frames} frames)"
        plot_recording(out / "recording.npz", plot, title=title)
    except RuntimeError as e:
        print(f"demo: {e}")
        plot = None
    frame_png = None
    if video is not None and video.exists():
        from b2h_robot.sim.render import save_video_frame

        frame_png = save_video_frame(video, out / "demo_frame.png", DEMO_FRAME_AT)
    metrics["demo"]["wall_s_total"] = round(time.perf_counter() - t_start, 2)
    write_metrics(str(out / "metrics.json"), metrics)
    e2e = metrics["latency"].get("tick", {})
    print(f"demo: {metrics['frames_out']} node ticks, tick p50 {e2e.get('p50_ms')} ms / p99 {e2e.get('p99_ms')} ms")
    for p in (out / "recording.npz", out / "recording.mcap", video, frame_png, plot, out / "metrics.json"):
        if p is not None and Path(p).exists():
            print(f"demo: wrote {p}")
    print(json.dumps({"wall_s": metrics["demo"]["wall_s_total"], "failed": metrics["failed"]}))
    return 1 if node.failed else 0
