"""A task is a plug-in: a third, tiny task declared here through a task spec alone (a mass on
a spring pushed against a penalty wall, one damping action, its own reward table), registered,
passed through both Gymnasium checkers and SB3's, and scored through the score command's own
code path. Nothing in ``haptic_gym`` names it."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import vector as vector_wrappers

from haptic_gym import checks
from haptic_gym.envs.base import TaskEnv, TaskVectorEnv
from haptic_gym.evaluation.statistics import iqm
from haptic_gym.score import cli
from haptic_gym.score.scoring import Scoring
from haptic_gym.tasks import register_task, task_of, task_specs, unregister_task
from haptic_gym.tasks.options import option, options_table
from haptic_gym.tasks.reward import RewardTerm, reward_weights_class
from haptic_gym.tasks.spec import StepOutputs, TaskSpec

ENV_ID = "PluginTest/SpringWall-v0"

#: The tiny task's reward: the wall's penetration and the damping used, each at most 1.
SPRING_TABLE = (
    RewardTerm("penetration", 1.0, 1.0, "min(1, max(0, -x) / 1 mm)", "how deep in the wall"),
    RewardTerm("damping_effort", 0.1, 1.0, "alpha / alpha_max", "the damping asked for"),
)
SpringWeights = reward_weights_class("SpringWeights", SPRING_TABLE, "SPRING_TABLE", __name__)
SPRING_INFO_KEYS = (*(t.name for t in SPRING_TABLE), "position")


@dataclass(frozen=True)
class SpringOptions:
    """The tiny task's options, declared once."""

    stiffness: float = option(200.0, unit="N/m", doc="the spring pulling the mass to -2 cm")
    wall_stiffness: float = option(5000.0, unit="N/m", doc="the penalty wall at x = 0")
    alpha_max: float = option(20.0, unit="N s/m", doc="the damping at action +1")
    weights: Any = option(default_factory=SpringWeights, doc="the reward's weights")
    action_repeat: int = option(1, unit="ticks", doc="ticks an action is held for")

    def __post_init__(self) -> None:
        checks.positive("stiffness", self.stiffness, "N/m")
        checks.positive("wall_stiffness", self.wall_stiffness, "N/m")
        checks.positive("alpha_max", self.alpha_max, "N s/m")
        checks.whole("action_repeat", self.action_repeat, 1)
        if isinstance(self.weights, dict):
            object.__setattr__(self, "weights", SpringWeights(**self.weights))

    feature_names = ("position / 1 cm", "velocity / 1 m/s")
    observation_space = spaces.Box(-50.0, 50.0, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    clips_actions = True


class SpringCore:
    """``num_envs`` masses (0.1 kg) from rest at 1 cm, a spring pulling each toward -2 cm
    through a penalty wall at 0; semi-implicit Euler at 1 kHz, 300 ticks an episode."""

    servo_dt, mass, horizon = 1e-3, 0.1, 300

    def __init__(self, num_envs: int, options: SpringOptions) -> None:
        self.num_envs, self.options = num_envs, options
        self.position, self.velocity = np.zeros(num_envs), np.zeros(num_envs)
        self.start_velocity = np.zeros(num_envs)
        self.ticks = np.zeros(num_envs, dtype=np.int64)
        self.scenarios: list = [None] * num_envs
        self.tick_log = None
        self.weights = np.array([getattr(options.weights, t.name) for t in SPRING_TABLE])
        self._last: StepOutputs | None = None

    def reset_envs(self, index: np.ndarray, rngs: list[np.random.Generator]) -> None:
        for row, rng in zip(index, rngs, strict=True):
            self.position[row] = 0.01
            self.velocity[row] = self.start_velocity[row] = rng.uniform(-0.5, 0.0)
            self.ticks[row] = 0
            self.scenarios[row] = float(self.start_velocity[row])

    def observed(self, row: int | None = None) -> np.ndarray:
        obs = np.stack([self.position / 0.01, self.velocity], axis=-1).astype(np.float32)
        obs = np.clip(obs, -50.0, 50.0)
        return obs if row is None else obs[row]

    def step(self, actions: np.ndarray) -> StepOutputs:
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs), -1.0, 1.0)
        alpha = self.options.alpha_max * (a + 1.0) / 2.0
        terms = np.zeros((len(SPRING_TABLE), self.num_envs))
        for _ in range(self.options.action_repeat):
            force = (-self.options.stiffness * (self.position + 0.02) - alpha * self.velocity
                     + self.options.wall_stiffness * np.maximum(0.0, -self.position))
            self.velocity += force / self.mass * self.servo_dt
            self.position += self.velocity * self.servo_dt
            self.ticks += 1
            terms[0] += np.minimum(1.0, np.maximum(0.0, -self.position) / 1e-3)
            terms[1] += alpha / self.options.alpha_max
        rewards = -(self.weights @ terms)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = self.ticks >= self.horizon
        info = {name: terms[i].copy() for i, name in enumerate(SPRING_INFO_KEYS[:2])}
        info["position"] = self.position.copy()
        self._last = StepOutputs(rewards, terminated, truncated, info)
        return StepOutputs(rewards.copy(), terminated.copy(), truncated.copy(),
                           {k: v.copy() for k, v in info.items()})

    def advance(self, actions: np.ndarray) -> None:
        self.step(actions)

    def row_outputs(self, row: int) -> StepOutputs:
        rewards, terminated, truncated, info = self._last
        return StepOutputs(float(rewards[row]), bool(terminated[row]), bool(truncated[row]),
                           {k: float(v[row]) for k, v in info.items()})


