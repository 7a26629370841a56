"""The task role: which episode to run, what the agent sees, and what it is paid.

Nothing here integrates the plant (that is :mod:`haptic_gym.physics` and
:mod:`haptic_gym.servo`); the Gymnasium envs only wire a sampler, an observation and a reward
around the servo loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from haptic_gym.params import HAND_RANGES, PHANTOM, DeviceParams, HandParams
from haptic_gym.scenarios import DEVICE_RANGES, Scenario, make_scenario, randomize
from haptic_gym.virtual_env import SpringDamperWall

__all__ = [
    "ACTION_RANGE_RATIO",
    "DEFAULT_ALPHA_MAX",
    "FEATURES",
    "PRIVILEGED_FEATURES",
    "RANDOMIZED_RANGES",
    "FixedSampler",
    "RandomizedWallSampler",
    "RewardWeights",
    "action_to_damping",
    "damping_to_action",
    "energy_scale",
    "force_scale",
    "signed_log",
    "signed_log_inverse",
]

#: Upper end of the learned series-PC damping [N s/m]: a one-count (0.03 mm) move per 0.5 ms
#: sample at this damping asks for 60 N, far beyond the PHANToM's 8.5 N, so every force the
#: baselines ask for on the PHANToM is reachable (the Fig. 7 probe's zero PC asks for more).
DEFAULT_ALPHA_MAX = 1000.0
#: Dynamic range of the logarithmic action mapping (four decades below ``alpha_max``).
ACTION_RANGE_RATIO = 1.0e4
_LOG_RANGE = math.log(ACTION_RANGE_RATIO)

#: Energy unit of the signed-log observation features [J].
OBS_ENERGY_UNIT = 1.0e-4
#: Position and velocity scales of the observation [m], [m/s].
OBS_POSITION_SCALE = 0.01
OBS_VELOCITY_SCALE = 0.5
#: Every observation feature is clipped to [-OBS_BOUND, OBS_BOUND].
OBS_BOUND = 50.0

#: Observation features, in order: (name, unit, transform).
FEATURES: tuple[tuple[str, str, str], ...] = (
    ("position", "m", "x / 0.01"),
    ("velocity", "m/s", "v / 0.5"),
    ("ve_force", "N", "f_2 / F_scale"),
    ("observed_energy", "J", "slog(E_obsv)"),
    ("model_free_reference", "J", "slog(E_mf)"),
    ("deficit", "J", "slog(E_obsv - E_mf)"),
    ("predicted_energy", "J", "slog(E_obsv + f_2 dx)"),
    ("last_pc_force", "N", "f_PC(k-1) / F_scale"),
    ("in_contact", "-", "0 or 1"),
)
#: Appended with ``privileged=True``: the model-based reference is the VE's own model.
PRIVILEGED_FEATURES: tuple[tuple[str, str, str], ...] = (
    ("model_reference", "J", "slog(S + D)"),
    ("model_deficit", "J", "slog(E_obsv - S - D)"),
)


def signed_log(energy: np.ndarray | float, out: np.ndarray | None = None) -> np.ndarray | float:
    """``sign(E) log(1 + |E| / 1e-4 J)``: order one from microjoules to joules.

    Takes an array (written into ``out`` if given, which may be ``energy`` itself) or one Python
    float. ``log1p`` is NumPy's ufunc on both: its SIMD loop can differ from ``math.log1p`` in the
    last bit, and the single env's float path must match the vector env.
    """
    if type(energy) is float:
        sign = 1.0 if energy > 0.0 else (-1.0 if energy < 0.0 else energy * 0.0 + 0.0)
        return sign * float(np.log1p(abs(energy) / OBS_ENERGY_UNIT))
    sign = np.sign(energy)
    magnitude = np.abs(energy, out=out)
    magnitude /= OBS_ENERGY_UNIT
    np.log1p(magnitude, out=magnitude)
    magnitude *= sign
    return magnitude


def signed_log_inverse(feature: np.ndarray) -> np.ndarray:
    """Inverse of :func:`signed_log` [J]."""
    return np.sign(feature) * np.expm1(np.abs(feature)) * OBS_ENERGY_UNIT


def action_to_damping(action: np.ndarray | float,
                      alpha_max: float = DEFAULT_ALPHA_MAX) -> np.ndarray | float:
    """Map ``a`` in [-1, 1] to the series-PC damping ``alpha`` in [0, alpha_max] [N s/m].

    ``alpha = alpha_max (r^((a+1)/2) - 1) / (r - 1)`` with ``r = 1e4``: logarithmic over four
    decades, exactly 0 at ``a = -1`` and ``alpha_max`` at ``a = +1``; dissipative by construction.
    Computed as ``expm1(u ln r)`` (capped at ``alpha_max`` against a last-bit overshoot): a
    one-argument ufunc, which NumPy evaluates on a Python float as fast as ``math`` does and with
    the same bits as on an array, so the single env's float path matches the vector env.
    """
    r = ACTION_RANGE_RATIO
    if type(action) is float:  # the single env's float path, same operations
        alpha = alpha_max * float(np.expm1((action + 1.0) / 2.0 * _LOG_RANGE)) / (r - 1.0)
        return alpha if alpha < alpha_max else alpha_max
    u = (np.asarray(action, dtype=float) + 1.0) / 2.0
    return np.minimum(alpha_max * np.expm1(u * _LOG_RANGE) / (r - 1.0), alpha_max)


def damping_to_action(damping: np.ndarray, alpha_max: float = DEFAULT_ALPHA_MAX) -> np.ndarray:
    """Inverse of :func:`action_to_damping`, clipped to [-1, 1]."""
    r = ACTION_RANGE_RATIO
    alpha = np.clip(np.asarray(damping, dtype=float), 0.0, alpha_max)
    return np.clip(2.0 * np.log1p(alpha * (r - 1.0) / alpha_max) / math.log(r) - 1.0, -1.0, 1.0)


def force_scale(scenario: Scenario) -> float:
    """Force unit of the task [N]: the actuator limit, or for the ideal probe the wall force at
    the probe's amplitude."""
    if scenario.kinematic:
        amplitude = float(getattr(scenario.intent, "amplitude", 0.1))
        return float(np.max(scenario.ve.design_stiffness())) * amplitude
    return float(scenario.device.max_force)


