"""Design, part 1: motor models, gains and reference poles from the path pole and the separation."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wmr_components.path_controller import model as path_model
from wmr_components.tricycle_plant import model as plant_model
from wmr_cosim.errors import WmrCosimError

DEFAULT_SEPARATION = 10.0  # the paper's "much faster": each loop ten times the next


DEFAULT_TOLERANCE = 0.25  # a closed-loop pole this far (relative) from its target is reported


#: Names of the reduced state of the linearized closed loop.
STATE_NAMES: tuple[str, ...] = (
    "y",
    "theta",
    "alpha",
    "v",
    "alpha_dot",
    "i_drive",
    "i_steer",
    "I_drive",
    "I_steer",
)


# plant-state indices kept in the reduced state, in the order of STATE_NAMES[:7]
PLANT_KEEP = (
    plant_model.IY,
    plant_model.ITHETA,
    plant_model.IALPHA,
    plant_model.IV,
    plant_model.IALPHA_DOT,
    plant_model.II_DRIVE,
    plant_model.II_STEER,
)


# The Gauss-Seidel order the master derives for the standard wiring (wmr_cosim.engine.graph; the
# setup computes it from the components' declared output dependencies, see _gs_order).
GS_ORDER: tuple[str, ...] = ("plant", "path", "motor")


class DesignError(WmrCosimError):
    """The design tool cannot do what was asked (bad option, unsupported scenario, ...)."""


@dataclass(frozen=True)
class MotorModel:
    """One motor's loop constants with its load reflected to the shaft (L neglected).

    For armature voltage u the shaft speed obeys Omega' = b u - a Omega (+ load terms), so with
    eq. (7) the acceleration loop's pole is b ka + a.
    """

    name: str  # "drive" or "steer"
    inertia: float  # kg m^2, inertia at the motor shaft with the load reflected
    accel_per_volt: float  # rad/(s^2 V), b = kt / (R J)
    damping: float  # 1/s, a = (kt ke / R + viscous) / J (back-EMF and viscous friction)
    electrical_pole: float  # 1/s, R / L of the armature

    def accel_pole(self, ka: float) -> float:
        """Acceleration-loop pole b ka + a [1/s] of eq. (7) for the gain ka [V s/rad].

        Args:
            ka: acceleration-loop gain [V s/rad].
        """
        return self.accel_per_volt * ka + self.damping

    def ka_for(self, pole: float) -> float:
        """The ka [V s/rad] that puts this motor's acceleration-loop pole at ``pole`` [1/s].

        Args:
            pole: the wanted pole magnitude [1/s].
        """
        return (pole - self.damping) / self.accel_per_volt


def motor_models(p: plant_model.PlantParameters) -> tuple[MotorModel, MotorModel]:
    """The drive and steering motors of the plant, at alpha = 0 (straight-line motion).

    Drive: J = M11(0) r^2 / n_d^2 (the whole vehicle's inertia seen at the hub motor).
    Steering: J = I_f + n_s^2 J_s. The torque constant equals the back-EMF constant (SI).
    Coulomb friction and rolling resistance are left out: their regularised slopes are a
    numerical device (the check below shows what they do at the operating point).

    Args:
        p: the plant parameters.
    """
    c = plant_model.derived_constants(p)
    m11, _, _ = plant_model.mass_matrix(0.0, p, c)
    j_drive = m11 * p.wheel_radius**2 / p.gear_drive**2
    kt_d, r_d = p.torque_constant_drive, p.resistance_drive
    drive = MotorModel(
        "drive",
        j_drive,
        kt_d / (r_d * j_drive),
        (kt_d * kt_d / r_d + p.viscous_drive) / j_drive,
        r_d / p.inductance_drive,
    )
    j_steer = c.steer_inertia
    kt_s, r_s = p.torque_constant_steer, p.resistance_steer
    steer = MotorModel(
        "steer",
        j_steer,
        kt_s / (r_s * j_steer),
        (kt_s * kt_s / r_s + p.viscous_steer) / j_steer,
        r_s / p.inductance_steer,
    )
    return drive, steer


@dataclass(frozen=True)
class Gains:
    """Controller gains: path eq. (12) (kp, k1, k0; k if a triple pole), motor kv and ka."""

    kp: float  # 1/s, eq. (12) and the steering-angle loop (9)-(10)
    k1: float  # 1/s^2
    k0: float  # 1/s^3
    kv: float  # 1/s, velocity loops (7)-(8)
    ka: float  # V s/rad, acceleration loops (7)
    k: float | None = None  # 1/s, the triple pole of eq. (12), if the gains are of that form


def design_gains(
    p: plant_model.PlantParameters, k: float, separation: float = DEFAULT_SEPARATION
) -> Gains:
    """Section III's procedure: triple pole -k for eq. (12), then each loop N x faster.

    kp = 3k, k1 = 3k^2, k0 = k^3 (eq. (12)); kv = N kp (eq. (8) N times faster than eq. (9));
    ka such that the slower motor's acceleration-loop pole b ka + a is N kv.

    Args:
        p: the plant parameters (the motors' constants come from them).
        k: the path pole [1/s], > 0: eq. (12) gets a triple pole at -k.
        separation: N > 1: each loop N times faster than the one around it.
    """
    if not (math.isfinite(k) and k > 0.0):
        raise DesignError(f"--k {k!r}: the path pole must be a positive number [1/s]")
    if not (math.isfinite(separation) and separation > 1.0):
        raise DesignError(f"--separation {separation!r}: must be a number > 1")
    try:
        path = path_model.PathGains.triple_pole(k)
        kv = separation * path.kp
        ka = max(m.ka_for(separation * kv) for m in motor_models(p))
        finite = all(math.isfinite(g) for g in (path.kp, path.k1, path.k0, kv, ka))
    except OverflowError:  # k**3 of a huge k
        finite = False
    if not finite:
        raise DesignError(
            f"k = {k!r}, N = {separation!r}: the gains overflow the float range (k0 = k^3, "
            "ka grows with N^2 k); choose a smaller k or N"
        )
    if ka <= 0.0:
        raise DesignError(f"k = {k!r}, N = {separation!r}: no positive ka reaches N kv")
    return Gains(kp=path.kp, k1=path.k1, k0=path.k0, kv=kv, ka=ka, k=k)


@dataclass(frozen=True)
class Pole:
    """A pole with where it comes from.

    ``group`` is the loop ("path", "steering", "velocity", "acceleration", "armature"),
    ``source`` the equation, ``block`` the part of the linearized loop it belongs to: at
    alpha = 0 the drive ("drive": v, i_drive, I_drive) and the steering with the path
    ("steer": the other six states) decouple.
    """

    value: complex
    group: str
    source: str
    block: str


def reference_poles(gains: Gains, motors: Sequence[MotorModel]) -> dict[str, list[Pole]]:
    """The reference-model poles of the cascade design, by equation.

    ``"eq. (7)"``: -(b ka + a) of each motor; ``"eq. (8)"``: -kv; ``"eq. (9)"``: -kp;
    ``"eq. (11)"``: roots of s^2 + kv s + kv kp; ``"eq. (12)"``: roots of
    s^3 + kp s^2 + k1 s + k0; ``"eq. (12)+(11)"``: eq. (12) with the steering loop of
    eq. (11) in place of eq. (9), the roots of s^4 + kv s^3 + kv kp s^2 + kv k1 s + kv k0
    (what a finite kv does to the path poles); ``"armature"``: -R/L of each motor (the
    plant's fastest poles, which eq. (7)'s design neglects).

    Args:
        gains: the gains (designed or a scenario's).
        motors: the drive and steering motors (:func:`motor_models`).
    """
    eq11 = np.roots([1.0, gains.kv, gains.kv * gains.kp])
    if gains.k is not None:
        eq12 = [complex(-gains.k)] * 3  # np.roots would split the triple root by ~1e-5
    else:
        eq12 = [complex(z) for z in np.roots([1.0, gains.kp, gains.k1, gains.k0])]
    kv = gains.kv
    quartic = np.roots([1.0, kv, kv * gains.kp, kv * gains.k1, kv * gains.k0])
    return {
        "eq. (12)": [Pole(z, "path", "eq. (12)", "steer") for z in sorted(eq12, key=abs)],
        "eq. (9)": [Pole(complex(-gains.kp), "steering", "eq. (9)", "steer")],
        "eq. (11)": [
            Pole(complex(z), "steering", "eq. (11)", "steer") for z in sorted(eq11, key=abs)
        ],
        "eq. (12)+(11)": [
            Pole(complex(z), "path", "eq. (12)+(11)", "steer") for z in sorted_poles(quartic)
        ],
        "eq. (8)": [Pole(complex(-gains.kv), "velocity", "eq. (8)", "both")],
        "eq. (7)": [
            Pole(complex(-m.accel_pole(gains.ka)), "acceleration", f"eq. (7) {m.name}", m.name)
            for m in motors
        ],
        "armature": [
            Pole(complex(-m.electrical_pole), "armature", f"R/L {m.name}", m.name) for m in motors
        ],
    }


def sorted_poles(values: Sequence[complex]) -> list[complex]:
    """By modulus, then negative imaginary part first (stable order for conjugate pairs)."""
    return sorted((complex(v) for v in values), key=lambda z: (round(abs(z), 9), z.imag))


def closed_loop_targets(gains: Gains, motors: Sequence[MotorModel]) -> list[Pole]:
    """The nine poles the design intends for the whole linearized loop.

    Path eq. (12) (three), a velocity loop eq. (8) per motor, an acceleration loop eq. (7)
    per motor, an armature pole R/L per motor. Eqs. (9) and (11) are not among them: inside
    the path loop the steering-angle loop is the kp term of eq. (12).

    Args:
        gains: the gains.
        motors: the drive and steering motors.
    """
    ref = reference_poles(gains, motors)
    velocity = [Pole(complex(-gains.kv), "velocity", f"eq. (8) {m.name}", m.name) for m in motors]
    return [*ref["eq. (12)"], *velocity, *ref["eq. (7)"], *ref["armature"]]


def fmt_c(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.4g}j"
