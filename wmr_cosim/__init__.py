"""wmr-cosim: FMI 2.0 co-simulation of a tricycle mobile robot and a generic fmpy-based master."""

__version__ = "0.1.0"
