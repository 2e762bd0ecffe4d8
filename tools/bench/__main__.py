"""``python -m tools.bench`` (``./volray bench``)."""

import sys

from .runner import main

if __name__ == "__main__":
    sys.exit(main())
