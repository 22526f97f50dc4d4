"""``python -m sheetsteer.cli``: the ``sheetsteer`` command."""

import sys

from sheetsteer.cli import main

sys.exit(main())
