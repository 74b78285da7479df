"""The node's per-tick calls timed as the node runs them: after the idle gap between two 60 Hz ticks.

On some machines a call after a few milliseconds of idling costs many times what it costs back to back
(``benchmarks/cold_call.py``), so the per-tick stages of the streaming node are timed here both ways, each
the median thread CPU time of one call:

- ``vmc poll``: one VSeeFace-sized 5 KB VMC bundle (benchmarks/node_sender.py's) received and decoded by
  ``VmcSource.poll`` over a real loopback socket (the datagram is sent before the gap);
- ``stream push``: that frame admitted by ``StreamingInference.push``;
- ``stream tick``: the tick's pose (``StreamingInference.tick``: arm slerp, window read, blend, the prior's ease);
- ``leap step``: LEAP keypoint retargeting with the safety stage (``HandPipeline.step``; needs MuJoCo);
- ``window``: one window after the tick (``StreamingInference.infer_if_due``, synchronous here: the resample,
  the generator's conversions, the network and the prior; the node runs the generator on its worker thread),
  one per two ticks as in the node.
``--bare-loop`` measures the floor instead: a loop that only waits on the socket and receives the sender's
datagrams, without and with twenty small numpy calls per wake-up (CPU per datagram).
``--compare DIR`` runs the same measurement on the b2h_robot of another checkout (e.g. a ``git worktree``
of an older commit) in a subprocess, alternating with this tree, and prints the ratios new / old:

    python benchmarks/tick_cold.py [--gap-ms 16.7] [--ticks 300] [--compare /tmp/b2h-old] [--rounds 3]
    python benchmarks/tick_cold.py --bare-loop
"""

from __future__ import annotations

import argparse
import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
STAGES = ("vmc poll", "stream push", "stream tick", "leap step", "window")


def measure(gap_s: float, ticks: int, warmup: int = 150) -> dict[str, float]:
    """Median thread CPU ms per call of each stage, with ``gap_s`` of sleep before every tick."""
    sys.path.insert(0, str(HERE))
    import node_sender

    from b2h_robot.model import HandGenerator
    from b2h_robot.node.stream import StreamConfig, StreamingInference
    from b2h_robot.sources.vmc import VmcSource

    try:
        from b2h_robot.retarget.pipeline import HandPipeline

        leap = HandPipeline("leap_right")
    except ImportError:  # no MuJoCo: the keypoint retargeting is not available
        leap = None
    src = VmcSource("127.0.0.1", 0)
    src.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stream = StreamingInference(HandGenerator("default"), StreamConfig(), rate_hz=60.0)
    clock = time.thread_time
    acc: dict[str, list[float]] = {s: [] for s in STAGES}
    try:
        for k in range(warmup + ticks):
            tx.sendto(node_sender._vmc_frame(k, 60.0), src.address)
            if gap_s > 0:
                time.sleep(gap_s)
            c0 = clock()
            frames = src.poll()
            c1 = clock()
            for f in frames:
                stream.push(f)
            c2 = clock()
            out = stream.tick(time.monotonic())
            c3 = clock()
            if leap is not None:
                leap.step(out.hands_aa, k / 60.0)
            c4 = clock()
            inferred = stream.infer_if_due()  # synchronous
            c5 = clock()
            if k >= warmup and frames:
                for s, dt in zip(STAGES[:4], (c1 - c0, c2 - c1, c3 - c2, c4 - c3), strict=True):
                    acc[s].append(dt)
                if inferred:
                    acc["window"].append(c5 - c4)
    finally:
        src.close()
        tx.close()
    return {s: float(np.median(v) * 1e3) for s, v in acc.items() if v and (s != "leap step" or leap is not None)}


