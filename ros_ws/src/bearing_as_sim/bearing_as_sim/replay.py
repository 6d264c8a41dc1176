"""`python -m bearing_as_sim.replay BAG --out DIR`: a run's metrics and figure from its bag (bearing_as_sim.cli.replay)."""
import sys

from bearing_as_sim.cli.replay import main

if __name__ == "__main__":
    sys.exit(main())
