"""Design, part 3: the sampled-data loop the master runs, and the largest stable step."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmr_components.motor_control import model as motor_model
from wmr_components.tricycle_plant import model as plant_model
from wmr_cosim.robot.design.gains import GS_ORDER, PLANT_KEEP, STATE_NAMES, DesignError
from wmr_cosim.robot.design.linear import (
    OperatingPoint,
    drive_share,
    equilibrium,
    full_plant_state,
    jacobian,
    motor_targets,
    motor_voltages,
    path_command,
)
from wmr_cosim.robot.design.loop import LoopSetup


@dataclass(frozen=True)
class _Unit:
    """One instance as a discrete linear system over its own step: s+ = A s + B w; y = C s + D w.

    ``w`` are the inputs as last set by the master (held), ``y`` the outputs as read.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    multiple: int
    states: tuple[str, ...]
    inputs: tuple[str, ...]


@dataclass(frozen=True)
class Linearization:
    """The instances linearized one by one at the operating point (continuous plant)."""

    plant_a: np.ndarray  # 7 x 7, reduced plant state (STATE_NAMES[:7])
    plant_b: np.ndarray  # 7 x 2, voltages (u_drive, u_steer)
    plant_c: np.ndarray  # outputs PLANT_OUT from the plant state
    path_d: np.ndarray  # 1 x 3: alpha_ref from (y, theta, v)
    motor_step: Callable[[float], tuple[np.ndarray, np.ndarray]]  # h -> (A, B) of the integrals
    motor_c: np.ndarray  # 2 x 2: voltages from the integrals
    motor_d: np.ndarray  # 2 x 4: voltages from the inputs MOTOR_IN


PLANT_OUT = ("y", "theta", "v", "alpha", "omega_steer", "omega_drive")


PATH_IN = ("y", "theta", "v")


MOTOR_IN = ("alpha_ref", "alpha", "omega_steer", "omega_drive")


def linearize_components(setup: LoopSetup, op: OperatingPoint | None = None) -> Linearization:
    """Each instance's model functions linearized at the operating point (central differences).

    The motor's and the path's functions are affine near the operating point, so the
    differences are exact there; the plant's are the Jacobians of ``derivatives``.

    Args:
        setup: the resolved loop.
        op: the operating point (None: computed with :func:`equilibrium`).
    """
    op = op or equilibrium(setup)
    p = setup.plant
    c = plant_model.derived_constants(p)
    xp0, u0 = op.state[:7], np.array(op.voltages)

    def f_plant(xu: np.ndarray) -> np.ndarray:
        dx = plant_model.derivatives(full_plant_state(xu[:7]), xu[7], xu[8], p, c)
        return np.array([dx[i] for i in PLANT_KEEP])

    jac = jacobian(f_plant, np.concatenate([xp0, u0]))

    def g_plant(xp: np.ndarray) -> np.ndarray:
        out = plant_model.outputs(full_plant_state(xp), p)
        return np.array([out[n] for n in PLANT_OUT])

    plant_c = jacobian(g_plant, xp0)
    gains = setup.path_gains()
    w_path0 = np.array([xp0[0], xp0[1], xp0[3]])
    path_d = jacobian(lambda w: np.array([path_command(setup, gains, *w)]), w_path0)

    y0 = g_plant(xp0)
    w_motor0 = np.array([path_command(setup, gains, *w_path0), y0[3], y0[4], y0[5]])
    m = setup.motor

    def motor_update(sw: np.ndarray, h: float) -> np.ndarray:
        alpha_ref, alpha, omega_s, omega_d = sw[2:]
        target_d, target_s = motor_targets(setup, alpha_ref, alpha)
        loops = []
        for k, (target, omega) in enumerate(((target_d, omega_d), (target_s, omega_s))):
            loop = motor_model.VelocityLoop(float(sw[k]), op.omega0[k])
            loop.update(target, omega, m["ka"], m["kv"], m["voltage_limit"], h)
            loops.append(loop.integral)
        return np.array(loops)

    sw0 = np.concatenate([op.state[7:9], w_motor0])

    def motor_step(h: float) -> tuple[np.ndarray, np.ndarray]:
        jm = jacobian(lambda sw: motor_update(sw, h), sw0)
        return jm[:, :2], jm[:, 2:]

    def motor_out(sw: np.ndarray) -> np.ndarray:
        return np.array(motor_voltages(setup, sw[:2], op.omega0, sw[5], sw[4]))

    jo = jacobian(motor_out, sw0)
    return Linearization(jac[:, :7], jac[:, 7:], plant_c, path_d, motor_step, jo[:, :2], jo[:, 2:])


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with an 18-term Taylor series.

    For the 9 x 9 matrices here this is ~100 x faster than ``scipy.linalg.expm`` (whose
    overhead dominates at this size), which matters for the step scans; after scaling to a
    norm <= 1/2 the truncation error is below 1e-21 (tests compare with scipy).
    """
    norm = float(np.max(np.sum(np.abs(m), axis=0))) if m.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    x = m / 2.0**squarings
    term = np.eye(len(m))
    total = term.copy()
    for j in range(1, 19):
        term = term @ x / j
        total += term
    for _ in range(squarings):
        total = total @ total
    return total


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization over h (the plant's RK4 substeps resolve it)."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a * h
    big[:n, n:] = b * h
    e = _expm(big)
    return e[:n, :n], e[:n, n:]


@dataclass
class SampledLoop:
    """The master's loop as a linear map over one period of ``period`` base steps.

    The state stacks, per instance, its internal state and its held inputs: plant (7 + 2),
    path (0 + 3), motor (2 + 4). ``matrix`` maps the state at t_n to t_n+period.
    """

    matrix: np.ndarray
    period: int  # base steps (lcm of the step multiples)
    base_step: float
    algorithm: str
    labels: tuple[str, ...] = ()  # "instance.name" of each state (inputs: "(held)")

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the period map."""
        return np.linalg.eigvals(self.matrix)

    @property
    def spectral_radius(self) -> float:
        """Spectral radius per base step, rho(period map) ** (1 / period)."""
        return float(np.max(np.abs(self.eigenvalues))) ** (1.0 / self.period)

    def critical_mode(self) -> tuple[complex, float]:
        """The eigenvalue of largest modulus (period map) and its share in the drive block.

        The drive block is the speed, the drive current and integral and the values the
        master carries between them (held u_drive, omega_drive, the path's v input).
        """
        drive = [
            lab
            for lab in self.labels
            if lab.split(".")[1].split()[0] in ("v", "i_drive", "I_drive", "u_drive", "omega_drive")
        ]
        share = drive_share(self.matrix, list(self.labels), drive)
        values = np.linalg.eigvals(self.matrix)
        k = int(np.argmax(np.abs(values)))
        return complex(values[k]), float(share[k])


