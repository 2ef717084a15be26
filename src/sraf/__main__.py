"""``python -m sraf``: the ``sraf`` command line (``python -m sraf compile``, ``python -m sraf plan ...``)."""

import sys

from .cli import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
