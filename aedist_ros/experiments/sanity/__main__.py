"""``python -m aedist_ros.experiments.sanity``: the ``aedist_sanity`` command."""
import sys

from aedist_ros.experiments.sanity.cli import main

if __name__ == "__main__":
    sys.exit(main())