def _units(lin: Linearization, setup: LoopSetup, h: float) -> dict[str, _Unit]:
    mult = setup.multiples
    pa, pb = _zoh(lin.plant_a, lin.plant_b, mult["plant"] * h)
    ma, mb = lin.motor_step(mult["motor"] * h)
    return {
        "plant": _Unit(
            "plant",
            pa,
            pb,
            lin.plant_c,
            np.zeros((len(PLANT_OUT), 2)),
            mult["plant"],
            STATE_NAMES[:7],
            ("u_drive", "u_steer"),
        ),
        "path": _Unit(
            "path",
            np.zeros((0, 0)),
            np.zeros((0, 3)),
            np.zeros((1, 0)),
            lin.path_d,
            mult["path"],
            (),
            PATH_IN,
        ),
        "motor": _Unit(
            "motor", ma, mb, lin.motor_c, lin.motor_d, mult["motor"], STATE_NAMES[7:], MOTOR_IN
        ),
    }


# input of instance -> (source instance, index of its output)
_FEEDS: dict[str, list[tuple[str, int]]] = {
    "plant": [("motor", 0), ("motor", 1)],
    "path": [("plant", PLANT_OUT.index(n)) for n in PATH_IN],
    "motor": [("path", 0)] + [("plant", PLANT_OUT.index(n)) for n in MOTOR_IN[1:]],
}


