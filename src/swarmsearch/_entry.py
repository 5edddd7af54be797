"""The console script's entry point: a Ctrl-C while the command line is still loading
(``swarmsearch.cli`` imports argparse and more) ends like one during a command, in one
line and exit code 130, instead of a ``KeyboardInterrupt`` traceback.

Only the interpreter's own start-up, before this module runs, is left unguarded.
"""

from __future__ import annotations

import sys


def main() -> int:
    """Load the command line and run it (see :func:`swarmsearch.cli.main`)."""
    try:
        from swarmsearch.cli import main as run
    except KeyboardInterrupt:
        print("swarmsearch: interrupted", file=sys.stderr)
        return 130
    return run()
