"""Build the component FMUs into fmus/ (same as `wmr-cosim build`); rebuilds only what changed."""

import sys

from wmr_cosim.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
