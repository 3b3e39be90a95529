"""``python -m irsfusion ...``: the same command line as the ``irsfusion`` script."""

import sys

from .cli import main

sys.exit(main())
