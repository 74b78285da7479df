"""``b2h-robot info``: what this installation holds (hand profiles, MJCF models, configs, models)."""

from __future__ import annotations

import argparse
import json

NAME = "info"
HELP = "list the hand profiles, MuJoCo models, node configs and generator models this installation ships"
DESCRIPTION = """\
Show where the data folders of this installation are and what they hold. Works the same from a
source checkout and from an installed wheel; --json prints one machine-readable object. With
--check it also opens every ONNX model with onnxruntime and prints its metadata, the data it was
trained on and that data's licence; --model PATH does the same for any exported model.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--check", action="store_true", help="open each shipped ONNX model and read its metadata")
    p.add_argument("--model", action="append", default=[], metavar="ONNX",
                   help="also describe this exported model (a path, or a shipped model's name: default, small; "
                        "its training data and their licences); repeatable")


def describe_model(path, option: str = "--model") -> dict:
    """Inputs, outputs, metadata keys, training datasets and licences of one b2h-robot generator.

    The model is opened as ``bench`` opens it (:func:`b2h_robot.model.generator.open_generator`): a folder, a file that
    is not a loadable ONNX model and an ONNX model that is not a b2h-robot generator are one error naming it."""
    from b2h_robot.formats.datasets import licence_lines, non_commercial_notice
    from b2h_robot.model import metadata as md
    from b2h_robot.model.generator import open_generator

    gen = open_generator(path, option)
    training = gen.metadata.get(md.KEY_TRAINING_DATA) or {}
    if not isinstance(training, dict):
        training = {}
    recs = training.get("datasets") or []
    return {
        **gen.graph_io(),
        "datasets": [{k: r.get(k) for k in ("dataset", "title", "layout", "licence", "non_commercial", "split")}
                     for r in recs],
        "licence": licence_lines(training),
        "non_commercial_notice": non_commercial_notice(training),
    }


def collect(check: bool = False, extra_models: list | tuple = ()) -> dict:
    from b2h_robot import __version__
    from b2h_robot.resources import resource_dir

    out: dict = {"version": __version__, "folders": {}}
    patterns = {"hw": "*.toml", "sim": "*.xml", "configs": "**/*.toml", "models": "*.onnx"}
    for name, pat in patterns.items():
        d = resource_dir(name)
        out["folders"][name] = {
            "path": str(d),
            "files": sorted(str(p.relative_to(d)) for p in d.glob(pat)),
        }
    models = {}
    if check:
        for rel in out["folders"]["models"]["files"]:
            models[rel] = describe_model(resource_dir("models") / rel, "shipped model")
    for spec in extra_models:
        models[str(spec)] = describe_model(spec)
    if models:
        out["models"] = models
    return out


def run(args: argparse.Namespace) -> int:
    info = collect(check=args.check, extra_models=args.model)  # a model not there or not one: main's one line, exit 2
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"b2h-robot {info['version']}")
    for name, f in info["folders"].items():
        print(f"{name}/  ({f['path']})")
        for rel in f["files"]:
            print(f"  {rel}")
        if not f["files"]:
            print("  (empty)")
    for rel, m in info.get("models", {}).items():
        print(f"model {rel}: inputs {m['inputs']} outputs {m['outputs']}")
        for d in m["datasets"]:
            print(f"  trained on {d['dataset']} ({d['layout']}), split: {d['split']}")
        for line in m["licence"]:
            print(f"  licence of the training data: {line}")
        if m["non_commercial_notice"]:
            print(f"  {m['non_commercial_notice']}")
    return 0
