"""``python -m eetorch.convert FORMAT SRC OUT``: see :mod:`eetorch.convert.cli`."""

import sys

from eetorch.convert.cli import main

if __name__ == "__main__":
    sys.exit(main())
