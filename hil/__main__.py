"""`python -m hil` is the same as the `tbg-hil` console script."""

import sys

from hil.cli import main

sys.exit(main())
