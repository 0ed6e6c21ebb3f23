"""Performance metrics of a path-following run, shared by ``compare`` and ``sweep``.

All metrics are computed from recorded results (SI units), so they work for any controller
FMU that has the path controller's ports (``e_y``, ``e_theta``, ``alpha_ref``) and any plant
with the plant's ports (``i_drive``, ``i_steer``, ``alpha``). Integrals use the trapezoidal
rule over the recorded samples, so they are as accurate as the recording interval allows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from wmr_cosim.engine.results import Result

#: Settling band: |e_y| must stay within this fraction of its largest magnitude ...
SETTLING_FRACTION = 0.02
#: ... or within this absolute band [m], whichever is larger.
SETTLING_FLOOR = 1e-3

#: metric name -> (unit, description); the order of the comparison tables.
METRICS: dict[str, tuple[str, str]] = {
    "rms_cross_track": ("m", "RMS of the cross-track error e_y over the run"),
    "max_cross_track": ("m", "largest |e_y|"),
    "final_cross_track": ("m", "|e_y| at the end of the run"),
    "max_heading_error": ("rad", "largest |e_theta|"),
    "settling_time": (
        "s",
        "time after which |e_y| stays within max(2 % of its largest value, 1 mm); NaN if never",
    ),
    "peak_steering_command": ("rad", "largest |alpha_ref|"),
    "rms_steering_command": ("rad", "RMS of alpha_ref"),
    "peak_steering_angle": ("rad", "largest |alpha| of the plant"),
    "electrical_energy": ("J", "integral of u_drive i_drive + u_steer i_steer (plant inputs)"),
}


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _rms(y: np.ndarray, t: np.ndarray) -> float:
    duration = float(t[-1] - t[0])
    if duration <= 0.0:
        return float(np.sqrt(np.mean(y * y)))
    return math.sqrt(_trapezoid(y * y, t) / duration)


def settling_time(t: np.ndarray, error: np.ndarray) -> float:
    """Time [s] from the start after which |error| stays inside the settling band.

    Args:
        t: sample times [s].
        error: the signal, e.g. the cross-track error [m].
    """
    magnitude = np.abs(error)
    band = max(SETTLING_FRACTION * float(magnitude.max(initial=0.0)), SETTLING_FLOOR)
    outside = np.nonzero(magnitude > band)[0]
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.nan  # still outside at the end
    return float(t[last + 1] - t[0])


def path_metrics(
    result: Result,
    *,
    path: str = "path",
    plant: str = "plant",
    voltages: Mapping[str, str] | None = None,
) -> dict[str, float]:
    """The metrics of :data:`METRICS` for one run.

    Args:
        result: recorded results with the columns named below.
        path: instance name of the path controller (columns ``e_y``, ``e_theta``,
            ``alpha_ref``).
        plant: instance name of the plant (columns ``alpha``, ``i_drive``, ``i_steer``).
        voltages: column names of the armature voltages fed to the plant, as
            ``{"drive": "motor.u_drive", "steer": "motor.u_steer"}`` (default: these).
            The plant saturates them at its voltage limit, which the caller's columns may not
            show; energy is computed from the recorded values.
    """
    names = set(result.names)
    t = result["time"]
    out: dict[str, float] = {}
    e_y = result[f"{path}.e_y"] if f"{path}.e_y" in names else None
    if e_y is not None:
        out["rms_cross_track"] = _rms(e_y, t)
        out["max_cross_track"] = float(np.max(np.abs(e_y)))
        out["final_cross_track"] = float(abs(e_y[-1]))
        out["settling_time"] = settling_time(t, e_y)
    if f"{path}.e_theta" in names:
        out["max_heading_error"] = float(np.max(np.abs(result[f"{path}.e_theta"])))
    if f"{path}.alpha_ref" in names:
        cmd = result[f"{path}.alpha_ref"]
        out["peak_steering_command"] = float(np.max(np.abs(cmd)))
        out["rms_steering_command"] = _rms(cmd, t)
    if f"{plant}.alpha" in names:
        out["peak_steering_angle"] = float(np.max(np.abs(result[f"{plant}.alpha"])))
    voltages = dict(voltages or {"drive": "motor.u_drive", "steer": "motor.u_steer"})
    power = np.zeros_like(t)
    have_power = False
    for motor, column in voltages.items():
        current = f"{plant}.i_{motor}"
        if column in names and current in names:
            power = power + result[column] * result[current]
            have_power = True
    if have_power:
        out["electrical_energy"] = _trapezoid(power, t)
    return {name: out[name] for name in METRICS if name in out}
