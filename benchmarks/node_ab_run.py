"""One node run for benchmarks/node_ab.py, against whichever b2h-robot tree is first on PYTHONPATH.

Uses only interfaces that the compared trees share (config loading, StreamingInference, the node loop,
the sink registry, HandGenerator with its shipped model), so the same measurement runs on an old commit
and on the working tree.  A VMC tracker (benchmarks/node_sender.py, passed in by the caller, the same
for both sides) sends VSeeFace-sized frames at the tick rate; the node runs the default stream config.
Measured over the steady part of the run (from ``--skip`` seconds after the first frame to the last):

- ``cpu_share``: the node process's CPU time (all threads) over wall time;
- ``generator_ms_per_frame``: thread CPU time inside the generator call of each window (input conversion,
  network, output conversion) per emitted frame;
- ``e2e_p50_ms`` / ``e2e_p99_ms``: datagram sent -> the last sink has the command computed on its arrival.

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time

CONFIGS = {
    "none": ([], None),
    "leap": ([], "leap_right"),
    "record_mujoco": (["record:{tmp}/ab_{pid}.npz", "mujoco:leap_right"], None),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--config", choices=sorted(CONFIGS), required=True)
    p.add_argument("--seconds", type=float, default=15.0)
    p.add_argument("--skip", type=float, default=2.0)
    p.add_argument("--rate", type=float, default=60.0)
    p.add_argument("--sender", required=True, help="path of node_sender.py")
    p.add_argument("--tmp", default="/tmp")
    p.add_argument("--model", default=None, help="ONNX model instead of the tree's shipped one")
    p.add_argument("--stream", action="append", default=[], metavar="KEY=VALUE",
                   help="a [stream] setting instead of its default (VALUE as JSON: true, 4, ...; repeatable)")
    a = p.parse_args(argv)

    import numpy as np
    try:
        from b2h_robot.node.config import load_config
    except ImportError:  # trees before the config moved into node/
        from b2h_robot.config import load_config

    import b2h_robot
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.log import setup_logging
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sinks.base import Sink
    from b2h_robot.sinks.registry import make_sink
    from b2h_robot.sources.registry import make_source

    setup_logging("warning", "text")
    uris, probe_hand = CONFIGS[a.config]
    cfg = load_config(None)
    if a.stream:
        import dataclasses

        over = {}
        for item in a.stream:
            key, _, value = item.partition("=")
            try:
                over[key] = json.loads(value)
            except json.JSONDecodeError:
                over[key] = value
        cfg.stream = dataclasses.replace(cfg.stream, **over)
    gen = HandGenerator(a.model)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    source = make_source(f"vmc://127.0.0.1:{port}")
    stream = StreamingInference(gen, cfg.stream, rate_hz=a.rate)
    gen_cpu = [0.0]
    # the generator the stream runs (its window may be shorter); the method its worker calls per window
    if hasattr(stream.gen, "predict_window_quat"):
        methods = ["predict_window_quat"] + (["predict_windows_quat"] if hasattr(stream.gen, "predict_windows_quat")
                                             else [])  # fmt: skip
    elif getattr(stream, "ood_on", False):
        methods = ["predict_frames_ood"]
    else:
        methods = ["predict_frames"]

    def timed(predict):
        def timed_predict(*args, **kw):
            c = time.thread_time()
            try:
                return predict(*args, **kw)
            finally:
                gen_cpu[0] += time.thread_time() - c

        return timed_predict

    for method in methods:
        setattr(stream.gen, method, timed(getattr(stream.gen, method)))
    sinks = []
    for u in uris:
        sk = make_sink(u.format(tmp=a.tmp, pid=os.getpid()))
        if callable(getattr(sk, "set_rate", None)):  # the old tree's sinks may not have it (a41ece2's do not)
            sk.set_rate(a.rate)
        sinks.append(sk)

    class Probe(Sink):
        name = "probe"

        def __init__(self) -> None:
            self.hand = probe_hand
            self.lat_s: list[float] = []
            self._last_in = None
            self.t_first: float | None = None
            self.mark: tuple | None = None  # (wall, cpu, generator cpu, frames) at the start of the steady part
            self.end: tuple | None = None
            self.frames = 0

        def write(self, frame) -> None:
            now = time.monotonic()
            self.frames += 1
            if frame.t_in_s is None:
                return
            if self.t_first is None:
                self.t_first = now
            steady = now - self.t_first >= a.skip
            t_sent = stream.last_sender_t
            if frame.t_in_s != self._last_in and t_sent is not None:
                self._last_in = frame.t_in_s
                if steady:
                    self.lat_s.append(now - t_sent)
            if steady:
                snap = (now, time.process_time(), gen_cpu[0], self.frames)
                if self.mark is None:
                    self.mark = snap
                self.end = snap

    probe = Probe()
    node = Node(StreamDriver(source, stream), sinks + [probe],
                LoopConfig(rate_hz=a.rate, sync="input", status_every_s=0, duration_s=a.seconds + 1.5))  # fmt: skip
    sender: list[subprocess.Popen] = []

    def start_sender() -> None:
        while source.fileno() is None:
            time.sleep(0.01)
        time.sleep(0.2)
        cmd = [sys.executable, a.sender, "--kind", "vmc", "--port", str(port), "--rate", str(a.rate),
               "--seconds", str(a.seconds)]  # fmt: skip
        sender.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))

    th = threading.Thread(target=start_sender, daemon=True)
    th.start()
    node.run()
    th.join(5)
    for sp in sender:
        try:
            sp.wait(10)
        except subprocess.TimeoutExpired:
            sp.kill()
    if probe.mark is None or probe.end is None or probe.end[3] <= probe.mark[3]:
        print(json.dumps({"error": "no steady frames"}))
        return 1
    (w0, c0, g0, f0), (w1, c1, g1, f1) = probe.mark, probe.end
    lat = np.asarray(probe.lat_s) * 1e3
    out = {
        "tree": os.path.dirname(os.path.dirname(os.path.abspath(b2h_robot.__file__))),
        "config": a.config,
        "model": str(gen.path),
        "window_frames": int(stream.W),
        "cpu_share": round((c1 - c0) / (w1 - w0), 4),
        "generator_ms_per_frame": round(1e3 * (g1 - g0) / (f1 - f0), 4),
        "ticks_per_s": round((f1 - f0) / (w1 - w0), 2),
        "e2e_p50_ms": round(float(np.percentile(lat, 50)), 3) if lat.size else None,
        "e2e_p99_ms": round(float(np.percentile(lat, 99)), 3) if lat.size else None,
        "samples": int(lat.size),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
