"""The FMI plumbing shared by the component slaves (components/fmi_support.py), without FMUs.

pythonfmu calls ``get_real``/``set_real`` with a fresh list of value references every time;
the slaves memoize what each list means. These tests check the memoized paths against the
variables themselves and against pythonfmu's generic behaviour.
"""

from __future__ import annotations

import pytest

from wmr_components import fmi_support
from wmr_components.motor_control.slave import MotorControl
from wmr_components.tricycle_plant.slave import TricyclePlant


def _vr(slave, name: str) -> int:
    return next(vr for vr, v in slave.vars.items() if v.name == name)


@pytest.fixture()
def plant() -> TricyclePlant:
    slave = TricyclePlant(instance_name="plant")
    slave.exit_initialization_mode()
    return slave


def test_get_real_of_outputs_is_the_current_output_each_call(plant):
    vrs = [_vr(plant, n) for n in ("x", "v", "omega_drive")]
    before = plant.get_real(list(vrs))
    plant.set_real([_vr(plant, "u_drive")], [12.0])
    plant.do_step(0.0, 0.01)
    after = plant.get_real(list(vrs))
    assert after == [plant._output(n) for n in ("x", "v", "omega_drive")]
    assert after[1] > before[1]  # 12 V accelerates the robot from rest


def test_set_real_then_get_real_sees_direct_feedthrough_without_a_step():
    motor = MotorControl(instance_name="motor")
    motor.exit_initialization_mode()
    motor.do_step(0.0, 1e-3)
    u = _vr(motor, "u_drive")
    first = motor.get_real([u])[0]
    motor.set_real([_vr(motor, "omega_drive")], [5.0])  # u_drive depends on it directly
    assert motor.get_real([u])[0] != first
    assert motor.get_real([u])[0] == motor._output("u_drive")


def test_mixed_lists_of_inputs_parameters_and_outputs(plant):
    plant.set_real([_vr(plant, "u_drive"), _vr(plant, "u_steer")], [3.0, -2.0])
    names = ("u_steer", "x", "mass_platform", "u_drive")
    assert plant.get_real([_vr(plant, n) for n in names]) == [
        -2.0,
        plant._output("x"),
        plant.mass_platform,
        3.0,
    ]


def test_setting_an_output_or_an_unknown_reference_is_refused_like_pythonfmu(plant):
    with pytest.raises(Exception):  # noqa: B017 - pythonfmu's own error type and message
        plant.set_real([_vr(plant, "x")], [1.0])
    with pytest.raises(KeyError):
        plant.get_real([10_000])
    with pytest.raises(KeyError):
        plant.set_real([10_000], [1.0])
    # a refused list does not spoil the memo: the valid list still works
    plant.set_real([_vr(plant, "u_drive")], [1.5])
    assert plant.u_drive == 1.5


def test_memo_of_value_reference_lists_is_bounded(plant):
    inputs = [_vr(plant, n) for n in ("u_drive", "u_steer", "load_force")]
    outputs = sorted(plant._real_outputs)
    for k in range(3 * fmi_support._MAX_PLANS):
        vrs = [outputs[k % len(outputs)], inputs[k % 3]] + [outputs[j] for j in range(k % 7)]
        plant.get_real(vrs)
    assert len(plant._get_plans) <= fmi_support._MAX_PLANS
    # lists seen after the memo is full are still answered correctly
    vrs = outputs[::-1]
    assert plant.get_real(vrs) == [plant._output(plant._real_names[vr]) for vr in vrs]


def test_generated_setter_only_takes_plain_attribute_names():
    class Holder:
        pass

    holder = Holder()
    fmi_support._setter(("speed", "angle"))(holder, [1.5, -0.5])
    assert (holder.speed, holder.angle) == (1.5, -0.5)
    for bad in (("a-b",), ("x; import os",), ("__class__",)):
        with pytest.raises(ValueError, match="not attribute names"):
            fmi_support._setter(bad)
