"""``b2h-robot run``: the streaming node."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "run"
HELP = "run the streaming node: a source -> the generator -> retargeting -> sinks"
DESCRIPTION = """\
Run the node from a config file (configs/default.toml when --config is not given), with any source
and sinks overridable on the command line:

  b2h-robot run --source vmc://127.0.0.1:39539 --sink 'mujoco:upper_body?hand=leap&viewer=1'
  b2h-robot run --config configs/robot_udp.toml --duration 60 --metrics-out metrics.json
  b2h-robot run --source replay:clip.npz?speed=0 --sink record:out.npz?hands=leap_right
  b2h-robot run --duration 60 --profile cpu.md     # CPU time per stage of your configuration

Sources: replay:PATH[?speed=1.0&loop=0] (clip .npz, BVH, SMPL-X, .mcap recording),
vmc://HOST:PORT[?calibration=FILE&calibration_out=FILE], udp://HOST:PORT[?profile=ARM_PROFILE],
ros2:TOPIC?arm=ARM_PROFILE.
Sinks: record:PATH(.npz|.mcap)[?hands=..], mujoco:upper_body?hand=leap[&viewer=1|&render=..],
mujoco:HAND[?render=..], dynamixel:.., feetech:.., ros2:TOPIC?hand=..

SIGINT / SIGTERM stop the node cleanly: every sink goes to rest and is released, recordings and
--metrics-out are written.  SIGUSR1 asks a VMC source to capture its T-pose calibration from the next
frame.  Logs are JSON lines on stderr (--log-format text for people).  Docs: docs/node.md.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="node config TOML (default: configs/default.toml)")
    p.add_argument("--source", default=None, help="source URI (overrides [source] uri)")
    p.add_argument("--sink", action="append", default=None, help="sink URI, repeatable (replaces [sinks] uris)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--metrics-out", default=None, help="write metrics JSON here at exit")
    p.add_argument("--profile", default=None, metavar="PATH",
                   help="account CPU time per stage (loop and inference threads) and write the table here at exit "
                        "(markdown; .json for JSON); costs about 1 us per stage per tick")
    p.add_argument("--rate", type=float, default=None, help="tick rate in Hz, 30..120 (overrides [node] rate_hz)")
    p.add_argument("--lookahead", type=int, default=None, help="lookahead frames (overrides [stream])")
    p.add_argument("--mode", choices=("stream", "planned"), default=None, help="overrides [model] mode")
    p.add_argument("--ood-prior", choices=("on", "off"), default=None,
                   help="ease the hands toward rest on unfamiliar arm motion ([stream] ood_prior; default on)")
    p.add_argument("--model", default=None,
                   help="ONNX model file, or a shipped model: default, small (docs/model-card.md)")
    p.add_argument("--log-format", choices=("json", "text"), default=None)
    p.add_argument("--log-level", choices=("debug", "info", "warning", "error"), default=None)


def _apply_overrides(cfg, args):
    import dataclasses
    import math

    from b2h_robot.common.validate import ConfigError
    from b2h_robot.node.loop import RATE_RANGE_HZ

    if args.source is not None:
        cfg.source = args.source
    if args.sink is not None:
        cfg.sinks = list(args.sink)
    if args.mode is not None:
        cfg.mode = args.mode
    if cfg.mode == "planned" and not cfg.source.startswith("replay:"):
        raise ConfigError(f"--mode planned needs a replay: source, got {cfg.source!r}")
    if args.model is not None:
        cfg.model_path = args.model
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ConfigError(f"--duration must be a positive number of seconds, got {args.duration:g}")
        cfg.loop = dataclasses.replace(cfg.loop, duration_s=args.duration)
    if args.rate is not None:
        lo, hi = RATE_RANGE_HZ
        if not (math.isfinite(args.rate) and lo <= args.rate <= hi):
            raise ConfigError(f"--rate must be in [{lo:g}, {hi:g}] Hz, got {args.rate:g}")
        cfg.loop = dataclasses.replace(cfg.loop, rate_hz=args.rate)
    if args.lookahead is not None:
        cfg.stream = dataclasses.replace(cfg.stream, lookahead_frames=args.lookahead)
    if args.ood_prior is not None:
        cfg.stream = dataclasses.replace(cfg.stream, ood_prior=args.ood_prior == "on")
    if args.log_format is not None:
        cfg.log_format = args.log_format
    if args.log_level is not None:
        cfg.log_level = args.log_level
    # --lookahead: checked against the model's streaming window once the model is loaded (build_node), the bound that
    # applies; the rest of [stream] here
    stream = cfg.stream if args.lookahead is None else dataclasses.replace(cfg.stream, lookahead_frames=0)
    cfg.loop.validate()  # --duration and --rate checked above: what is wrong here is the config file's
    try:
        stream.validate()
    except ValueError as e:
        raise ConfigError(f"--lookahead: {e}") from None
    return cfg


