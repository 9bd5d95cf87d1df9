"""``python -m progal`` is the ``progal`` command."""

import sys

from progal.cli import main

sys.exit(main())
