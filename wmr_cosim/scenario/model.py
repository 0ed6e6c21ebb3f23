"""A scenario in memory: its instances, connections, sources, times and recording.

:class:`Scenario` is what every scenario format loads into (TOML: :mod:`wmr_cosim.scenario.toml`,
SSP: :mod:`wmr_cosim.scenario.ssp`) and what turns into the engine's objects
(:meth:`Scenario.cosimulation`). Our components are named by the build's list of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from wmr_cosim import build
from wmr_cosim.engine.solver_options import SolverSettings
from wmr_cosim.engine.sources import Source
from wmr_cosim.errors import ScenarioError

# FMU names that mean "our component" rather than a path: the build's list
COMPONENT_NAMES = tuple(build.COMPONENTS)
# editions of our components ("python": pythonfmu / pythonfmu3, "native": C), FMI versions
EDITIONS = ("python", "native")
FMI_VERSIONS = ("2.0", "3.0")


@dataclass
class InstanceConfig:
    """One instance of a scenario: its FMU (component name or path) and settings."""

    name: str
    fmu: str
    step_multiple: int = 1
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)
    # scenario name -> FMU variable name, for an FMU whose ports are named differently
    ports: dict[str, str] = field(default_factory=dict)
    # which build of our component (see wmr_cosim.build.fmu_path); only for component names
    edition: str = "python"
    fmi_version: str = "2.0"
    # "co-simulation" or "model-exchange" (None: co-simulation where the FMU has it)
    interface: str | None = None
    # the integrator of a model-exchange instance (None: the engine's defaults)
    solver: SolverSettings | None = None

    @property
    def component(self) -> str | None:
        """Our component name if the FMU is one of ours, else None."""
        return self.fmu if self.fmu in COMPONENT_NAMES else None

    @property
    def kind(self) -> str | None:
        """Which of our components this instance is, also for a path to one of our FMUs.

        A path counts when its file is named like our FMU (``.../TricyclePlant.fmu``, as in
        an exported SSP); used to recognise the plant, motor and path roles for plots,
        summaries and the monolithic reference. Unlike :attr:`component` it never causes a
        build.
        """
        if self.component:
            return self.component
        stem = Path(self.fmu).stem
        return stem if stem in COMPONENT_NAMES else None


@dataclass
class Scenario:
    """A loaded and checked scenario file.

    The fields mirror the file (``docs/scenarios.md``): ``instances`` maps names to
    :class:`InstanceConfig`, ``connections`` holds ``(source, target)`` pairs of
    ``"instance.variable"`` names, ``sources`` maps ``"instance.input"`` to a signal of
    :mod:`wmr_cosim.engine.sources`, ``record`` is the list of recorded names (None: all outputs),
    ``plots`` the plot kinds; times in s. ``path`` is the file it was read from (None if
    built in code); relative FMU paths are relative to its folder. Change a copy with
    :meth:`with_overrides`, :func:`wmr_cosim.configure` or :func:`dataclasses.replace`.
    """

    path: Path | None
    name: str
    description: str
    instances: dict[str, InstanceConfig]
    connections: list[tuple[str, str]]
    sources: dict[str, Source]
    start_time: float = 0.0
    stop_time: float = 1.0
    base_step: float = 1e-3
    algorithm: str = "gauss-seidel"
    record_interval: float | None = None
    record: list[str] | None = None
    plots: list[str] = field(default_factory=list)
    # [scenario.adaptive]: wmr_cosim.engine.adaptive.AdaptiveSettings (None: its defaults)
    adaptive: Any = None
    # [scenario.loops]: wmr_cosim.engine.options.LoopSettings (None: loops are refused)
    loops: Any = None

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with ``instance.variable`` parameter/start values changed.

        Unknown instances raise ScenarioError here; unknown variables are rejected when the
        FMU's model description is read (``CoSimulation.check``).

        Args:
            overrides: ``{"instance.variable": value}`` (as ``--set`` on the command line).
        """
        instances = {
            k: replace(v, parameters=dict(v.parameters), ports=dict(v.ports))
            for k, v in self.instances.items()
        }
        for key, value in overrides.items():
            inst, _, var = key.partition(".")
            if not var or inst not in instances:
                raise ScenarioError(
                    f"--set {key}={value!r}: expected instance.variable with an instance of "
                    f"{sorted(instances)}"
                )
            instances[inst].parameters[var] = value
        return replace(self, instances=instances)

    def fmu_variable(self, name: str) -> str:
        """``"instance.variable"`` with the variable renamed by the instance's ``ports`` table.

        Names that are not in the table (or not of the form instance.variable) are returned
        unchanged.

        Args:
            name: ``"instance.variable"`` with the variable as the scenario names it.
        """
        inst, dot, var = name.partition(".")
        config = self.instances.get(inst)
        if not dot or config is None or var not in config.ports:
            return name
        return f"{inst}.{config.ports[var]}"

    def fmu_paths(
        self, fmu_dir: Path | None = None, rebuild: bool = True, log=None
    ) -> dict[str, Path]:
        """Instance name -> FMU path; our components are (re)built first if stale.

        Args:
            fmu_dir: folder of the component FMUs (None: the default of
                :func:`wmr_cosim.build.default_fmu_dir`).
            rebuild: build the component FMUs whose sources changed before returning.
            log: callable for the build's progress messages, or None for silence.
        """
        ours = [i for i in self.instances.values() if i.component]
        if ours and rebuild:
            for edition in sorted({(i.edition, i.fmi_version) for i in ours}):
                names = sorted({i.component for i in ours if (i.edition, i.fmi_version) == edition})
                build.build(names, fmu_dir, log=log, editions=[edition])
        paths = {}
        for inst in self.instances.values():
            if inst.component:
                paths[inst.name] = build.fmu_path(
                    inst.component, fmu_dir, inst.edition, inst.fmi_version
                )
            else:
                p = Path(inst.fmu).expanduser()
                if not p.is_absolute() and self.path is not None:
                    p = self.path.parent / p
                paths[inst.name] = p
        return paths

    def cosimulation(
        self,
        fmu_dir: Path | None = None,
        output_csv: Path | None = None,
        progress: bool = False,
        fmu_logging: str = "warning",
        rebuild: bool = True,
        algorithm: str | None = None,
        base_step: float | None = None,
        real_time: float | None = None,
    ):
        """Build the :class:`~wmr_cosim.engine.master.CoSimulation` for this scenario.

        Args:
            fmu_dir: folder of the component FMUs (None: the default).
            output_csv: CSV file the master writes the rows to as the run goes.
            progress: show a progress bar on stderr.
            fmu_logging: FMU messages forwarded to Python logging (``"off"``, ``"error"``,
                ``"warning"``, ``"info"``, ``"debug"``).
            rebuild: build stale component FMUs first.
            algorithm: ``"gauss-seidel"``, ``"jacobi"`` or ``"adaptive"`` instead of the
                scenario's (None: the scenario's).
            base_step: base step [s] instead of the scenario's (None: the scenario's).
            real_time: pace the run at this many simulated seconds per wall-clock second
                (None: as fast as possible); not with the adaptive algorithm.
        """
        from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec

        paths = self.fmu_paths(fmu_dir, rebuild)
        # the master sees the FMUs' own variable names: translate through the ports tables
        fmu_name = self.fmu_variable
        specs = [
            InstanceSpec(
                name=i.name,
                fmu=paths[i.name],
                step_multiple=i.step_multiple,
                parameters={i.ports.get(k, k): v for k, v in i.parameters.items()},
                interface=i.interface,
                solver=i.solver,
            )
            for i in self.instances.values()
        ]
        make: Any = CoSimulation
        extra: dict[str, Any] = {}
        if self.loops is not None and self.loops.active:
            if (algorithm or self.algorithm) == "adaptive":
                raise ScenarioError(
                    "loops are solved within a fixed-step algorithm ('gauss-seidel' or "
                    "'jacobi'), not with algorithm 'adaptive'",
                    field="loops.solver",
                )
            from wmr_cosim.engine.loops import LoopCoSimulation

            make = LoopCoSimulation
            nominal = {fmu_name(k): v for k, v in self.loops.nominal.items()}
            extra["loops"] = replace(self.loops, nominal=nominal)
        elif (algorithm or self.algorithm) == "adaptive":
            from wmr_cosim.engine.adaptive import AdaptiveCoSimulation, AdaptiveSettings

            if real_time is not None:
                raise ScenarioError(
                    "real-time pacing runs with the gauss-seidel and jacobi algorithms, "
                    "not with adaptive",
                    field="algorithm",
                )
            make = AdaptiveCoSimulation
            settings = self.adaptive or AdaptiveSettings()
            # the nominal table uses scenario names, the master the FMU's
            nominal = {fmu_name(k): v for k, v in settings.nominal.items()}
            extra["adaptive"] = replace(settings, nominal=nominal)
        return make(
            specs,
            [Connection(fmu_name(s), fmu_name(t)) for s, t in self.connections],
            sources={fmu_name(k): v for k, v in self.sources.items()},
            start_time=self.start_time,
            stop_time=self.stop_time,
            base_step=base_step or self.base_step,
            algorithm=algorithm or self.algorithm,
            record=None if self.record is None else [fmu_name(r) for r in self.record],
            record_interval=self.record_interval,
            output_csv=output_csv,
            progress=progress,
            fmu_logging=fmu_logging,
            **extra,
            **({"real_time": real_time} if real_time is not None else {}),
        )