def refuse_overwriting(cfg, args, node) -> None:
    """A ValueError when one of the run's output files (a recording, a video or its PNG folder, ``--metrics-out``,
    ``--profile``, a VMC calibration) is one of its inputs (the replayed clip, the config, the model, an arm profile)
    or another of its outputs: checked before anything is opened or written."""
    from b2h_robot.common.paths import refuse_overwriting_inputs
    from b2h_robot.model import model_path

    inputs, outputs = node.file_paths()  # the source's files, the sinks' outputs
    for flag, path in (("--metrics-out", args.metrics_out), ("--profile", args.profile)):
        if path is not None and path.strip():  # an empty path is refused by name later (check_named_path)
            outputs.append((flag, Path(path)))
    if cfg.path is not None:
        inputs.append(("the config file", Path(cfg.path)))
    inputs.append(("the model", model_path(cfg.model_path)))
    refuse_overwriting_inputs(outputs, inputs)


def write_metrics(path: str, metrics: dict) -> None:
    import json
    from pathlib import Path

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(metrics, indent=2, sort_keys=True, default=str) + "\n")
    tmp.replace(p)


def write_profile(path: str, profile) -> None:
    import json
    from pathlib import Path

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(profile.as_dict(), indent=2) + "\n" if p.suffix.lower() == ".json" else profile.table()
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(p)


def run(args: argparse.Namespace) -> int:
    import signal
    import sys

    from b2h_robot.node.build import build_node
    from b2h_robot.node.config import load_config
    from b2h_robot.node.log import log_event, setup_logging

    # a config, source or sink that is wrong, a file that is not there, an output path that cannot be written, a port
    # that cannot be bound: a ValueError (ConfigError, UriError) or an OSError, which b2h_robot.cli.main reports in
    # one line, exit 2 (nothing is opened before node.run, which closes what it opened)
    cfg = _apply_overrides(load_config(args.config), args)
    setup_logging(cfg.log_level, cfg.log_format)
    origin = cfg.path or "[stream]"
    where = "--lookahead" if args.lookahead is not None else f"{origin}: stream.lookahead_frames"
    node = build_node(cfg, lookahead_option=where, window_option=f"{origin}: stream.window_frames")
    refuse_overwriting(cfg, args, node)  # nothing is opened or written yet

    def _stop(signum, _frame):
        log_event("signal", signal=signal.Signals(signum).name)
        node.stop()

    from b2h_robot.bus.port import BusError
    from b2h_robot.common.paths import CreatedFolders
    from b2h_robot.common.signals import ignore_signals_while_exiting

    made = CreatedFolders()  # the folders --metrics-out and --profile made: removed again while empty if the run fails
    with made.removed_on_failure():
        for flag, path in (("--metrics-out", args.metrics_out), ("--profile", args.profile)):
            if path is not None:  # refused before the run, not after it (the metrics and the profile would be lost);
                made.check_output_path(path, flag)  # an empty path too (check_named_path), not taken for no file
        profile = node.enable_profile() if args.profile else None
        handled = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGUSR1] if hasattr(signal, "SIGUSR1") else [])
        before = {sig: signal.getsignal(sig) for sig in handled}  # put back at the end: run() called in a process
        signal.signal(signal.SIGINT, _stop)  # that goes on (tests, a program of the user's) keeps its own handlers
        signal.signal(signal.SIGTERM, _stop)
        if hasattr(signal, "SIGUSR1"):
            signal.signal(signal.SIGUSR1, lambda s, f: node.request_calibration())
        try:  # a port that cannot be bound, a sink's file or option refused at open: an OSError or ValueError, main's
            try:  # a run refused as it opens (a port held, a bus unplugged) writes no --metrics-out or --profile:
                metrics = node.run()  # nothing ran; the one-line error and the node_stopped log line say why
            except BusError as e:  # a servo hand that cannot be opened or is not fit to move (the message says why):
                # the hardware failing, not a refusal of the input; exit 1
                made.remove_if_empty()
                print(f"b2h-robot run: {e}", file=sys.stderr)
                return 1
            # a signal while the metrics and the profile are written is logged (and node.stop is a no-op now): the
            # files are still written
            if args.metrics_out:
                write_metrics(args.metrics_out, metrics)
            if profile is not None:
                write_profile(args.profile, profile)
                print(profile.table(), file=sys.stderr, end="")
        finally:
            if getattr(args, "_program", False):  # the process ends now: no gap with Python's own handlers, in which a
                ignore_signals_while_exiting()  # second Ctrl-C would raise KeyboardInterrupt (exit 130)
            else:
                for sig, handler in before.items():
                    if handler is not None:  # None: a handler not set from Python, which cannot be put back from here
                        signal.signal(sig, handler)
    return 1 if node.failed else 0
