"""A tight reference for the plant near its end stops: scipy's DOP853 on ``model.derivatives``
with the contact located by events and the contact mode held between them.

The end stops switch the right-hand side (the damper's torque jumps by c_stop alpha_dot at
contact). The reference therefore integrates each smooth piece on its own: it stops at every
zero of ``model.stop_event_indicators`` (scipy locates it to machine precision), sets the mode
from ``model.stop_contact`` and goes on. Used by the tests of the Model Exchange edition and
to measure the co-simulation edition's error at a stop (``docs/model.md``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from wmr_components.tricycle_plant import model


def reference_run(
    p: model.PlantParameters,
    state0: list[float],
    voltages: Callable[[float], tuple[float, float]],
    h: float,
    n: int,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> tuple[np.ndarray, list[float]]:
    """States at t_k = k h (k = 0..n) with the voltages ``voltages(t_k)`` held over each step.

    Returns:
        The states, shape (n + 1, 11), and the times of the located contact changes.
    """
    c = model.derived_constants(p)
    state = list(state0)
    contact = model.stop_contact(state[model.IALPHA], state[model.IALPHA_DOT], p)
    states = [list(state)]
    switches: list[float] = []

    def gap(i: int) -> Callable[[float, np.ndarray], float]:
        def indicator(_t: float, y: np.ndarray) -> float:
            return model.stop_event_indicators(y[model.IALPHA], p)[i]

        indicator.terminal = True
        return indicator

    events = [gap(0), gap(1)]
    for k in range(n):
        t, t_end = k * h, (k + 1) * h
        ud, us = voltages(t)
        while True:

            def rhs(_t: float, y: np.ndarray, ud=ud, us=us, mode=contact) -> list[float]:
                return model.derivatives(list(y), ud, us, p, c, 0.0, mode)

            sol = solve_ivp(
                rhs, (t, t_end), state, method="DOP853", rtol=rtol, atol=atol, events=events
            )
            assert sol.success, sol.message
            state = list(sol.y[:, -1])
            if sol.status == 1:  # an indicator crossed zero: a possible contact change
                t = float(sol.t[-1])
                new = model.stop_contact(state[model.IALPHA], state[model.IALPHA_DOT], p)
                if new != contact:
                    switches.append(t)
                    contact = new
                # step off the root so that the same zero does not stop the solver again
                if t_end - t > 1e-12:
                    step = min(1e-9, 0.5 * (t_end - t))
                    sol = solve_ivp(
                        lambda _t, y, ud=ud, us=us, mode=contact: model.derivatives(
                            list(y), ud, us, p, c, 0.0, mode
                        ),
                        (t, t + step),
                        state,
                        method="DOP853",
                        rtol=rtol,
                        atol=atol,
                    )
                    state, t = list(sol.y[:, -1]), t + step
                    continue
            break
        states.append(state)
    return np.array(states), switches
