"""The actuator layer's axle split: one net torque, drive on the front axle, brake by the brake balance.

Expectations are worked out here from the car's geometry (the default car's
static front load share is l_r / L = 1.59 / 2.65 = 0.6) and from the
cruise's resistances, not read from the code. The negative control rebuilds
the rule the layer had before (feed-forward and feedback summed per axle, a
rear drive demand moved to the front) and shows that it makes the front axle
drive against a braking rear one, which the check of the scenario tests
(`opposed_ticks`) catches.
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swerve.control.actuators import ActuatorLimits, actuate, axle_torques, split_branches, split_net_torque
from swerve.control.laws import Law, StaticGainLaw
from swerve.control.library import ManeuverLibrary
from swerve.control.reference import straight_reference
from swerve.control.tracking import simulate_tracking
from swerve.vehicle import free_rolling_state

FRONT_SHARE = 1.59 / 2.65  # l_r / L of VehicleParams(): 0.6
TOLERANCE_NM = 1e-6


def opposed_ticks(commands, tolerance_nm=TOLERANCE_NM):
    """Ticks (bool mask) where the front and rear torques of `commands` (N, 3) have opposite signs, both beyond
    `tolerance_nm`: one axle drives while the other brakes."""
    front, rear = commands[:, 1], commands[:, 2]
    return (np.sign(front) * np.sign(rear) < 0) & (np.minimum(np.abs(front), np.abs(rear)) > tolerance_nm)


def _applied(raw, params, limits=None, speed_mps=20.0):
    """What the actuator layer makes of `raw` on a car rolling freely at `speed_mps` (no wheel slip: no anti-lock)."""
    out = np.empty(3)
    command = np.array(raw, dtype=np.float64)
    actuate(
        command,
        free_rolling_state(speed_mps, params),
        float(raw[0]),
        1.0 / 120.0,
        (limits or ActuatorLimits()).as_array(),
        params.kernel_array,
        out,
    )
    return out


@pytest.mark.parametrize(
    "raw, expected",
    [
        ([0.0, 60.0, -30.0], [0.0, 30.0, 0.0]),  # front drive against rear brake: net 30 N m drives, on the front
        ([0.0, 60.0, -80.0], [0.0, -20.0 * FRONT_SHARE, -20.0 * (1 - FRONT_SHARE)]),  # net -20 N m brakes: 0.6 / 0.4
        ([0.0, -50.0, 100.0], [0.0, 50.0, 0.0]),  # a rear drive demand: the net goes to the driven front axle
        ([0.0, 97.5, 0.0], [0.0, 97.5, 0.0]),  # a cruise feed-forward passes unchanged
        ([0.0, -600.0, -400.0], [0.0, -600.0, -400.0]),  # a brake at the balance passes unchanged
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ],
)
def test_the_axle_torques_are_one_net_torque_split_by_one_rule(params, raw, expected):
    assert _applied(raw, params) == pytest.approx(expected, abs=1e-9)


def test_the_brake_balance_can_be_set_and_the_ranges_clip_after_the_split(params):
    limits = ActuatorLimits(brake_front_share=0.7)
    assert _applied([0.0, 60.0, -160.0], params, limits) == pytest.approx([0.0, -70.0, -30.0], abs=1e-9)
    # net -6000 N m: 0.6 of it (-3600) is inside the front range, 0.4 (-2400) beyond the rear's -2000
    assert _applied([0.0, -6000.0, 0.0], params) == pytest.approx([0.0, -3600.0, -2000.0], abs=1e-9)
    # a net drive beyond the front's 2000 N m is clipped there; the brake-only rear gets nothing
    assert _applied([0.0, 1500.0, 1500.0], params) == pytest.approx([0.0, 2000.0, 0.0], abs=1e-9)


def test_without_the_split_each_axle_gets_its_own_clipped_command(params):
    limits = ActuatorLimits(net_torque_split=False)
    assert _applied([0.0, 60.0, -30.0], params, limits) == pytest.approx([0.0, 60.0, -30.0], abs=1e-9)
    assert _applied([0.0, -50.0, 100.0], params, limits) == pytest.approx([0.0, -50.0, 0.0], abs=1e-9)


@pytest.mark.parametrize("share", [-0.1, 1.5, float("nan"), "0.6"])
def test_a_brake_balance_outside_zero_to_one_is_refused(share):
    with pytest.raises(ValueError, match="brake_front_share"):
        ActuatorLimits(brake_front_share=share)


@given(
    front=st.floats(-3000.0, 1500.0),
    rear=st.floats(-1500.0, 1500.0),
    share=st.one_of(st.none(), st.floats(0.0, 1.0)),
)
def test_no_command_makes_the_axles_work_against_each_other_and_the_net_torque_is_kept(front, rear, share):
    from swerve.vehicle import VehicleParams

    params = VehicleParams()
    applied = _applied([0.0, front, rear], params, ActuatorLimits(brake_front_share=share))
    assert applied[1] * applied[2] >= 0.0  # never opposite signs, not even by rounding
    net = front + rear
    if -2000.0 <= net <= 2000.0:  # inside every range whatever the share: the net torque reaches the car as asked
        assert applied[1] + applied[2] == pytest.approx(net, abs=1e-9)
    assert applied[2] <= 0.0  # the rear axle only brakes


def test_axle_torques_is_the_rule_the_compiled_layer_applies(params):
    nets = np.array([-700.0, -1.0, 0.0, 1.0, 300.0])
    front, rear = axle_torques(nets, params)
    for net, f, r in zip(nets, front, rear):
        assert _applied([0.0, net, 0.0], params)[1:] == pytest.approx([f, r], abs=1e-12)
    assert axle_torques(-100.0, params) == pytest.approx((-100.0 * FRONT_SHARE, -100.0 * (1 - FRONT_SHARE)))
    assert split_net_torque(50.0, 0.3) == (50.0, 0.0)


def test_the_split_of_a_gain_on_each_branch(params):
    gain = np.zeros((3, 8))
    gain[0, 6] = -0.02
    gain[1, 0], gain[2, 0] = -900.0, -600.0  # both torques on dv, net row -1500
    gain[1, 1], gain[2, 1] = 400.0, -400.0  # an opposed part: no net torque at all
    branches = split_branches(gain, params)
    assert branches["drive"][1] == pytest.approx([-1500.0, 0.0, 0, 0, 0, 0, 0, 0])
    assert np.all(branches["drive"][2] == 0.0)
    assert branches["brake"][1, 0] == pytest.approx(-1500.0 * FRONT_SHARE)
    assert branches["brake"][2, 0] == pytest.approx(-1500.0 * (1 - FRONT_SHARE))
    assert branches["brake"][1, 1] == branches["brake"][2, 1] == 0.0  # the opposed direction is gone
    for branch in branches.values():
        assert np.all(branch[0] == gain[0])
    assert set(split_branches(gain, params, ActuatorLimits.unlimited())) == {"as computed"}


class _PerAxleLaw(Law):
    """u0 + K dx from Python (no static gain): the same law as a StaticGainLaw, through the Python path."""

    def __init__(self, gain):
        self.gain = gain

    def command(self, time_s, state, reference_state, reference_input):
        return reference_input + self.gain @ (state - reference_state)


class _OldRuleLaw(_PerAxleLaw):
    """The rule before the net-torque split, rebuilt: feed-forward plus feedback per axle, a rear drive demand
    moved to the front axle (the rear only brakes); run with the split off, so the layer only clips."""

    def command(self, time_s, state, reference_state, reference_input):
        raw = super().command(time_s, state, reference_state, reference_input)
        if raw[2] > 0.0:
            raw[1], raw[2] = raw[1] + raw[2], 0.0
        return raw


@pytest.fixture(scope="module")
def cruise_case(params):
    """Lane keeping at 70 km/h with the library's gain, the car 0.5 m/s too fast: the feedback brakes gently
    while the feed-forward drives (what follows every coasting lane change)."""
    speed = 70.0 / 3.6
    reference = straight_reference(speed, params, duration_s=4.0, dt_s=1.0 / 960.0)
    gain, _ = ManeuverLibrary.load().cruise_gain(speed)
    error = np.zeros(8)
    error[0] = 0.5
    return reference, gain, error


def test_the_cruise_feed_forward_drives_the_front_axle_alone(params, cruise_case):
    reference, _, _ = cruise_case
    # r_e (1/2 rho CdA v^2 + f_r m g): 0.31 (0.5 1.2 0.66 19.44^2 + 0.012 1400 9.81) = 97.5 N m
    resist = 0.31 * (0.5 * 1.2 * 0.66 * (70 / 3.6) ** 2 + 0.012 * 1400 * 9.81)
    assert reference.inputs[0, 1] == pytest.approx(resist, rel=0.05)
    assert np.all(reference.inputs[:, 2] == 0.0)


def test_the_old_per_axle_sum_fights_and_the_net_split_does_not(params, cruise_case):
    reference, gain, error = cruise_case
    ticks = 8  # 120 Hz control on the 960 Hz reference
    old = simulate_tracking(
        reference, _OldRuleLaw(gain), error, params, ActuatorLimits(net_torque_split=False), 1 / 120
    )
    compiled = simulate_tracking(reference, StaticGainLaw(gain), error, params, control_dt=1 / 120)
    python = simulate_tracking(reference, _PerAxleLaw(gain), error, params, control_dt=1 / 120)
    tick_s = ticks * reference.spec.dt_s
    # negative control: the front axle drives against the braking rear one, for a good part of the run
    fighting = opposed_ticks(old.commands[::ticks])
    assert fighting.sum() * tick_s > 0.5
    assert np.min(old.commands[::ticks][fighting, 2]) < -20.0  # tens of N m, not rounding
    for run in (compiled, python):
        assert not opposed_ticks(run.commands).any()
        assert run.status == 0
    # the compiled loop and the Python path apply the very same rule (K dx summed in another order: rounding)
    assert np.allclose(compiled.commands, python.commands, rtol=0.0, atol=1e-9)
    # the net torque is what moves the body: it is the same, and so is the speed (the slips differ)
    net_old, net_new = old.commands[:, 1:].sum(axis=1), compiled.commands[:, 1:].sum(axis=1)
    assert np.max(np.abs(net_old - net_new)) < 1.0
    assert np.max(np.abs(old.states[:, 0] - compiled.states[:, 0])) < 1e-3
    assert abs(compiled.errors[-1, 0]) < abs(error[0])
