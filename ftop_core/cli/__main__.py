"""``python -m ftop_core.cli``: the ``ftop`` command (Ctrl-C during start-up handled as there)."""

import sys

from . import console

sys.exit(console())
