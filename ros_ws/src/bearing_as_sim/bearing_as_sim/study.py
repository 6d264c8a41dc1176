"""`python -m bearing_as_sim.study`: which mode localizes -- AS and CLF-only with the oriented, yaw-free and
rotating tasks, paper and realistic profiles, two steps (bearing_as_sim.cli.study)."""
import sys

from bearing_as_sim.cli.common import run_cli
from bearing_as_sim.cli.study import main as _study


def main(argv=None) -> int:
    return run_cli(_study, argv)


if __name__ == "__main__":
    sys.exit(main())
