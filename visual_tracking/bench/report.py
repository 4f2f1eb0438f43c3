"""The ending every benchmark shares: its figures as one JSON line, and in ``--json OUT``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any, Callable, Optional, Sequence


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """Give a benchmark's parser ``--json OUT``: where to write its figures."""
    parser.add_argument('--json', metavar='OUT', type=Path,
                        help='also write the figures to this file (JSON)')


def report(program: str, figures: Any, output: Optional[Path]) -> int:
    """
    Print ``figures`` as one JSON line and write them to ``output`` if given; the exit code.

    The line lets a script read the figures from the output without a file; a file that
    cannot be written is said on stderr (exit 1), since the figures were asked for there.
    """
    print(json.dumps(figures))
    if output is None:
        return 0
    try:
        output.write_text(json.dumps(figures, indent=2), encoding='utf-8')
    except OSError as error:
        print(f'{program}: cannot write {output}: {error}', file=sys.stderr)
        return 1
    return 0


def run_renamed(old: str, new: str, main: Callable[[Optional[Sequence[str]]], int],
                argv: Optional[Sequence[str]] = None) -> int:
    """Run ``main`` under its old command name ``old``, saying first that it is now ``new``."""
    print(f'{old} is now {new}; the old name goes in the next release', file=sys.stderr)
    return main(argv)
