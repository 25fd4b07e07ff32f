"""The main job: the SPEC's results table on a district, as `coordbench leaderboard` does.

    python benchmarks/leaderboard.py [--district vermont25] [--budget quick] [--seeds 1] [--out results/leaderboard]
"""

import sys

from coordbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["leaderboard", *sys.argv[1:]]))
