"""The commands the documentation shows use options that exist, spelled exactly as the CLI defines them (the
CLI takes no abbreviations, so a documented abbreviation or a renamed option would fail for a user)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from b2h_robot.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
COMMAND = re.compile(r"b2h-robot\s+([a-z][a-z0-9-]*)([^`|;&]*)")
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def documented_options(text: str) -> list[tuple[int, str, str]]:
    """``(line, command, option)`` for every ``--option`` after ``b2h-robot COMMAND`` on a line of ``text``
    (a shell line continued with a backslash counts as one line; the command ends at a backtick, pipe, ``;``
    or ``&``)."""
    lines = text.splitlines()
    found, i = [], 0
    while i < len(lines):
        line, j = lines[i], i
        while lines[j].rstrip().endswith("\\") and j + 1 < len(lines):
            j += 1
            line += " " + lines[j]
        for m in COMMAND.finditer(line):
            words = m.group(2).split()
            command = m.group(1) + (f" {words[0]}" if words else "")
            found += [(i + 1, command, opt) for opt in OPTION.findall(m.group(2))]
        i = j + 1
    return found


COMMANDS = _subparsers(build_parser())  # built once: every subcommand module is imported to build it


def _parser_for(command: str) -> argparse.ArgumentParser | None:
    name, _, action = command.partition(" ")
    sp = COMMANDS.get(name)
    if sp is None:
        return None
    nested = _subparsers(sp)
    return nested.get(action) if nested else sp


def test_every_documented_option_exists_as_spelled():
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "scripts").glob("*.sh"))]
    checked, missing = 0, []
    for f in files:
        for line, command, opt in documented_options(f.read_text()):
            parser = _parser_for(command)
            if parser is None:  # prose ("b2h-robot is ...") or a hw action the line does not name
                continue
            checked += 1
            if opt not in parser._option_string_actions:
                missing.append(f"{f.relative_to(ROOT)}:{line}: b2h-robot {command.split()[0]} {opt}")
    assert not missing, "documented options the CLI does not have:\n" + "\n".join(missing)
    assert checked > 200  # the docs show a few hundred; far fewer means the scan broke, not that all is well


def test_the_scan_catches_a_wrong_option():
    text = "b2h-robot train --data C --out R --time-budget 5 \\\n    --mirror\nand `b2h-robot hw set-baud --new 9600`"
    found = documented_options(text)
    assert (1, "train --data", "--time-budget") in found and (1, "train --data", "--mirror") in found
    bad = [o for _, c, o in found if o not in _parser_for(c)._option_string_actions]
    assert bad == ["--time-budget", "--new"]
