"""``python -m aedist_ros.experiments.reproduce``: the ``reproduce`` command."""
import sys

from aedist_ros.experiments.reproduce.cli import main

if __name__ == "__main__":
    sys.exit(main())
