"""``python -m wmr_cosim``: the same as the ``wmr-cosim`` command."""

from wmr_cosim.cli import entry

if __name__ == "__main__":
    entry()
