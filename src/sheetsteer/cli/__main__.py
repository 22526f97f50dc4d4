"""``python -m sheetsteer.cli``: the ``sheetsteer`` command."""

import sys

from sheetsteer.cli import main

if __name__ == "__main__":  # imported (by the docs' autosummary, say), it runs nothing
    sys.exit(main())
