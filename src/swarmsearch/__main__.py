"""``python -m swarmsearch`` runs the command line."""

import sys

from swarmsearch._entry import main

if __name__ == "__main__":  # not when a spawned worker process imports this module
    sys.exit(main())
