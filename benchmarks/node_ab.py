"""The node's CPU share, old commit against this tree, side by side: runs alternate, ratios per configuration.

The old commit is checked out with ``git worktree add --detach`` under ``--tmp`` (kept for later runs);
each side runs with its own code and its own shipped model (``models/b2h_default.onnx`` of that tree),
through benchmarks/node_ab_run.py of this tree (interfaces both trees share) with this tree's VMC sender,
so the input is identical.  Rounds alternate the order (old, new / new, old) so that the load of a shared
machine hits both sides alike; the table shows medians and the ratio new / old per configuration:

- ``none``: no robot hand (the human pose only);
- ``leap``: LEAP keypoint retargeting (one robot hand in the loop);
- ``record_mujoco``: the recorder and ``mujoco:leap_right`` (LEAP retargeting, MuJoCo physics, recording).

    python benchmarks/node_ab.py [--old a41ece2] [--rounds 3] [--seconds 15] [--configs none,leap,record_mujoco]

``--new-model`` / ``--old-model`` run another ONNX file on one side, ``--new-env NAME=VALUE`` / ``--old-env``
set an environment variable for one side only (e.g. ``--old HEAD --new-env ...``: one setting, same code),
``--new-stream KEY=VALUE`` a ``[stream]`` setting of this tree's side (``--new-stream speculate=false``: the
plain windows).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TARGETS = {"none": 0.50, "leap": 0.50, "record_mujoco": 0.55}  # issue 14: CPU share at most this x the old


def old_tree(rev: str, tmp: Path) -> Path:
    """A worktree of ``rev`` under ``tmp`` (created once; an existing one at that commit is reused)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"], check=True,
                         capture_output=True, text=True).stdout.strip()  # fmt: skip
    path = tmp / f"b2h-ab-{sha[:10]}"
    if not (path / "b2h_robot").is_dir():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), sha], check=True,
                       capture_output=True)  # fmt: skip
    return path


def run_side(tree: Path, config: str, seconds: float, tmp: Path, model: str | None = None,
             extra_env: dict[str, str] | None = None, stream: list[str] | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), **(extra_env or {}))
    cmd = [sys.executable, str(HERE / "node_ab_run.py"), "--config", config, "--seconds", str(seconds),
           "--sender", str(HERE / "node_sender.py"), "--tmp", str(tmp)]  # fmt: skip
    if model:
        cmd += ["--model", str(Path(model).resolve())]
    for item in stream or []:
        cmd += ["--stream", item]
    r = subprocess.run(cmd, cwd=str(tree), env=env, capture_output=True, text=True, timeout=seconds + 120)
    try:
        return json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return {"error": (r.stderr or r.stdout)[-2000:]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--old", default="a41ece2", help="the commit to compare against (default a41ece2)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=15.0, help="seconds of input per run (default 15)")
    p.add_argument("--configs", default="none,leap,record_mujoco")
    p.add_argument("--tmp", type=Path, default=Path("/tmp"))
    p.add_argument("--old-model", default=None, help="ONNX model for the old side (default: its shipped one)")
    p.add_argument("--new-model", default=None, help="ONNX model for this tree (default: its shipped one)")
    p.add_argument("--new-env", action="append", default=[], metavar="NAME=VALUE",
                   help="an environment variable for this tree's side only (repeatable)")
    p.add_argument("--old-env", action="append", default=[], metavar="NAME=VALUE",
                   help="an environment variable for the old side only (repeatable)")
    p.add_argument("--new-stream", action="append", default=[], metavar="KEY=VALUE",
                   help="a [stream] setting for this tree's side (VALUE as JSON, e.g. speculate=false; repeatable)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    models = {"old": a.old_model, "new": a.new_model}
    envs = {}
    for side, items in (("old", a.old_env), ("new", a.new_env)):
        bad = [x for x in items if "=" not in x or not x.split("=", 1)[0]]
        if bad:
            p.error(f"--{side}-env takes NAME=VALUE, got {bad[0]!r}")
        envs[side] = dict(x.split("=", 1) for x in items)
    configs = [c for c in a.configs.split(",") if c]
    old = old_tree(a.old, a.tmp)
    sides = {"old": old, "new": ROOT}
    runs: dict[str, dict[str, list[dict]]] = {c: {"old": [], "new": []} for c in configs}
    load = [round(os.getloadavg()[0], 2)]
    for r in range(a.rounds):
        for c in configs:
            for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
                res = run_side(sides[side], c, a.seconds, a.tmp, models[side], envs[side],
                               a.new_stream if side == "new" else None)
                if "error" in res:
                    print(f"{side} {c}: {res['error']}", file=sys.stderr)
                    return 1
                runs[c][side].append(res)
                print(f"round {r + 1} {c:14s} {side}: cpu {res['cpu_share']:.1%}  generator "
                      f"{res['generator_ms_per_frame']:.3f} ms/frame  e2e p99 {res['e2e_p99_ms']} ms  "
                      f"(load {res['load_avg_1min']})", file=sys.stderr)  # fmt: skip
    load.append(round(os.getloadavg()[0], 2))

    def med(c: str, side: str, key: str) -> float:
        return statistics.median(x[key] for x in runs[c][side])

    rows = []
    for c in configs:
        row = {"config": c, "target_ratio": TARGETS.get(c)}
        for key in ("cpu_share", "generator_ms_per_frame", "e2e_p50_ms", "e2e_p99_ms"):
            row[key] = {"old": med(c, "old", key), "new": med(c, "new", key)}
            row[key]["ratio"] = round(row[key]["new"] / row[key]["old"], 3) if row[key]["old"] else None
        row["cpu_share_runs"] = {s: [x["cpu_share"] for x in runs[c][s]] for s in ("old", "new")}
        row["models"] = {s: f"{runs[c][s][0]['model']} (window {runs[c][s][0]['window_frames']})" for s in sides}
        rows.append(row)
    out = {"old": f"{a.old} ({old})", "new": str(ROOT), "rounds": a.rounds, "seconds": a.seconds,
           "load_avg_1min_start_end": load, "cpus": os.cpu_count(), "rows": rows}  # fmt: skip
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"node CPU share, old {a.old} vs this tree, {a.rounds} alternating rounds of {a.seconds:g} s, live VMC "
          f"at 60 Hz; load {load[0]} -> {load[1]} on {os.cpu_count()} CPUs (medians)")  # fmt: skip
    print(f"{'config':14s} {'cpu old':>8s} {'cpu new':>8s} {'ratio':>6s} {'target':>6s} {'gen ms/frame old/new':>21s} "
          f"{'e2e p99 old/new ms':>19s}")  # fmt: skip
    for r in rows:
        cs, g, e = r["cpu_share"], r["generator_ms_per_frame"], r["e2e_p99_ms"]
        t = "" if r["target_ratio"] is None else f"{r['target_ratio']:.2f}"
        print(f"{r['config']:14s} {cs['old']:8.1%} {cs['new']:8.1%} {cs['ratio']:6.3f} {t:>6s} "
              f"{g['old']:10.3f} / {g['new']:.3f} {e['old']:9.2f} / {e['new']:.2f}")  # fmt: skip
    for s in sides:
        print(f"{s}: {rows[0]['models'][s]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
