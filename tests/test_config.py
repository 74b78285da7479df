"""The config loader: shipped configs load; every error names the field and the value."""

from __future__ import annotations

import pytest

from b2h_robot.common.validate import ConfigError
from b2h_robot.node.config import load_config, parse_config
from b2h_robot.resources import resource_dir


def test_default_and_shipped_configs_load():
    cfg = load_config(None)
    assert cfg.source.startswith("vmc://") and cfg.loop.rate_hz == 60 and cfg.mode == "stream"
    for p in sorted(resource_dir("configs").glob("*.toml")):
        load_config(p)


def test_stream_speculate_from_toml():
    cfg = parse_config({"source": {"uri": "vmc://127.0.0.1:39539"}, "stream": {"speculate": True}}, "my.toml")
    assert cfg.stream.speculate is True and load_config(None).stream.speculate == "auto"
    cfg = parse_config({"source": {"uri": "vmc://127.0.0.1:39539"}, "stream": {"blend_ticks": 2.25}}, "my.toml")
    assert cfg.stream.blend_ticks == 2.25


def test_by_name(tmp_path, monkeypatch):
    assert load_config("default").path.name == "default.toml"
    monkeypatch.chdir(tmp_path)  # the docs' "configs/vmc_sim.toml" away from the checkout: the shipped one
    assert load_config("configs/vmc_sim.toml").path == resource_dir("configs") / "vmc_sim.toml"
    (tmp_path / "configs").mkdir()  # a user's own configs/ folder comes first
    (tmp_path / "configs" / "vmc_sim.toml").write_text('[source]\nuri = "vmc://127.0.0.1:40000"\n')
    assert load_config("configs/vmc_sim.toml").source == "vmc://127.0.0.1:40000"
    with pytest.raises(ConfigError, match="nope.toml"):
        load_config("configs/nope.toml")


@pytest.mark.parametrize(
    "raw, field, value",
    [
        ({"node": {"rate_hz": 10}}, "rate_hz", "10"),
        ({"node": {"rate_hz": "fast"}}, "node.rate_hz", "'fast'"),
        ({"node": {"sync": "sometimes"}}, "sync", "'sometimes'"),
        ({"stream": {"lookahead_frames": 64}}, "lookahead_frames", "64"),
        ({"stream": {"lookahead_frames": 2.5}}, "stream.lookahead_frames", "2.5"),
        ({"stream": {"ease_s": -1}}, "ease_s", "-1"),
        ({"stream": {"rest_shape": "claw"}}, "rest_shape", "claw"),
        ({"stream": {"max_gap_s": 0.05}}, "max_gap_s", "0.05"),
        ({"stream": {"colour": 1}}, "stream.colour", "1"),
        ({"stream": {"speculate": "yes"}}, "stream.speculate", "'yes'"),
        ({"stream": {"blend_ticks": 0.5}}, "stream.blend_ticks", "0.5"),
        ({"stream": {"blend_ticks": True}}, "stream.blend_ticks", "True"),
        ({"sinks": {"uris": ["record:x.npz", 3]}}, "sinks.uris[1]", "3"),
        ({"model": {"mode": "planned"}}, "source.uri", "vmc://"),
        ({"model": {"mode": "dream"}}, "model.mode", "'dream'"),
        ({"model": {"threads": 0}}, "model.threads", "0"),
        ({"model": {"threads": 100000}}, "model.threads", "100000"),  # more than the machine's CPUs
        ({"stream": {"history_samples": 10_000_000_000}}, "history_samples", "10000000000"),
        ({"node": {"log_level": "loud"}}, "node.log_level", "'loud'"),
        ({"extra": {}}, "[extra]", "extra"),
    ],
)
def test_errors_name_field_and_value(raw, field, value):
    base = {"source": {"uri": "vmc://127.0.0.1:39539"}}
    for k, v in raw.items():
        base[k] = {**base.get(k, {}), **v}
    with pytest.raises(ConfigError) as e:
        parse_config(base, "my.toml")
    msg = str(e.value)
    assert "my.toml" in msg and field in msg and value in msg, msg


def test_missing_source_and_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="source.uri"):
        parse_config({}, "x.toml")
    p = tmp_path / "broken.toml"
    p.write_text("[node\nrate_hz = 60")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