SPEC = TaskSpec(
    name="spring-wall", summary="a mass on a spring against a penalty wall (a test's task)",
    env_ids={ENV_ID: {}}, options=SpringOptions, core=f"{__name__}:SpringCore",
    env=f"{__name__}:SpringEnv", vector_env=f"{__name__}:SpringVectorEnv",
    reward_table=SPRING_TABLE, info_keys=SPRING_INFO_KEYS, scoring=f"{__name__}:SCORING")


class SpringEnv(TaskEnv):
    task = SPEC


class SpringVectorEnv(TaskVectorEnv):
    task = SPEC


def _play(policy: str, protocol: dict, seeds: list[int]) -> np.ndarray:
    """Every seed's return, one vector env row each; ``random`` or ``constant:A``."""
    envs = SpringVectorEnv(len(seeds), autoreset_mode="Disabled")
    envs.reset(seed=seeds)
    rng = np.random.default_rng(protocol["random_seed"])
    returns, done = np.zeros(len(seeds)), np.zeros(len(seeds), dtype=bool)
    while not done.all():
        if policy == "random":
            actions = rng.uniform(-1.0, 1.0, (len(seeds), 1))
        else:
            actions = np.full((len(seeds), 1), float(policy.split(":", 1)[1]))
        _, rewards, terminated, truncated, _ = envs.step(actions)
        returns += np.where(done, 0.0, rewards)
        done |= terminated | truncated
    return returns


def _score(policy: str, env_kwargs: dict, name: str | None, protocol: dict, workers: int = 1,
           show_progress: bool = False) -> dict:
    returns = _play(policy, protocol, list(range(protocol["episodes"])))
    return {"format": "spring-wall-card/1", "protocol": protocol["name"],
            "controller": name or policy, "returns": returns.tolist(),
            "iqm_return": float(iqm(returns)[0])}


def _write(card: dict, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "card.json").write_text(json.dumps(card))


def _leaderboard(paths) -> str:
    cards = [json.loads((Path(p) / "card.json").read_text()) for p in paths]
    ranked = sorted(cards, key=lambda c: -c["iqm_return"])
    return "\n".join(f"{i} {c['controller']} {c['iqm_return']:.6g}"
                     for i, c in enumerate(ranked, 1))


SCORING = Scoring(protocols={"spring-v1": {"name": "spring-v1", "episodes": 8,
                                           "random_seed": 0}},
                  card_format="spring-wall-card/1", score=_score, write_card=_write,
                  markdown=lambda card: f"{card['controller']}: IQM {card['iqm_return']:.6g}",
                  leaderboard=_leaderboard)



@pytest.fixture
def registered():
    register_task(SPEC)
    yield SPEC
    unregister_task(SPEC.name)


def test_the_spec_registers_its_ids_and_the_registry_finds_them(registered) -> None:
    assert task_of(ENV_ID) is SPEC
    assert SPEC in task_specs()
    assert gym.spec(ENV_ID).entry_point == SPEC.env
    with pytest.raises(ValueError, match="registered already"):
        register_task(TaskSpec(**{**SPEC.__dict__}))
    assert "| `wall_stiffness` | `5000.0` | N/m |" in options_table(SpringOptions)
    # A task without splits selects its checkpoints on its training options.
    assert SPEC.validation_options(ENV_ID, {"stiffness": 300.0}) == {"stiffness": 300.0}


