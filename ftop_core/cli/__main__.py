"""``python -m ftop_core.cli``: the ``ftop`` command."""

import sys

from .commands import main

sys.exit(main())
