"""The ``wmr-cosim`` command line: the only layer that parses arguments and prints."""

from wmr_cosim.cli.main import entry, main, make_parser

__all__ = ["make_parser", "entry", "main"]
