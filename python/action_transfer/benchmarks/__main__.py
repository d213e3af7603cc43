"""``python -m action_transfer.benchmarks``: see the package docs."""

import sys

from . import main

sys.exit(main())
