"""Build the component FMUs into fmus/ (same as `wmr-cosim build`); rebuilds only what changed."""

import sys

from wmr_cosim.build import main

if __name__ == "__main__":
    sys.exit(main())
