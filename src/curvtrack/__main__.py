"""``python -m curvtrack``: the same as the ``curvtrack`` command."""

import sys

from curvtrack.cli import console

sys.exit(console())
