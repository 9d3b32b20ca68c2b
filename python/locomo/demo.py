"""`make demo`: the flagship solve through the command line."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main(["solve", "anymal_trot", "--out", "results"]))
