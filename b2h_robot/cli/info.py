"""``b2h-robot info``: what this installation holds (hand profiles, MJCF models, configs, models)."""

from __future__ import annotations

import argparse
import json
import sys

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


def describe_model(path) -> dict:
    """Inputs, outputs, metadata keys, training datasets and licences of one ONNX model."""
    import onnxruntime as ort

    from b2h_robot.formats.datasets import licence_lines, non_commercial_notice

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    try:
        training = json.loads(meta.get("b2h.training_data", "{}"))
    except json.JSONDecodeError:
        training = {}
    recs = training.get("datasets") or []
    return {
        "inputs": [(i.name, i.shape) for i in sess.get_inputs()],
        "outputs": [(o.name, o.shape) for o in sess.get_outputs()],
        "metadata_keys": sorted(meta),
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
            models[rel] = describe_model(resource_dir("models") / rel)
    if extra_models:
        from b2h_robot.model import SHIPPED_MODELS, model_path
    for spec in extra_models:
        path = model_path(spec)
        if not path.is_file():
            names = ", ".join(SHIPPED_MODELS)
            raise FileNotFoundError(f"--model {spec}: no such file (a path, or a shipped model: {names})")
        models[str(spec)] = describe_model(path)
    if models:
        out["models"] = models
    return out


def run(args: argparse.Namespace) -> int:
    try:
        info = collect(check=args.check, extra_models=args.model)
    except FileNotFoundError as e:
        print(f"b2h-robot info: {e}", file=sys.stderr)
        return 2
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
