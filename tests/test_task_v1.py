"""The corrected contact task (``-v1`` ids): its costs read the physical port and are bounded
by construction, its failures are instabilities, not distances, and the ``-v0`` ids are the
same episodes they were."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import haptic_gym
from haptic_gym.controllers.policies import ConstantPolicy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import env_kwargs_for, episode_seeds, evaluate_policy
from haptic_gym.tasks.contact.task import (
    EPISODE_DTYPE,
    REWARD_TABLE,
    REWARD_TABLE_V0,
    RewardWeights,
    failure_energy,
    reward_terms_v1,
)

finite = st.floats(-1e12, 1e12, allow_nan=False)
positive = st.floats(1e-6, 1e6, allow_nan=False)


def _episode(force_unit: float, energy_unit: float, reduced_mass: float,
             last_pc_force: float):
    episode = np.zeros(1, dtype=EPISODE_DTYPE).view(np.recarray)
    episode.force_unit, episode.energy_unit = force_unit, energy_unit
    episode.reduced_mass, episode.last_pc_force = reduced_mass, last_pc_force
    return episode[0]


@settings(max_examples=300, deadline=None)
@given(force_unit=positive, energy_unit=positive, reduced_mass=st.floats(0, 10),
       last_pc_force=finite, ve_force=finite, pc_force=finite, applied=finite,
       generated_before=st.floats(0, 1e9), generated_after=st.floats(0, 1e9),
       max_force=positive, v_actuator=finite, v_gripper=finite)
def test_every_v1_term_is_within_its_full_scale(force_unit, energy_unit, reduced_mass,
                                                last_pc_force, ve_force, pc_force, applied,
                                                generated_before, generated_after, max_force,
                                                v_actuator, v_gripper):
    """Whatever the state and the forces, no term exceeds its full scale and none is negative,
    so a tick costs at most the weights' per-step bound."""
    episode = _episode(force_unit, energy_unit, reduced_mass, last_pc_force)
    terms = reward_terms_v1(episode, ve_force, pc_force, applied, generated_before,
                            generated_after, max_force, v_actuator, v_gripper)
    assert len(terms) == len(REWARD_TABLE)
    for term, value in zip(REWARD_TABLE, terms, strict=True):
        assert 0.0 <= value <= term.full_scale, (term.name, value)
    weights = RewardWeights()
    cost = sum(getattr(weights, t.name) * v for t, v in zip(REWARD_TABLE, terms, strict=True))
    assert cost <= weights.per_step_bound


def test_the_v0_terms_were_not_bounded():
    """The frozen table's terms are what they were: an impulse of 100 F costs 1e4 on v0."""
    from haptic_gym.tasks.contact.task import reward_terms

    episode = _episode(8.5, 7.2e-3, 0.0, 0.0)
    terms = reward_terms(episode, 0.0, 850.0, 850.0, 0.0, 0.0, 0.0, 0.0)
    names = [term.name for term in REWARD_TABLE_V0]
    assert terms[names.index("pc_magnitude")] == pytest.approx(1e4)


def _worst_step_and_return(env_id: str, pc: str, seed: int) -> tuple[float, float, int, bool]:
    env = HapticEnv(**env_kwargs_for(env_id, "test", pc=pc))
    env.reset(seed=seed)
    total, worst, steps = 0.0, 0.0, 0
    while True:
        _, reward, terminated, truncated, _ = env.step(env.action_space.low)
        total += reward
        steps += 1
        if not (terminated or truncated):
            worst = min(worst, reward)
        if terminated or truncated:
            return worst, total, env.scenario.num_steps, terminated


def test_the_zero_pc_bookkeeping_blow_up_no_longer_reaches_the_reward():
    """WallContact test episode 32 with the zero PC: on v0 the law's observer blows up and the
    episode returns -1.36e9 (99.97% of the scenario's summed return); on v1 every tick costs at
    most the bound and the episode is an ordinary one."""
    bound = RewardWeights().per_step_bound
    worst0, total0, _, _ = _worst_step_and_return("HapticGym/WallContact-v0", "zero", 32)
    assert total0 < -1e9 and worst0 < -1e8 * bound / 6
    worst1, total1, ticks, _ = _worst_step_and_return("HapticGym/WallContact-v1", "zero", 32)
    assert worst1 >= -bound
    assert total1 >= -bound * (ticks + 1)
    assert total1 > -1e3


