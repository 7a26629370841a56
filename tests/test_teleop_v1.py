"""The teleoperation task's bounded-cost ids (``-v1``), protocol v5 under the contact task's
aggregate, and the actuators' actual work beside the sampled network energy."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import haptic_gym
from haptic_gym.score.teleop import TELEOP_PROTOCOLS
from haptic_gym.sim.teleop import RECORD_FIELDS
from haptic_gym.tasks.teleop.options import TeleopOptions
from haptic_gym.tasks.teleop.task import (
    TELEOP_REWARD_TABLE,
    TELEOP_REWARD_TABLE_V1,
    actuator_active_energy,
    finish_step,
    reward_rows,
)


def _finish(records: np.ndarray, bounded: bool, num_steps: int = 1000):
    n = records.shape[0]
    weights = TeleopOptions().weights
    terms, rewards = np.empty((n, len(TELEOP_REWARD_TABLE))), np.empty(n)
    terminated, truncated = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    finish_step(records, np.zeros(n), np.full(n, num_steps), np.zeros(n, dtype=np.int64),
                np.zeros(n), np.ones(n), np.full(n, 1e-3), reward_rows(weights),
                weights.termination * weights.per_step_bound, 0.1, 5.0,
                np.zeros((n, len(RECORD_FIELDS))), terms, rewards, terminated, truncated,
                np.zeros(n, dtype=np.int64), bounded)
    return terms, rewards, terminated, weights.per_step_bound


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, (2, 5, len(RECORD_FIELDS)),
              elements=st.floats(-1e6, 1e6, allow_nan=False)))
def test_a_v1_sample_costs_at_most_the_bound_whatever_the_records(records) -> None:
    terms, rewards, terminated, bound = _finish(records, bounded=True)
    assert np.all(terms >= 0.0) and np.all(terms <= records.shape[1])
    for e in range(records.shape[0]):
        if not terminated[e]:
            assert rewards[e] >= -bound * records.shape[1]
        else:  # the penalty: the bound for each sample cut short and one more
            assert rewards[e] >= -bound * (1000 + 1)


def test_v0_terms_stay_unbounded_and_v1_saturates_them() -> None:
    records = np.zeros((1, 1, len(RECORD_FIELDS)))
    records[0, 0, RECORD_FIELDS.index("master_correction")] = 50.0  # 50 N against F = 1 N
    v0, _, _, _ = _finish(records, bounded=False)
    v1, _, _, _ = _finish(records, bounded=True)
    assert v0[0, 1] == pytest.approx(50.0) and v1[0, 1] == 1.0
    assert [t.name for t in TELEOP_REWARD_TABLE_V1] == [t.name for t in TELEOP_REWARD_TABLE]


def test_the_v1_ids_are_the_v0_episodes_with_bounded_costs() -> None:
    for name in ("WallContact", "Randomized"):
        assert haptic_gym.TELEOP_ENV_IDS[f"HapticGym/Teleop-{name}-v1"]["task_version"] == 1
    returns = {}
    for version in (0, 1):
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
            env = gym.make(f"HapticGym/Teleop-WallContact-v{version}")
        env.reset(seed=0)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.low)
            total += reward
            done = terminated or truncated
        returns[version] = total
        env.close()
    assert returns[1] >= returns[0]  # saturating a term can only lower the cost
    with pytest.raises(ValueError, match="task_version"):
        TeleopOptions(task_version=3)


def test_v5_aggregates_the_randomised_id_and_reports_the_fixed_contact_beside() -> None:
    v5 = TELEOP_PROTOCOLS["v5"]
    assert v5.env_ids == ("HapticGym/Teleop-WallContact-v1", "HapticGym/Teleop-Randomized-v1")
    assert v5.aggregate_ids == ("HapticGym/Teleop-Randomized-v1",)
    assert v5.as_dict()["statistic"] == "iqm"
    assert "statistic" not in TELEOP_PROTOCOLS["v3"].as_dict()  # v3's record as it was


def test_the_actuators_work_in_closed_form() -> None:
    """A master pushed by a constant 2 N, each force held over the period after the one it
    was computed in, moving 1 mm a sample: the actuators put out 2 N x 1 mm a period after the
    first; a force against the motion puts out nothing."""
    n = 6
    f = {name: np.zeros(n) for name in RECORD_FIELDS}
    f["master_position"] = 1e-3 * np.arange(n)
    f["master_force"] = np.full(n, 2.0)
    # Work over [t_k, t_k+1) for k = 1 .. n-2 with f(k-1) = 2 N: (n - 2) periods.
    assert actuator_active_energy(f) == pytest.approx(2.0 * 1e-3 * (n - 2))
    f["master_force"] = np.full(n, -2.0)
    assert actuator_active_energy(f) == 0.0


def test_tdpn_keeps_the_network_passive_while_the_actuators_put_out_energy() -> None:
    """On the fixed contact, TDPN holds the sampled network energy's deficit at zero, by
    construction of its output PC; the actuators' actual work, which it does not watch, still
    goes net positive: the two meanings of "passive" differ."""
    from haptic_gym.controllers.policies import ConstantPolicy
    from haptic_gym.score.teleop import play_teleop

    episode = play_teleop(lambda n, i: ConstantPolicy(-1.0, width=2),
                          "HapticGym/Teleop-WallContact-v1", [0], "test",
                          {"stabiliser": "tdpn"})[0]
    assert episode["active_energy"] == 0.0
    assert episode["actuator_active_energy"] > 1e-3
