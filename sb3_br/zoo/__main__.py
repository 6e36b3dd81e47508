"""``python -m sb3_br.zoo``: the ``sb3-br`` command line."""

import sys

from sb3_br.zoo.cli import main

if __name__ == "__main__":  # also keeps spawned worker processes from re-running the CLI
    sys.exit(main())
