"""End-to-end latency of the node: a datagram sent to the VMC / UDP socket -> a sink receiving its command.

The tracker runs in its own process (benchmarks/node_sender.py) and stamps every frame with its
``time.monotonic()`` at send time; the node runs here with a probe sink (last in the sink list, so
after every other sink) that, on each tick fed by a new datagram, records ``time.monotonic()`` minus
that datagram's send time.  The lookahead is *excluded* by construction: the time measured is from
the datagram to the command computed on its arrival (that command shows the pose L frames back).

    python benchmarks/node_latency.py                  # the standard scenarios at 60 Hz, 20 s each
    python benchmarks/node_latency.py --seconds 5 --json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_scenario(
    *,
    kind: str = "vmc",
    rate_hz: float = 60.0,
    input_hz: float | None = None,
    seconds: float = 20.0,
    hand: str | None = None,
    sync: str = "input",
    infer_every_ticks: int | None = None,
    generator=None,
    sinks: list[str] | None = None,
    profile: bool = False,
) -> dict:
    """One node run against a sender process; returns latency figures and the node's metrics."""
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.config import load_config
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sinks.base import Sink
    from b2h_robot.sources.registry import make_source

    cfg = load_config(None)
    stream_cfg = cfg.stream
    if infer_every_ticks is not None:
        import dataclasses

        stream_cfg = dataclasses.replace(stream_cfg, infer_every_ticks=infer_every_ticks)
    gen = generator or HandGenerator()
    port = free_udp_port()
    uri = {"vmc": f"vmc://127.0.0.1:{port}", "udp": f"udp://127.0.0.1:{port}",
           "udp-joints": f"udp://127.0.0.1:{port}?profile=nao"}[kind]  # fmt: skip
    source = make_source(uri)
    stream = StreamingInference(gen, stream_cfg, rate_hz=rate_hz)

    class ProbeSink(Sink):
        name = "probe"

        def __init__(self) -> None:
            self.hand = hand
            self.lat_s: list[float] = []
            self._last_in = None
            self.missing_command = 0

        def write(self, frame) -> None:
            now = time.monotonic()
            if hand is not None and hand not in frame.robot:
                self.missing_command += 1
            t_sent = stream.last_sender_t
            if frame.t_in_s is not None and frame.t_in_s != self._last_in and t_sent is not None:
                self._last_in = frame.t_in_s
                self.lat_s.append(now - t_sent)

    probe = ProbeSink()
    extra = []
    for uri in sinks or []:
        from b2h_robot.sinks.registry import make_sink

        sk = make_sink(uri)
        sk.set_rate(rate_hz)  # every Sink has it (sinks.base), as node/build.py calls it
        extra.append(sk)
    node = Node(StreamDriver(source, stream), extra + [probe],
                LoopConfig(rate_hz=rate_hz, sync=sync, status_every_s=0, duration_s=seconds + 1.5))  # fmt: skip
    if profile:
        node.enable_profile()
    sender = None

    def start_sender() -> None:
        nonlocal sender
        while source.fileno() is None:
            time.sleep(0.01)
        time.sleep(0.2)
        sender = subprocess.Popen(
            [sys.executable, str(HERE / "node_sender.py"), "--kind", kind, "--port", str(port), "--rate",
             str(input_hz or rate_hz), "--seconds", str(seconds)],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip

    th = threading.Thread(target=start_sender, daemon=True)
    th.start()
    try:
        m = node.run()
    finally:
        th.join(5)
        if sender is not None:
            try:
                sender.wait(10)
            except subprocess.TimeoutExpired:
                sender.kill()
    lat = np.asarray(probe.lat_s[int(rate_hz):]) * 1e3  # skip the first second (start-up, warm-up)
    res = {
        "kind": kind,
        "sync": sync,
        "rate_hz": rate_hz,
        "input_hz": input_hz or rate_hz,
        "hand": hand,
        "infer_every_ticks": stream.cfg.infer_every_ticks,
        "lookahead_frames": stream_cfg.lookahead_frames,
        "samples": int(lat.size),
        "p50_ms": round(float(np.percentile(lat, 50)), 3) if lat.size else None,
        "p99_ms": round(float(np.percentile(lat, 99)), 3) if lat.size else None,
        "max_ms": round(float(lat.max()), 3) if lat.size else None,
        "missing_command": probe.missing_command,
        "cpu_share_of_one_core": m["cpu_share_of_one_core"],
        "ticks_per_s": round(m["frames_out"] / max(m["wall_s"], 1e-9), 2),
        "frames_in": m["frames_in"],
        "dropped": m["dropped"],
        "rejected": m["rejected"],
        "stages_p99_ms": {k: v.get("p99_ms") for k, v in m["latency"].items()},
        "stages_p50_ms": {k: v.get("p50_ms") for k, v in m["latency"].items()},
    }
    if node.profile is not None:
        res["profile"] = node.profile.as_dict()
        res["profile_table"] = node.profile.table()
    return res


SCENARIOS = [
    dict(kind="vmc", sync="input", hand=None),
    dict(kind="vmc", sync="input", hand="amazinghand_right"),
    dict(kind="vmc", sync="input", hand="leap_right"),
    dict(kind="udp-joints", sync="input", hand="leap_right"),
    dict(kind="vmc", sync="clock", hand="leap_right"),
]


def machine() -> dict:
    return {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
            "load_avg_1min": round(os.getloadavg()[0], 2)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=20.0, help="seconds per scenario (default 20)")
    p.add_argument("--rate", type=float, default=60.0)
    p.add_argument("--json", action="store_true")
    p.add_argument("--model", default=None, help="ONNX file or shipped model name (default: the shipped default)")
    p.add_argument("--profile", action="store_true",
                   help="instead: the per-stage CPU table (b2h-robot run --profile) of live VMC with no hand and LEAP")
    a = p.parse_args(argv)
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.log import setup_logging

    setup_logging("warning", "text")
    gen = HandGenerator(a.model)
    if a.profile:
        for hand in (None, "leap_right"):
            r = run_scenario(rate_hz=a.rate, seconds=a.seconds, generator=gen, kind="vmc", hand=hand, profile=True)
            print(f"\n{hand or 'no robot hand'} ({gen.path.name}, {a.seconds:g} s, load {os.getloadavg()[0]:.2f}):\n")
            print(r["profile_table"])
        return 0
    rows = [run_scenario(rate_hz=a.rate, seconds=a.seconds, generator=gen, **s) for s in SCENARIOS]
    out = {"machine": machine(), "scenarios": rows}
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"node end-to-end latency, datagram sent -> sink has its command, {a.rate:g} Hz, {a.seconds:g} s each")
    print(f"{'source':11s} {'sync':6s} {'robot hand':18s} {'n':>5s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}"
          f" {'cpu':>6s} {'ticks/s':>8s}")  # fmt: skip
    for r in rows:
        print(f"{r['kind']:11s} {r['sync']:6s} {str(r['hand']):18s} {r['samples']:5d} {r['p50_ms']:8.3f} "
              f"{r['p99_ms']:8.3f} {r['max_ms']:8.3f} {r['cpu_share_of_one_core']:6.1%} {r['ticks_per_s']:8.1f}")
    print(json.dumps(out["machine"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
