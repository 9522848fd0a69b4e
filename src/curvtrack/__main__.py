"""``python -m curvtrack``: the same as the ``curvtrack`` command."""

import sys

from curvtrack.cli import main

sys.exit(main())
