"""`python -m bearing_as_sim.figures`: the README figures from an experiment directory (bearing_as_sim.cli.figures)."""
import sys

from bearing_as_sim.cli.figures import main

if __name__ == "__main__":
    sys.exit(main())