def energy_scale(scenario: Scenario) -> float:
    """Energy unit of the reward [J]: the VE's stored energy at the force unit,
    ``F^2 / (2 K)`` (7.2 mJ for the PHANToM at a 5000 N/m wall)."""
    k = float(np.max(scenario.ve.design_stiffness()))
    return force_scale(scenario) ** 2 / (2.0 * k)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the per-step cost; the reward is minus the weighted sum.

    Every term is dimensionless (computed in :meth:`haptic_gym.envs.core.HapticCore.step`):
    forces in units of the task's force scale ``F`` (the actuator limit), energies in
    ``F^2 / (2 K)``.

    Attributes:
        active_energy: active energy generated over the step, the rise of the deficit below the
            model reference ``d = max(0, S + D - E_obsv)``: ``max(0, d(k+1) - d(k)) / E_unit``
            (``info["cost"]``); its episode sum is the metric ``active_energy`` in units of
            ``E_unit``.
        pc_impulse: ``|f_PC| / F`` (its sum over an episode is the PC impulse per ``F dT``).
        pc_magnitude: ``(f_PC / F)^2``, which weighs peaks.
        pc_rate: ``((f_PC(k) - f_PC(k-1)) / F)^2``, the broadband content that rings the mode.
        mode_vibration: kinetic energy of the internal mode, ``mu (v_0 - v_1)^2 / 2 / E_unit``.
        transparency: ``((f_applied - f_2) / F)^2``, displayed minus the VE's ideal force.
        termination: paid once when the episode ends unstable, in units of one step's cost at
            full scale (the sum of the other weights) per step the episode was cut short by.
            It deters ending early as long as the per-step cost stays below full scale; an
            agent whose steps cost more than that could still gain by ending early, which the
            evaluation reports (``terminated_unstable``).
    """

    active_energy: float = 1.0
    pc_impulse: float = 1.0
    pc_magnitude: float = 1.0
    pc_rate: float = 1.0
    mode_vibration: float = 1.0
    transparency: float = 1.0
    termination: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"RewardWeights.{f.name} must be a finite number >= 0, "
                                 f"got {value!r}")

    @property
    def per_step_bound(self) -> float:
        """Sum of the weights of the per-step terms (the cost of one step at full scale)."""
        return (self.active_energy + self.pc_impulse + self.pc_magnitude + self.pc_rate
                + self.mode_vibration + self.transparency)


class FixedSampler:
    """Always the same preset; optionally a random hand and device each episode."""

    def __init__(self, scenario: Scenario, randomize_hand: bool = False) -> None:
        self.scenario = scenario
        self.randomize_hand = randomize_hand

    def sample(self, rng: np.random.Generator) -> Scenario:
        """The scenario of the next episode."""
        return randomize(self.scenario, rng) if self.randomize_hand else self.scenario


#: Ranges of the randomised wall-contact distribution (log-uniform unless stated).
RANDOMIZED_RANGES: dict[str, tuple[float, float]] = {
    "wall_stiffness": (2000.0, 8000.0),      # K [N/m]
    "wall_damping": (0.0, 2.0),              # B [N s/m], uniform
    "approach_speed": (0.1, 0.4),            # [m/s]
    "push_depth": (0.005, 0.015),            # intention behind the wall [m]
    **{f"hand_{k}": v for k, v in HAND_RANGES.items()},
    **DEVICE_RANGES,
}

#: Cells per axis of the (log hand mass, log hand damping) checkerboard that splits train/test.
SPLIT_CELLS = 4


def split_of(hand: HandParams) -> str:
    """Which split a hand belongs to: the (log mass, log damping) plane is cut into a 4 x 4
    checkerboard; even cells are ``train``, odd cells ``test``. Disjoint by construction."""
    cells = []
    for key, value in (("mass", hand.mass), ("damping", hand.damping)):
        lo, hi = HAND_RANGES[key]
        u = (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
        cells.append(min(SPLIT_CELLS - 1, max(0, int(u * SPLIT_CELLS))))
    return "train" if (cells[0] + cells[1]) % 2 == 0 else "test"


class RandomizedWallSampler:
    """The training distribution: wall-contact episodes over hands, devices, walls and approach
    motions (:data:`RANDOMIZED_RANGES`), restricted to one split of the hand checkerboard.
    ``device`` is the preset the device scale factors multiply (the PHANToM by default)."""

    def __init__(self, split: str = "train", device: DeviceParams = PHANTOM) -> None:
        if split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        self.split = split
        self.device = device

    def sample(self, rng: np.random.Generator) -> Scenario:
        """The scenario of the next episode (rejection-samples the hand into the split)."""
        r = RANDOMIZED_RANGES

        def log_uniform(key: str) -> float:
            lo, hi = r[key]
            return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

        base = make_scenario("wall-contact", approach_speed=log_uniform("approach_speed"),
                             push_depth=log_uniform("push_depth"))
        base = dataclasses.replace(base, device=self.device, ve=SpringDamperWall(
            stiffness=log_uniform("wall_stiffness"),
            damping=float(rng.uniform(*r["wall_damping"]))))
        while True:
            scenario = randomize(base, rng)
            if split_of(scenario.hand) == self.split:
                return scenario
