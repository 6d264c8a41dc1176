"""`python -m bearing_as_sim.experiment`: the batch experiment, AS against CLF-only (bearing_as_sim.cli.experiment)."""
import sys

from bearing_as_sim.cli.common import run_cli
from bearing_as_sim.cli.experiment import main as _experiment


def main(argv=None) -> int:
    return run_cli(_experiment, argv)


if __name__ == "__main__":
    sys.exit(main())
