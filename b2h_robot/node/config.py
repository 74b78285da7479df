"""The node's configuration: TOML files, validated on load.

Every error names the file, the field (dotted path) and the offending value.  The node config schema
(sections ``[node]``, ``[source]``, ``[sinks]``, ``[model]``, ``[stream]``, ``[planned]``) is documented
in docs/node.md; ``configs/default.toml`` is the reference.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from b2h_robot.common.validate import ConfigError, Fields, read_toml
from b2h_robot.model.generator import max_threads
from b2h_robot.node.log import LOG_FORMATS, LOG_LEVELS
from b2h_robot.node.loop import RATE_RANGE_HZ, SYNC_MODES, LoopConfig
from b2h_robot.node.stream import MAX_HISTORY_SAMPLES, MODEL_WINDOW_FRAMES, StreamConfig
from b2h_robot.sinks.registry import SINK_SCHEMES
from b2h_robot.skeleton.anatomy import NAMED_SHAPES
from b2h_robot.sources.registry import SOURCE_SCHEMES

__all__ = ["NodeConfig", "load_config", "parse_config", "default_config_path", "MODES"]


# -- the node configuration ------------------------------------------------------------------------

MODES = ("stream", "planned")


@dataclasses.dataclass
class NodeConfig:
    source: str
    sinks: list[str]
    loop: LoopConfig
    stream: StreamConfig
    mode: str = "stream"
    model_path: str | None = None  # None = the shipped default model
    model_threads: int = 1
    planned_speed: float | None = None  # None = the replay URI's speed
    log_level: str = "info"
    log_format: str = "json"
    path: Path | None = None


def default_config_path() -> Path:
    from b2h_robot.resources import resource_dir

    return resource_dir("configs") / "default.toml"


_NUM = (int, float)
_W = MODEL_WINDOW_FRAMES
_RATE_LO, _RATE_HI = RATE_RANGE_HZ
# section -> key -> (accepted types, what is allowed); the limits come from the modules that enforce them
_SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], str]]] = {
    "node": {
        "rate_hz": (_NUM, f"a number of Hz in [{_RATE_LO:g}, {_RATE_HI:g}]"),
        "sync": ((str,), f"one of {SYNC_MODES}"),
        "duration_s": (_NUM, "a positive number of seconds"),
        "status_every_s": (_NUM, "a number of seconds >= 0"),
        "log_level": ((str,), f"one of {LOG_LEVELS}"),
        "log_format": ((str,), f"one of {LOG_FORMATS}"),
    },
    "source": {"uri": ((str,), f"a source URI ({', '.join(s + ':' for s in SOURCE_SCHEMES)})")},
    "sinks": {"uris": ((list,), f"a list of sink URIs ({', '.join(s + ':' for s in SINK_SCHEMES)})")},
    "model": {
        "path": ((str,), "a path to an .onnx model, a shipped model's name ('default', 'small'), "
                         "or '' for the shipped default"),
        "mode": ((str,), f"one of {MODES}"),
        "threads": ((int,), "an integer >= 1 and at most this machine's CPU count (onnxruntime intra-op threads)"),
    },
    "stream": {
        "lookahead_frames": ((int,), f"an integer in [0, {_W - 1}] (below the streaming window, checked "
                                           "against the model's when the node starts: 31 for the shipped ones)"),
        "infer_every_ticks": ((int,), "an integer >= 1, or 0 = auto"),
        "blend_ticks": (_NUM, "a number of ticks >= 1, or 0 = auto"),
        "speculate": ((bool, str), 'true, false or "auto"'),
        "stall_timeout_s": (_NUM, "a positive number of seconds"),
        "ease_s": (_NUM, "a positive number of seconds"),
        "gap_s": (_NUM, "a positive number of seconds"),
        "max_gap_s": (_NUM, "a positive number of seconds"),
        "rest_shape": ((str,), f"one of {NAMED_SHAPES}"),
        "clock_resync_s": (_NUM, "a positive number of seconds"),
        "history_samples": ((int,), f"an integer in [{2 * _W}, {MAX_HISTORY_SAMPLES}]"),
        "window_frames": ((int,), "0 (the model's streaming window) or a multiple of 4 up to the model's window"),
        "ood_prior": ((bool,), "true or false (the out-of-distribution prior, also in planned mode)"),
        "ood_smooth_s": (_NUM, "a positive number of seconds"),
    },
    "planned": {"speed": (_NUM, "a number > 0")},
}


def parse_config(raw: dict[str, Any], where: str = "<config>") -> NodeConfig:
    """Validate a parsed TOML document; every error names ``where``, the field and the value."""
    f = Fields(where)
    for section, body in raw.items():
        if section not in _SCHEMA:
            raise f.fail(f"[{section}]", f"unknown section; known: {sorted(_SCHEMA)}", body)
        if not isinstance(body, dict):
            raise f.fail(section, f"must be a table [{section}]", body)
        f.unknown(body, _SCHEMA[section], section)

    def get(section: str, key: str, default: Any) -> Any:
        types, what = _SCHEMA[section][key]
        return f.get(raw.get(section, {}), key, section, types, default, what=f"must be {what}")

    d_loop, d_stream = LoopConfig(), StreamConfig()
    loop = LoopConfig(
        rate_hz=float(get("node", "rate_hz", d_loop.rate_hz)),
        sync=get("node", "sync", d_loop.sync),
        duration_s=get("node", "duration_s", d_loop.duration_s),
        status_every_s=float(get("node", "status_every_s", d_loop.status_every_s)),
    )
    stream = StreamConfig(
        **{fl.name: get("stream", fl.name, getattr(d_stream, fl.name)) for fl in dataclasses.fields(StreamConfig)}
    )
    for cfg in (loop, stream):
        try:
            cfg.validate()
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from None
    source = get("source", "uri", "")
    if not source:
        raise f.fail("source.uri", "is required (e.g. 'vmc://127.0.0.1:39539')", source)
    sinks = get("sinks", "uris", [])
    for i, s in enumerate(sinks):
        if not isinstance(s, str) or ":" not in s:
            raise f.fail(f"sinks.uris[{i}]", "must be a sink URI string", s)
    mode = f.one_of("model.mode", get("model", "mode", "stream"), MODES)
    if mode == "planned" and not source.startswith("replay:"):
        raise f.fail("source.uri", "must be a replay: URI in planned mode", source)
    threads = get("model", "threads", 1)
    if not 1 <= threads <= max_threads():
        raise f.fail("model.threads", f"must be an integer >= 1 and at most this machine's CPU count "
                                      f"({max_threads()}; onnxruntime intra-op threads)", threads)  # fmt: skip
    speed = get("planned", "speed", None)
    if speed is not None and not speed > 0:
        raise f.fail("planned.speed", "must be a number > 0", speed)
    level = f.one_of("node.log_level", get("node", "log_level", "info"), LOG_LEVELS)
    fmt = f.one_of("node.log_format", get("node", "log_format", "json"), LOG_FORMATS)
    return NodeConfig(
        source=source,
        sinks=list(sinks),
        loop=loop,
        stream=stream,
        mode=mode,
        model_path=get("model", "path", "") or None,
        model_threads=threads,
        planned_speed=None if speed is None else float(speed),
        log_level=level,
        log_format=fmt,
    )


def load_config(path: str | Path | None = None) -> NodeConfig:
    """Load and validate a node config (``None`` = ``configs/default.toml``; a bare name = ``configs/NAME.toml``).

    A bare name, or ``configs/NAME.toml`` as the docs write it, that is not a file where the command runs is
    looked up among the shipped configs, so that the documented commands work from any folder and from an
    installed wheel."""
    if path is None:
        p = default_config_path()
    else:
        p = Path(path)
        shipped = None
        if p.suffix == "" and "/" not in str(path):
            shipped = f"{path}.toml"
        elif not p.is_absolute() and len(p.parts) == 2 and p.parts[0] == "configs":
            shipped = p.name
        if shipped is not None and not p.exists():
            from b2h_robot.resources import resource_dir

            p = resource_dir("configs") / shipped
    cfg = parse_config(read_toml(p), str(p))
    cfg.path = p
    return cfg
