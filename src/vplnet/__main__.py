"""``python -m vplnet``: the command line."""

import sys

from vplnet.cli import main

sys.exit(main())
