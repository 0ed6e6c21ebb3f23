"""The paper's design procedure (section III) as a tool: gains, check, step limit.

Three parts, each usable on its own:

1. **Gains from poles** (:func:`design_gains`). Pick the path pole k; eq. (12) with a triple
   pole at -k gives kp = 3k, k1 = 3k^2, k0 = k^3. Each inner loop is then made N times
   faster than the loop around it: the velocity loop of eq. (8), kv = N kp; the acceleration
   loop of eq. (7), whose pole for a motor with acceleration per volt b (load reflected) and
   self-damping a (back-EMF and viscous friction) is b ka + a, is put at N kv for the slower
   of the two motors (MotorControl has one ka for both).
2. **Check** (:func:`check_design`). The whole closed loop (plant, motor control, path
   control, in continuous time as in :mod:`wmr_cosim.robot.monolithic`) is linearized numerically
   about straight-line motion at the commanded speed, and its eigenvalues are put beside the
   poles the design intends; separations below N and poles that moved more than a stated
   fraction are reported.
3. **Step limit** (:func:`sampled_loop`, :func:`step_limit`). The sampled-data loop the
   master actually runs (zero-order hold between the instances, their step multiples, and
   the master's Gauss-Seidel or Jacobi call order) is a linear map per period; the largest
   base step for which its spectral radius stays below 1 is the predicted stability limit.

The linearizations call the component model functions (``wmr_components.*.model``); no
equation is written twice. The reduced state of the linearization drops x and the wheel
angles (cyclic): (y, theta, alpha, v, alpha_dot, i_drive, i_steer, I_drive, I_steer), where
I is the integral of eq. (7). The problem is invariant under moving and turning the line, so
the linearization always uses the X axis as the line.

``wmr-cosim design`` (:func:`add_subcommand`) prints all three and draws the plots;
``docs/design.md`` walks through it for the paper's vehicle."""

from __future__ import annotations

from wmr_cosim.robot.design.gains import (
    DEFAULT_SEPARATION,
    DEFAULT_TOLERANCE,
    GS_ORDER,
    STATE_NAMES,
    DesignError,
    Gains,
    MotorModel,
    Pole,
    closed_loop_targets,
    design_gains,
    motor_models,
    reference_poles,
)
from wmr_cosim.robot.design.linear import (
    DRIVE_STATES,
    DesignCheck,
    OperatingPoint,
    check_design,
    closed_loop_matrix,
    closed_loop_rhs,
    drive_share,
    equilibrium,
)
from wmr_cosim.robot.design.loop import LoopSetup, loop_setup, plant_parameters
from wmr_cosim.robot.design.report import (
    DesignReport,
    StepLimit,
    format_report,
    plot_design,
    run_design,
    step_limits,
    without_coulomb,
)
from wmr_cosim.robot.design.sampled import (
    Linearization,
    SampledLoop,
    linearize_components,
    sampled_loop,
    spectral_radius,
    step_limit,
)
from wmr_cosim.robot.design.write import write_scenario

__all__ = [
    "DEFAULT_SEPARATION",
    "DEFAULT_TOLERANCE",
    "DRIVE_STATES",
    "GS_ORDER",
    "STATE_NAMES",
    "DesignCheck",
    "DesignError",
    "DesignReport",
    "Gains",
    "Linearization",
    "LoopSetup",
    "MotorModel",
    "OperatingPoint",
    "Pole",
    "SampledLoop",
    "StepLimit",
    "check_design",
    "closed_loop_matrix",
    "closed_loop_rhs",
    "closed_loop_targets",
    "design_gains",
    "drive_share",
    "equilibrium",
    "format_report",
    "linearize_components",
    "loop_setup",
    "motor_models",
    "plant_parameters",
    "plot_design",
    "reference_poles",
    "run_design",
    "sampled_loop",
    "spectral_radius",
    "step_limit",
    "step_limits",
    "without_coulomb",
    "write_scenario",
]
