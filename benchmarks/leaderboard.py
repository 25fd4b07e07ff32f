"""The main job: the SPEC's results table on a district, as `coordbench leaderboard` does.

    python benchmarks/leaderboard.py [--district vermont25] [--budget quick] [--seeds 1] [--out results/leaderboard]
"""

import sys

from coordbench.cli import main

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = ("--district vermont3 --budget smoke --controllers rbc,midpoint --executor serial --no-figures "
            "--out {tmp}/leaderboard")

if __name__ == "__main__":
    sys.exit(main(["leaderboard", *sys.argv[1:]]))
