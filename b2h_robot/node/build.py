"""Build a runnable :class:`~b2h_robot.node.loop.Node` from a validated :class:`~b2h_robot.node.config.NodeConfig`."""

from __future__ import annotations

from b2h_robot.common.paths import same_file
from b2h_robot.node.config import NodeConfig
from b2h_robot.node.lookahead import check_lookahead, check_window
from b2h_robot.node.loop import Node, PlannedDriver, StreamDriver
from b2h_robot.node.metrics import NodeMetrics
from b2h_robot.node.planned import PlannedMotion
from b2h_robot.node.stream import StreamingInference
from b2h_robot.sinks.registry import make_sink
from b2h_robot.sources.registry import make_source

__all__ = ["build_node", "load_generator"]


def load_generator(path: str | None, threads: int = 1):
    from b2h_robot.model import HandGenerator

    return HandGenerator(path, intra_op_threads=threads)


def build_node(
    cfg: NodeConfig,
    *,
    generator=None,
    lookahead_option: str = "stream.lookahead_frames",
    window_option: str = "stream.window_frames",
) -> Node:
    """Source (or planned trajectory), generator, sinks; nothing is opened until :meth:`Node.run`.  The streaming
    window is checked against the model, refused naming ``window_option`` (the config file's field), then the
    lookahead against that window, refused naming ``lookahead_option`` (``--lookahead``, or the config file's
    field)."""
    gen = generator if generator is not None else load_generator(cfg.model_path, cfg.model_threads)
    check_window(cfg.stream.window_frames, gen, window_option)
    check_lookahead(cfg.stream.lookahead_frames, gen, lookahead_option, cfg.stream.window_frames)
    metrics = NodeMetrics()
    source = make_source(cfg.source)
    if cfg.mode == "planned":
        clip = source.clip  # a ReplaySource (checked by the config: planned needs replay:)
        motion = PlannedMotion.from_generator(clip.arms, clip.fps, gen, ood_prior=cfg.stream.ood_prior)
        speed = cfg.planned_speed if cfg.planned_speed is not None else (source.speed or 1.0)
        driver = PlannedDriver(motion, speed=speed, loop=source.loop, paced=source.paced,
                               input_paths=source.input_paths())  # fmt: skip
    else:
        driver = StreamDriver(source, StreamingInference(gen, cfg.stream, metrics=metrics, rate_hz=cfg.loop.rate_hz))
    sinks: list = []
    uris: list[str] = []
    for uri in cfg.sinks:
        sink = make_sink(uri)
        i = next((i for i, s in enumerate(sinks) if s.name == sink.name or _same_target(s, sink)), None)
        if i is not None:  # two writers to one bus or one file: the servos get two command streams
            twin = sinks[i]
            raise ValueError(f"sinks: {uri!r} drives what {uris[i]!r} ({twin.name}) already does (the same bus "
                             "port, under any name, hand or file); give each sink once")  # fmt: skip
        sink.set_rate(cfg.loop.rate_hz)
        sinks.append(sink)
        uris.append(uri)
    return Node(driver, sinks, cfg.loop, metrics=metrics, sink_labels=uris)  # refuses two profiles under one name


def _same_target(a: object, b: object) -> bool:
    """Whether two sinks write to the same serial port (two buses on one port would interleave their packets),
    however the port is named: ``/dev/ttyUSB0`` and a ``/dev/serial/by-id/...`` link to it are one port."""
    pa, pb = getattr(getattr(a, "bus", None), "path", None), getattr(getattr(b, "bus", None), "path", None)
    return pa is not None and pb is not None and (pa == pb or same_file(pa, pb))