def sampled_loop(
    setup: LoopSetup,
    base_step: float,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
) -> SampledLoop:
    """The linear map of the master's macro steps over one period, at ``base_step``.

    Reproduces :mod:`wmr_cosim.engine.master`: at macro step n every instance with
    ``n % step_multiple == 0`` is due. Gauss-Seidel goes in ``setup.order`` (plant -> path
    -> motor for the standard wiring); each due
    instance sets its inputs from the newest outputs (ones read earlier in the same macro
    step included), steps, and its outputs are read. Jacobi sets all due inputs from the
    outputs read at the end of the previous macro step, then steps all. An output with direct
    feedthrough, read after doStep, uses the inputs set before it (FMU semantics).

    Args:
        setup: the resolved loop (step multiples and Gauss-Seidel order from it).
        base_step: the master's base step h [s].
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here; pass them when calling this often).
    """
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise DesignError(f"algorithm {algorithm!r}: expected 'gauss-seidel' or 'jacobi'")
    lin = lin or linearize_components(setup)
    units = _units(lin, setup, base_step)
    # layout of the master's state: per unit [internal state, held inputs]
    offset: dict[str, tuple[slice, slice]] = {}
    labels: list[str] = []
    k = 0
    for name in GS_ORDER:
        u = units[name]
        ns, ni = u.A.shape[0], u.B.shape[1]
        offset[name] = (slice(k, k + ns), slice(k + ns, k + ns + ni))
        labels += [f"{name}.{s}" for s in u.states] + [f"{name}.{i} (held)" for i in u.inputs]
        k += ns + ni
    n = k
    # outputs of all units as rows of one matrix O: y = O z
    out_rows: dict[str, np.ndarray] = {}
    for name, u in units.items():
        s, w = offset[name]
        o = np.zeros((u.C.shape[0], n))
        o[:, s] = u.C
        o[:, w] = u.D
        out_rows[name] = o

    def set_inputs(name: str) -> np.ndarray:
        """z -> z with the held inputs of ``name`` replaced by the outputs feeding them."""
        t = np.eye(n)
        _, w = offset[name]
        rows = np.vstack([out_rows[src][j] for src, j in _FEEDS[name]])
        t[w, :] = rows
        return t

    def do_step(name: str) -> np.ndarray:
        t = np.eye(n)
        s, w = offset[name]
        u = units[name]
        if u.A.size:
            t[s, :] = 0.0
            t[s, s] = u.A
            t[s, w] = u.B
        return t

    period = math.lcm(*(u.multiple for u in units.values()))
    macro: dict[tuple[str, ...], np.ndarray] = {}  # the map of one macro step, by who is due
    total = np.eye(n)
    for step in range(period):
        due = tuple(name for name in setup.order if step % units[name].multiple == 0)
        if due not in macro:
            t = np.eye(n)
            if algorithm == "gauss-seidel":
                for name in due:
                    t = do_step(name) @ set_inputs(name) @ t
            else:
                # all due inputs from the values held at t_n: one simultaneous update
                for name in due:
                    _, w = offset[name]
                    t[w, :] = set_inputs(name)[w, :]
                for name in due:
                    t = do_step(name) @ t
            macro[due] = t
        total = macro[due] @ total
    return SampledLoop(total, period, base_step, algorithm, tuple(labels))


def spectral_radius(
    setup: LoopSetup,
    base_step: float,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
) -> float:
    """Spectral radius per base step of the sampled loop at ``base_step`` [s].

    Args:
        setup: the resolved loop.
        base_step: the base step h [s].
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here).
    """
    return sampled_loop(setup, base_step, algorithm, lin).spectral_radius


def step_limit(
    setup: LoopSetup,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
    h_min: float = 1e-5,
    h_max: float = 1.0,
    rel_tol: float = 1e-6,
) -> float:
    """The smallest base step [s] at which the sampled loop's spectral radius reaches 1.

    Scanned on a logarithmic grid from ``h_min`` (60 points per decade) for the first step
    with rho >= 1, then bisected to ``rel_tol``. Returns ``math.inf`` if the loop stays
    stable up to ``h_max``; raises :class:`DesignError` if it is unstable already at ``h_min``.

    Args:
        setup: the resolved loop.
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here).
        h_min: smallest base step scanned [s].
        h_max: largest base step scanned [s].
        rel_tol: relative accuracy of the bisection.
    """
    lin = lin or linearize_components(setup)

    def rho(h: float) -> float:
        return spectral_radius(setup, h, algorithm, lin)

    if rho(h_min) >= 1.0:
        raise DesignError(
            f"{algorithm}: the sampled loop is unstable already at a base step of {h_min:g} s"
        )
    n_points = int(round(60 * math.log10(h_max / h_min))) + 1
    grid = np.geomspace(h_min, h_max, n_points)
    lo = h_min
    for h in grid[1:]:
        if rho(float(h)) >= 1.0:
            hi = float(h)
            break
        lo = float(h)
    else:
        return math.inf
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        if rho(mid) >= 1.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)
