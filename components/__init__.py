"""The project's FMU components, one sub-package per FMU.

Each sub-package holds ``model.py`` (the equations as pure functions, no FMI), ``slave.py``
(the pythonfmu slave class) and a README with equations, ports, parameters and a reference
result. Only relative imports are used inside, because the build bundles each component
under a package name unique to its FMU.
"""
