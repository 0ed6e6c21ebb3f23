"""The co-simulation engine: runs FMI 2.0 and 3.0 FMUs of any origin; knows no robot.

Its modules, from the bottom up:

- :mod:`~wmr_cosim.engine.archive`: FMU (and other) archives as untrusted input;
- :mod:`~wmr_cosim.engine.options`: the choices a run offers (algorithms, logging, adaptive);
  :mod:`~wmr_cosim.engine.solver_options`: the integrator of a model-exchange instance;
- :mod:`~wmr_cosim.engine.sources`: signals that drive unconnected inputs;
- :mod:`~wmr_cosim.engine.results`: :class:`Result`, the recorder and the CSV writer;
- :mod:`~wmr_cosim.engine.graph`: output dependencies, algebraic loops, execution order;
- :mod:`~wmr_cosim.engine.model_description`: reading and checking model descriptions;
- :mod:`~wmr_cosim.engine.plan`: instances, connections and the checked plan of a run;
- :mod:`~wmr_cosim.engine.instance`: one running FMU instance (the instance seam, FMI 2.0
  co-simulation), :mod:`~wmr_cosim.engine.fmi3`: FMI 3.0 co-simulation,
  :mod:`~wmr_cosim.engine.model_exchange`: model exchange (FMI 2.0 and 3.0),
  :mod:`~wmr_cosim.engine.instances`: which of them runs an instance;
- :mod:`~wmr_cosim.engine.algorithms`: how the instances advance in time (the algorithm seam:
  Gauss-Seidel and Jacobi), :mod:`~wmr_cosim.engine.adaptive`: the adaptive step;
- :mod:`~wmr_cosim.engine.master`: :class:`CoSimulation`, which plans, loads, initializes and
  runs; :mod:`~wmr_cosim.engine.isolate`: the same run in a child process.

Nothing is imported here, so that importing one light module (``options``) stays cheap.
"""
