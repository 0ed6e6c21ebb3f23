"""The README's command table is in step with the argument parser (issue 19).

Every subcommand has a row, and every option of a subcommand appears in its row (its long
name), so the synopses say everything a user can type.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from wmr_cosim.cli import make_parser

README = Path(__file__).resolve().parent.parent / "README.md"


def _rows() -> dict[str, str]:
    rows = {}
    for line in README.read_text().splitlines():
        m = re.match(r"\| `wmr-cosim ([a-z-]+)", line)
        if m:
            rows[m.group(1)] = re.split(r"(?<!\\)\|", line)[1]  # an escaped pipe stays in
    return rows


def test_every_command_and_option_is_in_the_readme_table():
    parser = make_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    rows = _rows()
    assert set(rows) == set(sub.choices), "README command table vs wmr-cosim --help"
    missing = []
    for name, sp in sub.choices.items():
        for action in sp._actions:
            if not action.option_strings or "-h" in action.option_strings:
                continue
            option = max(action.option_strings, key=len)
            if not re.search(re.escape(option) + r"(?![\w-])", rows[name]):
                missing.append(f"{name} {option}")
    assert not missing, f"options missing in the README table: {missing}"
