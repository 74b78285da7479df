"""Thread CPU per node frame of the recorders, and of the MCAP recorder's message encoding against the reference.

* ``encode``: the ``/tf`` message of one frame (the 51-transform tree) CDR-encoded by the recorder's
  :class:`~b2h_robot.formats.ros2_cdr.TfEncoder` and by ``mcap-ros2-support``'s encoder (what the recorder used
  before), alternating call by call on the same poses; the bytes are compared on every call;
* ``record:PATH.mcap`` and ``record:PATH.npz``: :meth:`Sink.write` of each frame (``/tf``, one robot hand's
  ``JointState``, the status ``DiagnosticArray``; the clip recorder's arrays), the files in a temporary folder.

* ``read``: the MCAP recording written back as a clip (:func:`~b2h_robot.formats.ros2_bag.read_mcap_motion`, what
  ``replay:`` and ``convert`` do), against decoding its messages field by field with ``mcap-ros2-support``
  (what the reader did before, without its per-joint conversions): seconds for the whole file.

Prints the median thread CPU per call (ms) of each, the ratio of the two encoders and the read times.

    python benchmarks/record_cpu.py [--frames 3000] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from b2h_robot.formats import ros2_bag as bag  # noqa: E402
from b2h_robot.retarget.command import RobotCommand  # noqa: E402
from b2h_robot.sinks.base import NodeFrame  # noqa: E402


def _frames(n: int) -> list[NodeFrame]:
    rng = np.random.default_rng(0)
    names = tuple(f"joint_{i}" for i in range(16))
    return [
        NodeFrame(i, i / 60, rng.normal(0, 0.3, (6, 3)), rng.normal(0, 0.3, (2, 16, 3)),
                  robot={"leap_right": RobotCommand("leap_right", names, rng.normal(0, 0.5, 16), i / 60)})
        for i in range(n)
    ]  # fmt: skip


def _median_ms(ts: list[float]) -> float:
    return round(float(np.median(ts)) * 1e3, 4)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=3000)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    from mcap_ros2._dynamic import serialize_dynamic

    from b2h_robot.sinks.record import RecordSink
    from b2h_robot.sinks.record_mcap import McapRecordSink

    frames = _frames(a.frames)
    reference = serialize_dynamic(bag.TF_MESSAGE, bag.msgdef(bag.TF_MESSAGE))[bag.TF_MESSAGE]
    tf = bag.TF_ENCODER  # the recorder's
    ours, theirs = [], []
    for i, f in enumerate(frames):
        t_ns = 1_798_000_000_000_000_000 + i * 16_666_667
        sides = [(ours, lambda f=f, t=t_ns: tf.encode(bag.frame_quaternions(f.arms_aa, f.hands_aa), t)),
                 (theirs, lambda f=f, t=t_ns: reference(bag.tf_message(f.arms_aa, f.hands_aa, t)))]  # fmt: skip
        out = []
        for ts, fn in sides if i % 2 else sides[::-1]:
            c = time.thread_time()
            out.append(fn())
            ts.append(time.thread_time() - c)
        if out[0] != out[1]:
            raise SystemExit(f"frame {i}: the two encoders gave different bytes")
    rows = {"encode /tf, ros2_cdr.TfEncoder": _median_ms(ours), "encode /tf, mcap-ros2-support": _median_ms(theirs)}
    reads = {}
    with tempfile.TemporaryDirectory() as tmp:
        for sink in (McapRecordSink(Path(tmp) / "r.mcap"), RecordSink(Path(tmp) / "r.npz")):
            sink.open()
            ts = []
            for f in frames:
                c = time.thread_time()
                sink.write(f)
                ts.append(time.thread_time() - c)
            sink.close()
            rows[f"{sink.name.split(':')[0]}:{Path(sink.name.split(':', 1)[1]).suffix} write"] = _median_ms(ts)
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        c = time.thread_time()
        clip = bag.read_mcap_motion(Path(tmp) / "r.mcap")
        reads["read_mcap_motion"] = round(time.thread_time() - c, 3)
        if clip.n_frames != a.frames:
            raise SystemExit(f"read {clip.n_frames} of {a.frames} frames")
        c = time.thread_time()
        with (Path(tmp) / "r.mcap").open("rb") as fh:
            for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                pass
        reads["mcap-ros2-support decoding of every message"] = round(time.thread_time() - c, 3)
    ratio = round(rows["encode /tf, ros2_cdr.TfEncoder"] / rows["encode /tf, mcap-ros2-support"], 3)
    out = {"frames": a.frames, "load_avg_1min": round(os.getloadavg()[0], 2), "median_ms": rows,
           "encode_ratio_ours_over_reference": ratio, "read_s": reads}  # fmt: skip
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"{a.frames} frames, load {out['load_avg_1min']}; median thread CPU per call:")
    for k, v in rows.items():
        print(f"  {k:<36} {v:.4f} ms")
    print(f"  encoders, ours / reference: {ratio} (the same bytes on every frame)")
    print(f"reading the {a.frames}-frame recording back, thread CPU:")
    for k, v in reads.items():
        print(f"  {k:<46} {v:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
