"""The ``sheetsteer`` console command's entry point: a Ctrl-C while the package loads.

Importing anything under ``sheetsteer`` first runs the package's ``__init__`` (the
scenario and simulate layers, hence NumPy and numba: about 0.4 s), so a Ctrl-C in that
time would stop the import with a traceback before :func:`sheetsteer.cli.main` can catch
it.  This module lives outside the package and imports only ``sys``: it catches the
interrupt around that import and ends as ``cli.main`` does (one line, exit 130).  A
library user's ``import sheetsteer`` is not touched: only the console command runs this.
"""

from __future__ import annotations

import sys

#: sheetsteer.cli.EXIT_INTERRUPTED (128 + SIGINT), which this cannot import in time
EXIT_INTERRUPTED = 130


def main() -> int:
    """Load the command line and run it; a Ctrl-C during the load is one line, exit 130."""
    try:
        from sheetsteer.cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("sheetsteer: interrupted\n")
        return EXIT_INTERRUPTED
    return cli_main()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
