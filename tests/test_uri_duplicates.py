"""A URI parameter given twice is refused, never the last one silently taken (which hand a servo bus drives, which
hands a recording keeps)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import parse_qsl

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.common.uri import UriError, parse_uri
from b2h_robot.formats.clip import Clip, save_clip

ROOT = Path(__file__).resolve().parents[1]


def test_parse_uri_refuses_a_parameter_given_twice():
    params = {"hand": (str, None), "rate": (float, 30.0, (1.0, 1000.0))}
    assert parse_uri("x:PORT?hand=leap_left&rate=60", "x", params).params == {"hand": "leap_left", "rate": 60.0}
    for uri, key, values in [
        ("x:PORT?hand=leap_left&hand=leap_right", "hand", "('leap_left', then 'leap_right')"),
        ("x:PORT?hand=leap_left&rate=60&hand=leap_left", "hand", "('leap_left', then 'leap_left')"),  # same value
        ("x:PORT?rate=60&rate=", "rate", "('60', then '')"),
    ]:
        with pytest.raises(UriError) as e:
            parse_uri(uri, "x", params)
        assert str(e.value) == f"{uri}: parameter {key!r} given twice {values}; give it once"


def test_sinks_and_sources_refuse_a_repeated_parameter(tmp_path):
    from b2h_robot.sinks.registry import make_sink
    from b2h_robot.sources.registry import make_source

    with pytest.raises(UriError, match="parameter 'hand' given twice"):
        make_sink("dynamixel:/dev/ttyNOPE?hand=leap_left&hand=leap_right")
    with pytest.raises(UriError, match="parameter 'hands' given twice"):
        make_sink(f"record:{tmp_path / 'dup.npz'}?hands=leap_left&hands=leap_right")
    with pytest.raises(UriError, match="parameter 'speed' given twice"):
        make_source(f"replay:{tmp_path / 'in.npz'}?speed=1&speed=0")
    make_sink(f"record:{tmp_path / 'ok.npz'}?hands=leap_left,leap_right")  # a list is comma-separated


def test_run_with_a_repeated_parameter_is_one_line_and_records_nothing(tmp_path, capsys):
    arms = np.zeros((30, 6, 3))
    arms[:, 2, 2] = -1.0
    clip = save_clip(Clip(fps=30.0, arms=arms), tmp_path / "in.npz")
    out = tmp_path / "dup.npz"
    rc = main(["run", "--source", f"replay:{clip}?speed=0", "--sink", f"record:{out}?hands=leap_left&hands=leap_right",
               "--duration", "1", "--log-level", "error"])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("b2h-robot run: ")
    assert "parameter 'hands' given twice ('leap_left', then 'leap_right')" in err
    assert not out.exists()


def test_no_documented_uri_repeats_a_parameter():
    """What the refusal would break: a documented URI that takes a parameter twice on purpose (there is none)."""
    texts = [p.read_text() for p in [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"] if p.is_file()]
    uris = [u for t in texts for u in re.findall(r"\b[a-z0-9_]+:[^\s`'\"]*\?[^\s`'\")]+", t)]
    assert any("&" in u for u in uris)  # the scan does see URIs with several parameters
    for uri in uris:
        keys = [k.strip("[") for k, _ in parse_qsl(uri.split("?", 1)[1].replace("[", ""), keep_blank_values=True)]
        assert len(keys) == len(set(keys)), uri


def test_a_parameter_of_the_wrong_kind_says_what_it_must_be():
    spec = {"rate": (float, 1.0), "n": (int, 1), "on": (bool, False)}
    for q, words in (("rate=nan", "'rate' must be a finite number, got 'nan'"), ("n=2.5", "'n' must be an integer"),
                     ("on=maybe", "'on' must be true or false")):  # fmt: skip
        with pytest.raises(UriError, match=words):
            parse_uri(f"x:thing?{q}", "x", spec)
