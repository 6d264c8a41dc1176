"""`python -m bearing_as_sim.animate RUN_DIR|BAG --out FILE.gif|FILE.mp4`: top and 3-D views of a run (bearing_as_sim.cli.animate)."""
import sys

from bearing_as_sim.cli.animate import main

if __name__ == "__main__":
    sys.exit(main())
