"""``python -m coop_tools.sweep``: the ``scripts/coop sweep`` command."""

import sys

from coop_tools.sweep.cli import main

if __name__ == "__main__":
    sys.exit(main())
