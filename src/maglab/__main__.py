"""``python -m maglab``: the same as the ``maglab`` console script."""

import sys

from maglab.cli import main

sys.exit(main())
