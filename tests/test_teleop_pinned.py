"""The teleoperation task and its score pinned: each observation feature looked up by its
name, the active-energy term against the logged network deficit, the oscillation metric's
window on synthetic records, the action bounds at both ports, v3's statistics on worked
numbers, and every shipped v3 card of a stabiliser or an agent replayed (an episode per id)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.envs.teleop import TeleopEnv, TeleopVectorEnv
from haptic_gym.evaluation.statistics import bootstrap_interval
from haptic_gym.score.teleop import (
    TELEOP_PROTOCOLS,
    _iqm,
    episodes_fingerprint,
    play_teleop,
    teleop_contestant,
)
from haptic_gym.sim.teleop import RECORD_FIELDS
from haptic_gym.tasks.contact.task import OBS_BOUND, signed_log
from haptic_gym.tasks.teleop.task import (
    METRICS,
    POSITION_UNIT,
    TELEOP_FEATURES,
    VELOCITY_UNIT,
    energy_unit,
    episode_metrics,
    force_unit,
)

ROOT = Path(__file__).resolve().parents[1]
FIELD = {name: i for i, name in enumerate(RECORD_FIELDS)}


def _run(env: TeleopEnv, actions, seed: int = 0):
    env.log_ticks()
    obs, _ = env.reset(seed=seed)
    steps = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=float))
        steps.append((obs, reward, info))
        if terminated or truncated:
            break
    return steps


def test_each_observation_feature_is_the_last_sample_s_value_over_its_unit() -> None:
    env = TeleopEnv(scenario="randomized", split="validation", stabiliser="tdpa")
    env.log_ticks()
    env.reset(seed=3)
    for k in range(300):  # to a step that ends in contact, both sites' forces distinct
        action = [0.1, -0.6] if k % 2 else [-0.2, 0.3]
        obs, *_ = env.step(np.array(action))
        records = env.logged_records()
        r = {name: records[-1, i] for name, i in FIELD.items()}
        if r["in_contact"] == 1.0 and r["slave_force"] != r["master_force"] and k > 20:
            break
    assert r["in_contact"] == 1.0
    scenario, start = env.scenario, env.scenario.start_position
    force = force_unit(scenario)
    # Each feature from its name in TELEOP_FEATURES, written out.
    expected = {
        f"master position from start / {POSITION_UNIT:g} m":
            (r["master_position"] - start) / POSITION_UNIT,
        f"master velocity / {VELOCITY_UNIT:g} m/s": r["master_velocity"] / VELOCITY_UNIT,
        "master force / F": r["master_force"] / force,
        "slog(master observer W_m)": signed_log(r["master_observer"]),
        f"slave position from start / {POSITION_UNIT:g} m":
            (r["slave_position"] - start) / POSITION_UNIT,
        f"slave velocity / {VELOCITY_UNIT:g} m/s": r["slave_velocity"] / VELOCITY_UNIT,
        "slave force / F": r["slave_force"] / force,
        "contact force / F": r["contact_force"] / force,
        "slog(slave observer W_s)": signed_log(r["slave_observer"]),
        "slog(network energy E_net)": signed_log(r["network_energy"]),
        "in contact (0 / 1)": r["in_contact"],
        "episode phase k / N": len(records) / scenario.num_steps,
        "last action a_m": action[0],
        "last action a_s": action[1],
    }
    assert set(expected) == set(TELEOP_FEATURES)
    # And the step's info, from the same sample.
    info = env.step(np.array(action))[4]
    last = env.logged_records()[-1]
    assert info["drift"] == last[FIELD["master_position"]] - last[FIELD["slave_position"]]
    assert info["slave_force"] == last[FIELD["slave_force"]]
    assert info["network_energy"] == last[FIELD["network_energy"]]
    for i, name in enumerate(TELEOP_FEATURES):
        value = np.float32(np.clip(expected[name], -OBS_BOUND, OBS_BOUND))
        assert obs[i] == pytest.approx(value, rel=1e-6, abs=1e-7), name


def test_the_active_energy_term_sums_the_rises_of_the_network_deficit() -> None:
    """``sum_k max(0, d(k) - d(k-1)) / E_unit``, ``d = max(0, -E_net)`` from the logged
    records: what the episode's ``active_energy`` terms add up to (position-force, no
    stabiliser, a 40-sample delay: the network generates energy, and takes some back)."""
    env = TeleopEnv(scenario="randomized", split="validation")
    steps = _run(env, [[-1.0, -1.0]] * 400, seed=1)
    energy = env.logged_records()[:, FIELD["network_energy"]]
    assert energy.min() < 0.0 < energy.max()  # both signs met
    deficit = np.maximum(-energy, 0.0)
    rises = np.maximum(np.diff(deficit, prepend=0.0), 0.0)
    terms = sum(info["active_energy"] for _, _, info in steps)
    assert rises.sum() > 0.0
    assert terms == pytest.approx(rises.sum() / energy_unit(env.scenario), rel=1e-9)
    assert sum(info["cost"] for _, _, info in steps) == terms


def test_the_oscillation_metric_reads_the_last_half_second_of_the_hold_exactly() -> None:
    """``contact_oscillation`` is the peak-to-peak contact force over ``[t_hold_end - 0.5 s,
    t_hold_end)``: a ring that stops one sample before the hold ends is in it; a spike one
    sample after it, or one sample before its start, is not."""
    env = TeleopEnv()
    env.reset(seed=0)
    scenario, dt = env.scenario, env.scenario.servo_dt
    hold_end = scenario.times[3]
    first, stop = round((hold_end - 0.5) / dt), round(hold_end / dt)
    records = np.zeros((scenario.num_steps, len(RECORD_FIELDS)))
    records[:, FIELD["contact_force"]] = 2.0
    records[first - 1, FIELD["contact_force"]] = 50.0  # before the window
    records[stop, FIELD["contact_force"]] = -50.0  # the first sample after it
    assert episode_metrics(records, scenario)["contact_oscillation"] == 0.0
    records[stop - 5 : stop - 1, FIELD["contact_force"]] = [2.5, 1.5, 2.3, 1.9]  # ringing
    records[stop - 1, FIELD["contact_force"]] = 3.0  # to the window's last sample
    assert episode_metrics(records, scenario)["contact_oscillation"] == pytest.approx(1.5)
    records[first, FIELD["contact_force"]] = 0.5  # and from its first
    assert episode_metrics(records, scenario)["contact_oscillation"] == pytest.approx(2.5)


@pytest.mark.parametrize(("given", "clipped"), [
    ([-3.0, -1.0], [-1.0, -1.0]), ([-1.0, 7.0], [-1.0, 1.0]), ([4.0, -2.5], [1.0, -1.0])])
def test_actions_beyond_the_box_are_clipped_at_both_ports(given, clipped) -> None:
    """An action of -3 would ask a negative, energy-generating damping: it is the box's
    edge instead, at either port, on the single and the vector env."""
    for make in (lambda: TeleopEnv(scenario="randomized"),
                 lambda: TeleopVectorEnv(num_envs=1, scenario="randomized")):
        outcomes = []
        for action in (given, clipped):
            env = make()
            obs, _ = env.reset(seed=4)
            rewards = []
            for _ in range(60):
                shaped = np.array([action]) if isinstance(env, TeleopVectorEnv) else \
                    np.array(action)
                obs, reward, *_, info = env.step(shaped)
                rewards.append(float(np.ravel(reward)[0]))
            damping = (np.ravel(info["master_damping"])[0], np.ravel(info["slave_damping"])[0])
            outcomes.append((rewards, np.ravel(obs).tolist(), damping))
        assert outcomes[0] == outcomes[1]
        assert min(outcomes[0][2]) >= 0.0


def test_v3_s_interval_is_the_95_percent_bootstrap_interval_of_its_statistic() -> None:
    # The mean's percentile-bootstrap interval of a large normal sample is the normal
    # approximation's, mean +- 1.96 s / sqrt(n), to about a tenth of its half-width; a 90%
    # interval (5/95) would be a sixth narrower.
    values = np.random.default_rng(0).normal(3.0, 2.0, 400)
    point, low, high = bootstrap_interval(values, np.mean, 4000)
    half = 1.96 * values.std(ddof=1) / np.sqrt(values.size)
    assert point == values.mean()
    assert low == pytest.approx(point - half, abs=0.1 * half)
    assert high == pytest.approx(point + half, abs=0.1 * half)
    assert (high - low) / (2 * half) > 0.92


def test_v3_s_iqm_is_the_mean_of_the_middle_half_on_a_worked_sample() -> None:
    # Eight values: the middle half is the four from the 3rd to the 6th smallest.
    sample = np.array([100.0, -50.0, 1.0, 2.0, 3.0, 4.0, 7.0, -9.0])
    assert _iqm(sample) == pytest.approx((1.0 + 2.0 + 3.0 + 4.0) / 4)
    assert _iqm(sample) != pytest.approx(sample.mean())


def _shipped_cards() -> list[dict]:
    return [json.loads(p.read_text()) for p in
            sorted((ROOT / "baselines/results/cards/teleop").glob("*/card.json"))]


def test_the_shipped_v3_cards_are_for_v3_s_episodes() -> None:
    protocol = TELEOP_PROTOCOLS["v3"]
    fingerprint = episodes_fingerprint(protocol)
    cards = _shipped_cards()
    assert len(cards) >= 10
    assert {c["episodes_fingerprint"] for c in cards} == {fingerprint}


@pytest.mark.parametrize("name", [
    "stabiliser-none", "stabiliser-wave", "stabiliser-tdpa", "stabiliser-tdpn",
    "stabiliser-none-position-position", "stabiliser-tdpa-position-position",
    "stabiliser-tdpn-position-position",
    "ppo-seed0", "ppo-seed1", "ppo-seed2"])
def test_a_shipped_v3_card_s_episodes_replay(name) -> None:
    """The card's first episode of each id, played again, gives its return and every metric
    (to the card's 12 digits): a change to the two-port model, the task or the agent's
    export that moves a shipped number fails here."""
    card = json.loads((ROOT / "baselines/results/cards/teleop" / name / "card.json")
                      .read_text())
    protocol = TELEOP_PROTOCOLS["v3"]
    controller = card["controller"]
    contestant = teleop_contestant(controller["source"], controller["env_kwargs"],
                                   controller["name"], protocol)
    for env_id in protocol.env_ids:
        shipped = next(e for e in card["episodes"] if e["env_id"] == env_id)
        replayed = play_teleop(contestant.make_policy, env_id, [shipped["seed"]],
                               protocol.split, contestant.env_kwargs)[0]
        assert replayed["steps"] == shipped["steps"]
        assert replayed["unstable"] == shipped["unstable"]
        for key in ("return", *METRICS):
            assert replayed[key] == pytest.approx(shipped[key], rel=1e-9, abs=1e-12), \
                (env_id, key)