def test_the_task_leaves_nothing_behind_when_unregistered() -> None:
    register_task(SPEC)
    unregister_task(SPEC.name)
    assert ENV_ID not in gym.registry
    with pytest.raises(ValueError, match="unknown env id"):
        task_of(ENV_ID)


def test_both_checkers_pass_on_the_plugged_task(registered) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    gym_check_env(gym.make(ENV_ID).unwrapped)
    sb3_check_env(gym.make(ENV_ID).unwrapped, warn=True)
    env = gym.make(ENV_ID, wall_stiffness=8000.0)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="wall_stifness"):
        gym.make(ENV_ID, wall_stifness=1.0)
    with pytest.raises(ValueError, match="wall_stiffness"):
        gym.make(ENV_ID, wall_stiffness=-1.0)


def test_the_vector_env_is_the_single_env_row_for_row_and_takes_gymnasiums_wrappers(
        registered) -> None:
    envs = vector_wrappers.NormalizeObservation(vector_wrappers.RecordEpisodeStatistics(
        gym.make_vec(ENV_ID, 3, vectorization_mode="vector_entry_point")))
    obs, _ = envs.reset(seed=4)
    for _ in range(5):
        obs, *_ = envs.step(envs.action_space.sample())
    assert np.isfinite(obs).all()
    vec = gym.make_vec(ENV_ID, 3, vectorization_mode="vector_entry_point")
    singles = [gym.make(ENV_ID) for _ in range(3)]
    v_obs, _ = vec.reset(seed=4)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(env.reset(seed=4 + i)[0], v_obs[i])
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 3, 1)).astype(np.float32)
    for a in actions:
        v_obs, v_rew, *_ = vec.step(a)
        for i, env in enumerate(singles):
            obs, reward, *_ = env.step(a[i])
            np.testing.assert_array_equal(obs, v_obs[i])
            assert reward == v_rew[i]


def test_the_score_command_scores_the_plugged_task(registered, tmp_path, capsys) -> None:
    for policy, folder in (("constant:1", "damped"), ("constant:-1", "undamped")):
        assert cli.main([policy, "--protocol", "spring-v1", "--out",
                         str(tmp_path / folder)]) == 0
    cards = {name: json.loads((tmp_path / name / "card.json").read_text())
             for name in ("damped", "undamped")}
    # The undamped mass bounces into the wall; the fully damped one barely reaches it.
    undamped, damped = (np.array(cards[n]["returns"]) for n in ("undamped", "damped"))
    assert len(undamped) == 8 and np.all(np.isfinite(undamped))
    assert cards["undamped"]["iqm_return"] != cards["damped"]["iqm_return"]
    assert cards["damped"]["iqm_return"] == pytest.approx(float(iqm(damped)[0]))
    bound = -SpringWeights().per_step_bound * SpringCore.horizon
    assert np.all(undamped >= bound) and np.all(damped >= bound)
    capsys.readouterr()
    assert cli.main(["--compare", str(tmp_path / "damped"), str(tmp_path / "undamped")]) == 0
    board = capsys.readouterr().out.splitlines()
    assert len(board) == 2 and all(math.isfinite(float(line.split()[-1])) for line in board)
    assert cli.main(["constant:0", "--protocol", "nope"]) == 2
    assert "spring-v1" in capsys.readouterr().err  # the unknown protocol's error names it


def test_each_tasks_options_are_declared_once_and_derived_everywhere(registered) -> None:
    # The record's fields are the constructors' keywords, the docstring's Arguments and the
    # docs' table; a field added to a record is in all of them without another edit.
    import dataclasses
    import inspect

    for spec in task_specs():
        names = [f.name for f in dataclasses.fields(spec.options)]
        single, vector = spec.load("env"), spec.load("vector_env")
        assert list(inspect.signature(single).parameters) == [*names, "render_mode"]
        assert list(inspect.signature(vector).parameters) == [
            "num_envs", *names, "autoreset_mode", "render_mode"]
        table = options_table(spec.options)
        for name in names:
            assert f"| `{name}` |" in table, (spec.name, name)
            if spec.name != SPEC.name:  # the built-in envs' docstrings list them
                assert f"``{name}`` (default" in single.__doc__, (spec.name, name)
        with pytest.raises(TypeError, match="unknown option"):
            single(**{"no_such_option": 1})
