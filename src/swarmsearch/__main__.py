"""``python -m swarmsearch`` runs the command line."""

import sys

from swarmsearch.cli import main

sys.exit(main())