def test_a_v1_return_never_pays_less_than_ending_at_once():
    """The floor ``-bound (ticks + 1)`` on every WallContact-v1 and Resetting-v1 test episode of
    the laws that broke it on v0, and the terminated ones paid more than any run to the end."""
    bound = RewardWeights().per_step_bound
    for env_id in ("HapticGym/WallContact-v1", "HapticGym/Resetting-v1"):
        seeds = list(range(40))
        for pc in ("none", "zero"):
            records = evaluate_policy(pc, env_kwargs_for(env_id, "test", pc=pc),
                                      lambda env: ConstantPolicy(-1.0), seeds, env_id)
            env = HapticEnv(**env_kwargs_for(env_id, "test"))
            for record in records:
                env.reset(seed=record["seed"])
                ticks = env.scenario.num_steps
                assert record["return"] >= -bound * (ticks + 1)
                if record["terminated_unstable"]:
                    ended_at = record["steps"]
                    # What the episode paid beyond its ticks' costs: the penalty, more than
                    # the remaining ticks could ever have cost.
                    assert record["return"] <= -bound * (ticks - ended_at + 1)


def test_a_soft_hand_overshooting_is_not_a_failure_on_v1():
    """ActiveDisplay test episode 43 (a 34 N/m, 1.98 kg hand, no PC) overshoots by 5 cm: v0's
    runaway rule ends it and pays 10032; on v1 it is not terminated, nor is any of the id's
    first 100 test episodes with no PC."""
    env_id0, env_id1 = "HapticGym/ActiveDisplay-v0", "HapticGym/ActiveDisplay-v1"
    v0 = evaluate_policy("none", env_kwargs_for(env_id0, "test"),
                         lambda env: ConstantPolicy(-1.0), [43], env_id0)[0]
    assert v0["terminated_unstable"] and v0["return"] < -1e4
    v1 = evaluate_policy("none", env_kwargs_for(env_id1, "test"),
                         lambda env: ConstantPolicy(-1.0), list(range(100)), env_id1)
    assert not any(r["terminated_unstable"] for r in v1)
    assert v1[43]["return"] > -10.0


def test_the_energy_failure_is_the_hand_and_the_ve_store():
    """The failure threshold is the springs' store at full force: F^2/(2 k_h) + F^2/(2 K)."""
    env = HapticEnv(scenario="wall-contact", task_version=1)
    env.reset(seed=0)
    scenario = env.scenario
    force, k_wall = scenario.device.max_force, 5000.0
    expected = force**2 / (2 * scenario.hand.stiffness) + force**2 / (2 * k_wall)
    assert failure_energy(scenario) == pytest.approx(expected)
    assert env.core.episodes[0].failure_energy == pytest.approx(expected)


def test_the_active_wall_failure_agrees_with_fig7():
    """The kinematic probe on the active wall (Fig. 7): with no PC the port's energy grows past
    the wall's store and the episode fails; with the zero PC it does not."""
    for pc, fails in (("none", True), ("zero", False)):
        _, _, _, terminated = _worst_step_and_return("HapticGym/ActiveWall-v1", pc, 0)
        assert terminated is fails


def test_port_work_is_the_held_force_times_the_true_displacement():
    """The physical port's work accumulates sat(f_1) (x_0(t_k+1) - x_0(t_k)) exactly, whatever
    the observer option."""
    for observer in ("commanded", "delivered"):
        env = HapticEnv(scenario="wall-contact", task_version=1, pc="zero", observer=observer)
        env.reset(seed=3)
        state = env.core.state
        expected = 0.0
        for _ in range(600):
            before = float(state.plant[0][0])
            env.step(env.action_space.low)
            expected += float(state.applied_force[0]) * (float(state.plant[0][0]) - before)
        assert state.port_work[0] == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_the_v1_ids_are_registered_beside_the_frozen_v0_ones():
    for name in ("WallContact", "ActiveWall", "Resetting", "ActiveDisplay", "Randomized"):
        assert haptic_gym.ENV_IDS[f"HapticGym/{name}-v1"]["task_version"] == 1
        assert "task_version" not in haptic_gym.ENV_IDS[f"HapticGym/{name}-v0"]
    with pytest.raises(ValueError, match="task_version"):
        HapticEnv(task_version=2)
    with pytest.raises(ValueError, match="task_version"):
        HapticEnv(task_version=True)


def test_the_v1_ids_draw_the_v0_ids_episodes():
    """A version changes the reward and the termination, not the episodes: the same seeds draw
    the same scenarios."""
    from haptic_gym.evaluation.episodes import episode_fingerprint

    for name in ("WallContact", "Randomized"):
        env0 = HapticEnv(**env_kwargs_for(f"HapticGym/{name}-v0", "test"))
        env1 = HapticEnv(**env_kwargs_for(f"HapticGym/{name}-v1", "test"))
        for seed in (0, 7, 50):
            assert episode_fingerprint(env0, seed) == episode_fingerprint(env1, seed)
    assert episode_seeds("HapticGym/ActiveWall-v1", range(5)) == [0]
    assert math.isfinite(failure_energy(env0.scenario))
