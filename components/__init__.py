"""The project's FMU components, one sub-package per FMU.

Each sub-package holds ``model.py`` (the equations as pure functions, no FMI), ``slave.py``
(the slave class, one source for the FMI 2.0 and FMI 3.0 editions) and a README with
equations, ports, parameters and a reference result. ``component_core.py`` is the
FMI-version-neutral plumbing, ``fmi_support.py`` (pythonfmu) and ``fmi3_support.py``
(pythonfmu3) the two bindings. Only relative imports are used inside, because the build
bundles each component under a package name unique to its FMU and edition.
"""
