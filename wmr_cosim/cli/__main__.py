"""``python -m wmr_cosim.cli``: the ``wmr-cosim`` command."""

from wmr_cosim.cli.main import entry

entry()
