"""``b2h-robot synth``: a value that is not a number is refused naming the option and what it expects, not with the
name of the parser's Python function (``invalid _positive_int value``)."""

from __future__ import annotations

import pytest

from b2h_robot.cli.main import main as cli_main


@pytest.mark.parametrize("option, value, words", [("--speakers", "x", "expected a positive integer, got 'x'"),
                                                   ("--minutes", "abc", "expected a positive number, got 'abc'")])
def test_a_value_that_is_not_a_number_names_what_is_expected(tmp_path, capsys, option, value, words):
    with pytest.raises(SystemExit) as e:
        cli_main(["synth", "--out", str(tmp_path / "c"), "--quiet", option, value])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: {words}" in err and "_positive" not in err
    assert not (tmp_path / "c").exists()
