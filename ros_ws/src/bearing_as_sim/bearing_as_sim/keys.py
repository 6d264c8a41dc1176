"""`python -m bearing_as_sim.keys`: keystores for signed messages (bearing_as_sim.cli.keys)."""
import sys

from bearing_as_sim.cli.keys import main

if __name__ == "__main__":
    sys.exit(main())