def bare_loop(seconds: float = 10.0, numpy_calls: int = 0) -> float:
    """CPU ms per datagram of a loop that only waits on the socket and receives (the floor of any node on
    this machine), plus ``numpy_calls`` small numpy multiplications per wake-up; node_sender.py at 60 Hz."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    sender = subprocess.Popen([sys.executable, str(HERE / "node_sender.py"), "--kind", "vmc", "--port",
                               str(sock.getsockname()[1]), "--rate", "60", "--seconds", str(seconds + 2)],
                              stdout=subprocess.DEVNULL)  # fmt: skip
    a = np.ones((2, 16, 4))
    n = 0
    try:
        time.sleep(1.0)
        t0, c0 = time.monotonic(), time.process_time()
        while time.monotonic() - t0 < seconds:
            select.select([sock], [], [], 0.05)
            while True:
                try:
                    sock.recv(65536)
                except BlockingIOError:
                    break
                n += 1
            for _ in range(numpy_calls):
                a = a * 1.0
        cpu_s = time.process_time() - c0
    finally:
        sender.wait()
        sock.close()
    return cpu_s / max(n, 1) * 1e3


def _both(gap_s: float, ticks: int) -> dict[str, dict[str, float]]:
    return {"after the gap": measure(gap_s, ticks), "back to back": measure(0.0, ticks)}


def _run_other(tree: str, a: argparse.Namespace) -> dict[str, dict[str, float]]:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--gap-ms", str(a.gap_ms), "--ticks", str(a.ticks), "--json"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"the run in {tree} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gap-ms", type=float, default=1000.0 / 60.0, help="idle gap before each tick (default 16.7)")
    p.add_argument("--ticks", type=int, default=300, help="timed ticks per measurement (default 300)")
    p.add_argument("--compare", metavar="DIR", help="another checkout whose b2h_robot is measured alternately")
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds with --compare (default 3)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--bare-loop", action="store_true",
                   help="only the floor: a loop that waits and receives, without and with 20 numpy calls a tick")
    a = p.parse_args(argv)
    if a.gap_ms < 0 or a.ticks < 10 or a.rounds < 1:
        p.error("--gap-ms must be >= 0, --ticks >= 10 and --rounds >= 1")
    if a.bare_loop:
        for k in (0, 20):
            ms = bare_loop(10.0, k)
            print(f"bare select/recv loop, {k:2d} numpy calls per wake-up: {ms:.3f} ms CPU per datagram")
        return 0
    if a.compare is None:
        res = _both(a.gap_ms / 1e3, a.ticks)
        if a.json:
            print(json.dumps(res))
            return 0
        print(f"median thread CPU ms per call ({a.ticks} ticks; cold = after a {a.gap_ms:.1f} ms sleep)")
        print(f"{'stage':14s} {'warm':>8s} {'cold':>8s}")
        for s in res["after the gap"]:
            print(f"{s:14s} {res['back to back'][s]:8.4f} {res['after the gap'][s]:8.4f}")
        return 0
    runs: dict[str, list[dict]] = {"new": [], "old": []}
    for r in range(a.rounds):
        for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
            res = _run_other(a.compare, a) if side == "old" else _both(a.gap_ms / 1e3, a.ticks)
            runs[side].append(res)
            print(f"round {r + 1} {side}: " + ", ".join(f"{s} {v:.4f}" for s, v in res["after the gap"].items()),
                  file=sys.stderr)  # fmt: skip
    med = {side: {mode: {s: float(np.median([x[mode][s] for x in rs])) for s in rs[0][mode]} for mode in rs[0]}
           for side, rs in runs.items()}  # fmt: skip
    if a.json:
        print(json.dumps(med))
        return 0
    print(f"median thread CPU ms per call, medians of {a.rounds} alternating rounds; old = {a.compare}")
    print(f"{'stage':14s} {'mode':14s} {'old':>8s} {'new':>8s} {'new / old':>10s}")
    for mode in ("after the gap", "back to back"):
        for s, v in med["new"][mode].items():
            o = med["old"][mode].get(s)
            if o is not None:
                print(f"{s:14s} {mode:14s} {o:8.4f} {v:8.4f} {v / o:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
