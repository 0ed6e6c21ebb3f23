"""The package version (one place; the build stamps it into the FMUs it makes)."""

__version__ = "0.1.0"
