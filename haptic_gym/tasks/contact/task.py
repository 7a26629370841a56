"""The task role: which episode to run, what the agent sees, what it is paid, when it ends.

Nothing here integrates the plant (that is :mod:`haptic_gym.sim.plant` and
:mod:`haptic_gym.sim.tick`). The observation (:func:`observation_frame`), the reward terms
(:func:`reward_terms`) and the termination (:func:`episode_end`) are compiled functions over
what the servo tick sensed and a per-episode record (:data:`EPISODE_DTYPE`); the env core
(:mod:`haptic_gym.tasks.contact.core`) calls them once per env per tick, and the Gymnasium envs only
wire a
sampler, the tick and these functions together.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from haptic_gym import checks
from haptic_gym.sim.params import NOMINAL_HAND, PHANTOM
from haptic_gym.sim.passivity import predicted_energy
from haptic_gym.sim.plant import clip_symmetric, mode_kinetic_energy
from haptic_gym.sim.tick import delivered_pc_force
from haptic_gym.tasks.contact.scenarios import (
    MAX_WAYPOINTS,
    PiecewiseLinearIntent,
    Scenario,
    piecewise_linear_position,
    sinusoid_position,
)
from haptic_gym.tasks.reward import RewardTerm, reward_weights_class
from haptic_gym.tasks.spec import StepOutputs

__all__ = [
    "ACTION_RANGE_RATIO",
    "ACTION_TYPES",
    "DEFAULT_ALPHA_MAX",
    "EPISODE_DTYPE",
    "FAILURE_STORES",
    "FEATURES",
    "GUARD_DISTANCE",
    "GUARD_VELOCITY",
    "INFORMED_FEATURES",
    "OUTPUT_KEYS",
    "PRIVILEGED_FEATURES",
    "REWARD_TABLE",
    "REWARD_TABLES",
    "REWARD_TABLE_V0",
    "REWARD_TERMS",
    "RUNAWAY_DISTANCE",
    "RUNAWAY_VELOCITY",
    "SUMMED_OUTPUTS",
    "TASK_DTYPE",
    "TASK_VERSIONS",
    "RewardWeights",
    "StepOutputs",
    "action_to_damping",
    "agent_command",
    "check_version",
    "damping_to_action",
    "decode_outputs",
    "energy_scale",
    "episode_end",
    "episode_end_v1",
    "failure_energy",
    "force_scale",
    "informed_features",
    "intent_position",
    "observation_frame",
    "reward_terms",
    "reward_terms_v1",
    "signed_log",
    "signed_log_inverse",
    "start_episode",
    "task_record",
    "task_step",
    ]

#: What an action is (``action_type=``): ``"damping"``, ``a`` in [-1, 1] mapped to a series
#: damping (:func:`action_to_damping`); ``"force"``, ``a`` in [-1, 1] times the actuator's limit
#: ``F_max``, a PC force ``f_PC = a F_max`` [N] that may have either sign (an active choice is
#: priced by the active-energy term); ``"newtons"``, the PC force itself in newtons, unbounded
#: and unclipped, as the built-in laws' forces are (the mode of
#: :class:`haptic_gym.controllers.classical.ControllerPolicy`, for controllers in SI units; its
#: action
#: space is the whole real line, not one to learn in).
ACTION_TYPES = ("damping", "force", "newtons")
ACTION_DAMPING, ACTION_FORCE, ACTION_NEWTONS = range(len(ACTION_TYPES))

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


#: Appended with ``informed=True``, after the stacked frames and constant over an episode: the
#: episode's own physical parameters, each the natural log of its ratio to the preset's value
#: (the nominal hand, the calibrated PHANToM, a 4 kN/m wall) but the wall's damping, in N s/m.
#: Not a blind controller's observation (the score protocol refuses it): an informed agent
#: measures what inferring the hand and the device costs a blind one.
INFORMED_FEATURES: tuple[tuple[str, str, str], ...] = (
    ("hand_mass", "kg", "log(m_h / 0.3 kg)"),
    ("hand_stiffness", "N/m", "log(k_h / 200 N/m)"),
    ("hand_damping", "N s/m", "log(b_h / 2 N s/m)"),
    ("device_mass", "kg", "log(sum m_i / PHANToM's)"),
    ("link_stiffness", "N/m", "log(k_1 / PHANToM's); 0 for a rigid device"),
    ("link_damping", "N s/m", "log(b_1 / PHANToM's); 0 for a rigid device"),
    ("wall_stiffness", "N/m", "log(K / 4000 N/m); 0 without a wall"),
    ("wall_damping", "N s/m", "B; 0 without a wall"),
)
#: The wall stiffness the informed feature is relative to [N/m].
INFORMED_WALL_STIFFNESS = 4000.0


def informed_features(scenario: Scenario) -> np.ndarray:
    """The :data:`INFORMED_FEATURES` of ``scenario``, float32, each clipped to
    ``[-OBS_BOUND, OBS_BOUND]``."""
    hand, device, ve = scenario.hand, scenario.device, scenario.ve

    def ratio(value: float, reference: float) -> float:
        return math.log(float(value) / float(reference))

    links = len(device.link_stiffnesses) > 0 and len(PHANTOM.link_stiffnesses) > 0
    stiffness = getattr(ve, "stiffness", None)
    damping = getattr(ve, "damping", None)
    values = (
        ratio(hand.mass, NOMINAL_HAND.mass),
        ratio(hand.stiffness, NOMINAL_HAND.stiffness),
        ratio(hand.damping, NOMINAL_HAND.damping),
        ratio(sum(device.masses), sum(PHANTOM.masses)),
        ratio(device.link_stiffnesses[0], PHANTOM.link_stiffnesses[0]) if links else 0.0,
        ratio(device.link_dampings[0], PHANTOM.link_dampings[0]) if links else 0.0,
        ratio(np.ravel(stiffness)[0], INFORMED_WALL_STIFFNESS) if stiffness is not None
        else 0.0,
        float(np.ravel(damping)[0]) if damping is not None else 0.0,
    )
    return np.clip(np.array(values, dtype=np.float32), -OBS_BOUND, OBS_BOUND)


@numba.vectorize(cache=True)
def signed_log(energy: float) -> float:
    """``sign(E) log(1 + |E| / 1e-4 J)``: order one from microjoules to joules (a NumPy ufunc,
    so ``out=`` works on arrays)."""
    magnitude = np.log1p(abs(energy) / OBS_ENERGY_UNIT)
    if energy > 0.0:
        return magnitude
    if energy < 0.0:
        return -magnitude
    return energy * 0.0  # 0, or NaN for NaN


def signed_log_inverse(feature: np.ndarray) -> np.ndarray:
    """Inverse of :func:`signed_log` [J]."""
    return np.sign(feature) * np.expm1(np.abs(feature)) * OBS_ENERGY_UNIT


@numba.vectorize(cache=True)
def action_to_damping(action: float, alpha_max: float) -> float:
    """Map ``a`` in [-1, 1] to the series-PC damping ``alpha`` in [0, alpha_max] [N s/m].

    ``alpha = alpha_max (r^((a+1)/2) - 1) / (r - 1)`` with ``r = 1e4``: logarithmic over four
    decades, exactly 0 at ``a = -1`` and ``alpha_max`` at ``a = +1``; dissipative by construction.
    Computed as ``expm1(u ln r)``, capped at ``alpha_max`` against a last-bit overshoot. A NumPy
    ufunc; ``alpha_max`` is :data:`DEFAULT_ALPHA_MAX` in the envs.
    """
    alpha = alpha_max * np.expm1((action + 1.0) / 2.0 * _LOG_RANGE) / (ACTION_RANGE_RATIO - 1.0)
    return min(alpha, alpha_max)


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


def failure_energy(scenario: Scenario) -> float:
    """What the hand and the VE can store at the actuator's full force [J]:
    ``F^2 / (2 k_h) + F^2 / (2 K)`` (the hand's spring and the VE's, ``k_h`` the hand's
    stiffness, ``K`` the VE's design stiffness; 0.19 J for the nominal hand on the PHANToM at
    a 5000 N/m wall). A port that has generated more than this has put more energy into the
    loop than all of its springs could hold at once: growth, not a transient. Version 1 ends
    the episode there (:func:`episode_end`); the kinematic probe, which has no hand, counts
    its VE's store alone."""
    force = force_scale(scenario)
    store = energy_scale(scenario)
    if not scenario.kinematic and scenario.hand.stiffness > 0.0:
        store += force * force / (2.0 * float(scenario.hand.stiffness))
    return store


def energy_scale(scenario: Scenario) -> float:
    """Energy unit of the reward [J]: the VE's stored energy at the force unit,
    ``F^2 / (2 K)`` (7.2 mJ for the PHANToM at a 5000 N/m wall)."""
    k = float(np.max(scenario.ve.design_stiffness()))
    return force_scale(scenario) ** 2 / (2.0 * k)


#: The per-step cost's terms of the ``-v0`` ids (``task_version=0``), frozen: the active energy
#: read from the law's own observer and every term unbounded. Kept so the v0 ids and the
#: protocols v1 and v2 stay scoreable; :data:`REWARD_TABLE` is the current one.
REWARD_TABLE_V0: tuple[RewardTerm, ...] = (
    RewardTerm("active_energy", 1.0, 1.0, "max(0, d(k+1) - d(k)) / E_unit",
               "active energy generated over the step, the rise of the deficit below the model "
               "reference d = max(0, S + D - E_obsv) (info['cost']); its episode sum is the "
               "metric active_energy in units of E_unit"),
    RewardTerm("pc_impulse", 1.0, 1.0, "|f_PC| / F",
               "the PC's delivered force (its episode sum is the PC impulse per F dT)"),
    RewardTerm("pc_magnitude", 1.0, 1.0, "(f_PC / F)^2", "the PC force's square, which weighs "
               "peaks"),
    RewardTerm("pc_rate", 1.0, 1.0, "((f_PC(k) - f_PC(k-1)) / F)^2",
               "the PC force's change, the broadband content that rings the mode"),
    RewardTerm("mode_vibration", 1.0, 1.0, "mu (v_0 - v_1)^2 / 2 / E_unit",
               "the kinetic energy of the device's internal mode"),
    RewardTerm("transparency", 1.0, 1.0, "((f_applied - f_2) / F)^2",
               "the displayed force minus the VE's ideal force"),
)

#: The per-step cost's terms of the ``-v1`` ids (``task_version=1``), in the order they are
#: computed and summed. Every term reads what is physically exchanged at the port, never a
#: law's observer, and each is saturated at its full scale, so one servo tick costs at most
#: :attr:`RewardWeights.per_step_bound` by construction and the termination penalty (that bound
#: per tick cut short) always outweighs ending early.
REWARD_TABLE: tuple[RewardTerm, ...] = (
    RewardTerm("active_energy", 1.0, 1.0, "min(1, max(0, g(k+1) - g(k)) / E_unit)",
               "active energy the physical port generated over the tick: the rise of "
               "g = max(0, S_r + D_r - W), W the work of the delivered force sat(f_1) over "
               "the actuator's true displacement and S_r + D_r the VE's energy as rendered "
               "through the saturation (info['generated_energy'] is g); a law's own PO "
               "cannot reach it"),
    RewardTerm("pc_impulse", 1.0, 1.0, "min(1, |f_PC| / F)",
               "the PC's delivered force, sat(f_2 + f_PC) - sat(f_2)"),
    RewardTerm("pc_magnitude", 1.0, 1.0, "min(1, (f_PC / F)^2)",
               "the delivered PC force's square, which weighs peaks"),
    RewardTerm("pc_rate", 1.0, 1.0, "min(1, ((f_PC(k) - f_PC(k-1)) / F)^2)",
               "the delivered PC force's change, the broadband content that rings the mode"),
    RewardTerm("mode_vibration", 1.0, 1.0, "min(1, mu (v_0 - v_1)^2 / 2 / E_unit)",
               "the kinetic energy of the device's internal mode"),
    RewardTerm("transparency", 1.0, 1.0, "min(1, ((f_applied - sat f_2) / F)^2)",
               "the displayed force minus the VE's force as the actuator can display it "
               "(the PC's force and the loop's lag, not the saturation no controller can "
               "avoid)"),
)
if tuple(t.name for t in REWARD_TABLE_V0) != tuple(t.name for t in REWARD_TABLE):
    raise ImportError("the contact task's reward tables must name the same terms in order")
#: The reward tables by task version.
REWARD_TABLES: dict[int, tuple[RewardTerm, ...]] = {0: REWARD_TABLE_V0, 1: REWARD_TABLE}
#: The task versions, each an id suffix (``-v0``, ``-v1``).
TASK_VERSIONS = tuple(REWARD_TABLES)

#: The reward's weights, a frozen dataclass made from :data:`REWARD_TABLE`.
RewardWeights = reward_weights_class("RewardWeights", REWARD_TABLE, "REWARD_TABLE", __name__)


#: Version 0: device further than this from where the hand's intention would hold it (its
#: offset at the start of the episode, e.g. a held mass's static sag) ends the episode as
#: unstable [m].
RUNAWAY_DISTANCE = 0.05
#: Version 0: actuator speed above this ends the episode as unstable [m/s].
RUNAWAY_VELOCITY = 5.0
#: Version 1's numerical guards, far outside what a hand moves a desktop device through: ten
#: times version 0's distance and speed. They end an episode whose numbers have left the
#: model's range; the physical failure is :func:`failure_energy`'s [m], [m/s].
GUARD_DISTANCE = 0.5
GUARD_VELOCITY = 50.0
#: Version 1 ends an episode as unstable when the energy its port generated (``g``, the
#: active-energy term's) exceeds this many times :func:`failure_energy`'s store.
FAILURE_STORES = 1.0
#: Names of the reward terms (each reported in ``info``), in the order they are summed.
REWARD_TERMS = tuple(term.name for term in REWARD_TABLE)
#: ``info`` of every step, in the order the compiled step writes them: the reward terms, then
#: the diagnostics (``unstable`` is a flag, the rest floats).
INFO_KEYS = (*REWARD_TERMS, "cost", "unstable", "pc_force", "applied_force", "observed_energy",
             "model_reference", "position", "agent_damping", "generated_energy")
#: What :func:`task_step` returns, a row per key of the env core's output matrix: the reward,
#: whether time ran out, then ``info`` (``unstable`` is the termination flag).
OUTPUT_KEYS = ("reward", "truncated", *INFO_KEYS)
#: Which outputs an action held over several ticks sums (the reward, its terms and the cost);
#: the others are the last tick's.
SUMMED_OUTPUTS = tuple(key in ("reward", *REWARD_TERMS, "cost") for key in OUTPUT_KEYS)
_REWARD, _TRUNCATED = OUTPUT_KEYS.index("reward"), OUTPUT_KEYS.index("truncated")
_INFO, _UNSTABLE = OUTPUT_KEYS.index(INFO_KEYS[0]), OUTPUT_KEYS.index("unstable")

#: What the task shares across a batch: the reward weights (:data:`REWARD_TERMS` order), the
#: termination rate, the action's damping range and the observation's layout.
TASK_DTYPE = np.dtype([
    ("weights", "f8", (len(REWARD_TERMS),)),
    ("termination_rate", "f8"),  # paid per step an unstable episode was cut short by
    ("alpha_max", "f8"),         # the action's damping range [N s/m]
    ("privileged", "?"),
    ("frame_dim", "i8"),
    ("num_masses", "i8"),        # device masses (the internal mode needs two)
    ("action_type", "i8"),       # the position of the action's meaning in ACTION_TYPES
    ("version", "i8"),           # the task version (TASK_VERSIONS): its reward and termination
], align=True)

_WAYPOINTS, _SINUSOID = 0, 1

#: The per-episode record of one env: its clock, its units and its intention (waypoints or a
#: sinusoid, from which the intention is computed each tick).
EPISODE_DTYPE = np.dtype([
    ("step", "i8"),                   # samples taken this episode
    ("num_steps", "i8"),          # samples in the episode
    ("rest_offset", "f8"),            # x_0 - x_h at rest [m] (a held mass's sag)
    ("force_unit", "f8"),             # F [N]
    ("energy_unit", "f8"),            # F^2 / 2K [J]
    ("reduced_mass", "f8"),           # mu of the internal mode [kg] (0: none)
    ("last_pc_force", "f8"),          # delivered f_PC(k-1) [N]
    ("failure_energy", "f8"),         # version 1: generated energy that ends it unstable [J]
    ("intent", "f8"),                 # the intention at sample ``step`` [m], from the tick before
    ("intent_kind", "i8"),            # waypoints or sinusoid
    ("waypoint_count", "i8"),
    ("waypoint_times", "f8", (MAX_WAYPOINTS,)),      # [s]
    ("waypoint_positions", "f8", (MAX_WAYPOINTS,)),  # [m]
    ("sine_amplitude", "f8"),         # [m]
    ("sine_angular_frequency", "f8"),  # [rad/s]
    ("sine_offset", "f8"),            # [m]
], align=True)


def start_episode(scenario: Scenario, episode: np.void) -> np.ndarray:
    """Write a new episode of ``scenario`` into its record ``episode`` (one
    :data:`EPISODE_DTYPE` element, written in place); returns the plant's initial state
    (:meth:`Scenario.initial_plant_state`), which the servo loop starts from."""
    episode["step"] = 0
    episode["num_steps"] = scenario.num_steps
    z0 = scenario.initial_plant_state()
    episode["rest_offset"] = z0[0] - z0[-1]
    episode["force_unit"] = force_scale(scenario)
    episode["energy_unit"] = energy_scale(scenario)
    masses = () if scenario.kinematic else scenario.device.masses
    episode["reduced_mass"] = (masses[0] * masses[1] / (masses[0] + masses[1])
                               if len(masses) > 1 else 0.0)
    episode["last_pc_force"] = 0.0
    episode["failure_energy"] = FAILURE_STORES * failure_energy(scenario)
    intent = scenario.intent
    episode["waypoint_times"] = 0.0
    episode["waypoint_positions"] = 0.0
    if isinstance(intent, PiecewiseLinearIntent):
        count = len(intent.times)
        episode["intent_kind"] = _WAYPOINTS
        episode["waypoint_count"] = count
        episode["waypoint_times"][:count] = intent.times
        episode["waypoint_positions"][:count] = intent.positions
    else:
        episode["intent_kind"] = _SINUSOID
        episode["waypoint_count"] = 0
        episode["sine_amplitude"] = intent.amplitude
        episode["sine_angular_frequency"] = intent.angular_frequency
        episode["sine_offset"] = intent.offset
    return z0


@numba.njit(cache=True)
def intent_position(episode, step: int, servo_dt: float) -> float:
    """The hand's intention at sample ``step`` of the episode [m] (its waypoints or sinusoid
    at ``t = step dT``, as :meth:`Scenario.intent_positions` tabulates it)."""
    t = step * servo_dt
    if episode.intent_kind == _WAYPOINTS:
        return piecewise_linear_position(episode.waypoint_times, episode.waypoint_positions,
                                         episode.waypoint_count, t)
    return sinusoid_position(episode.sine_amplitude, episode.sine_angular_frequency,
                             episode.sine_offset, t)


@numba.njit(cache=True)
def _clipped(value: float) -> float:
    return clip_symmetric(value, OBS_BOUND)


@numba.njit(cache=True, inline="always")
def observation_frame(state, last_pc_force: float, force_unit: float,
                      privileged: bool) -> tuple[float, ...]:
    """One observation frame from the state the servo tick sensed: :data:`FEATURES`, then
    :data:`PRIVILEGED_FEATURES` (0 unless ``privileged``), each clipped to
    ``[-OBS_BOUND, OBS_BOUND]``; the env keeps the first ``frame_dim`` as float32."""
    e_obsv, e_mf = state.observed_energy, state.model_free_reference
    predicted = predicted_energy(e_obsv, state.reference_force, state.displacement)
    model_reference = model_deficit = 0.0
    if privileged:
        model_reference = _clipped(signed_log(state.model_reference))
        model_deficit = _clipped(signed_log(e_obsv - state.model_reference))
    return (_clipped(state.position / OBS_POSITION_SCALE),
            _clipped(state.velocity / OBS_VELOCITY_SCALE),
            _clipped(state.ve_force / force_unit),
            _clipped(signed_log(e_obsv)),
            _clipped(signed_log(e_mf)),
            _clipped(signed_log(e_obsv - e_mf)),
            _clipped(signed_log(predicted)),
            _clipped(last_pc_force / force_unit),
            1.0 if state.in_contact else 0.0,
            model_reference,
            model_deficit)


@numba.njit(cache=True, inline="always")
def _at_most_one(value: float) -> float:
    # The saturation of a version-1 term at its full scale (NaN passes: the step pays none).
    return 1.0 if value > 1.0 else value


@numba.njit(cache=True, inline="always")
def reward_terms_v1(episode, ve_force: float, delivered_pc_force: float, applied_force: float,
                    generated_before: float, generated_after: float, max_force: float,
                    actuator_velocity: float, gripper_velocity: float) -> tuple[float, ...]:
    """The reward terms of one tick of a version-1 task, dimensionless, each in [0, 1], in
    :data:`REWARD_TABLE`'s order (each row gives its formula).

    Args:
        episode: the env's episode record (units, the last delivered PC force).
        ve_force: ``f_2(k)`` [N].
        delivered_pc_force: ``sat(f_2 + f_PC) - sat(f_2)`` [N].
        applied_force: ``sat(f_1)`` over the period [N].
        generated_before, generated_after: the physical port's generated energy
            ``g = max(0, S_r + D_r - W)`` at ``k`` and ``k + 1`` [J].
        max_force: the actuator's saturation [N].
        actuator_velocity, gripper_velocity: ``v_0, v_1`` at ``t_k+1`` [m/s].
    """
    f_unit, e_unit = episode.force_unit, episode.energy_unit
    pc_share = delivered_pc_force / f_unit
    pc_change = (delivered_pc_force - episode.last_pc_force) / f_unit
    transparency = (applied_force - clip_symmetric(ve_force, max_force)) / f_unit
    return (_at_most_one(max(0.0, generated_after - generated_before) / e_unit),
            _at_most_one(abs(pc_share)),
            _at_most_one(pc_share * pc_share),
            _at_most_one(pc_change * pc_change),
            _at_most_one(mode_kinetic_energy(episode.reduced_mass, actuator_velocity,
                                             gripper_velocity) / e_unit),
            _at_most_one(transparency * transparency))


@numba.njit(cache=True, inline="always")
def reward_terms(episode, ve_force: float, delivered_pc_force: float, applied_force: float,
                 deficit_before: float, deficit_after: float, actuator_velocity: float,
                 gripper_velocity: float) -> tuple[float, ...]:
    """The reward terms of one step of a version-0 task, dimensionless and unbounded, in
    :data:`REWARD_TABLE_V0`'s order (each row gives its formula).

    Args:
        episode: the env's episode record (units, the last delivered PC force).
        ve_force: ``f_2(k)`` [N].
        delivered_pc_force: ``sat(f_2 + f_PC) - sat(f_2)`` [N].
        applied_force: ``sat(f_1)`` [N].
        deficit_before, deficit_after: ``max(0, S + D - E_obsv)`` at ``k`` and ``k + 1`` [J].
        actuator_velocity, gripper_velocity: ``v_0, v_1`` at ``t_k+1`` [m/s] (the internal
            mode's ends).
    """
    f_unit, e_unit = episode.force_unit, episode.energy_unit
    pc_share = delivered_pc_force / f_unit
    pc_change = (delivered_pc_force - episode.last_pc_force) / f_unit
    transparency = (applied_force - ve_force) / f_unit
    # Active energy generated over this step: the rise of the deficit below the model
    # reference. Its episode sum is the energy the port generated beyond its reference
    # (metrics' active_energy); a deficit that merely persists costs nothing more.
    return (max(0.0, deficit_after - deficit_before) / e_unit,
            abs(delivered_pc_force) / f_unit,
            pc_share * pc_share,
            pc_change * pc_change,
            mode_kinetic_energy(episode.reduced_mass, actuator_velocity, gripper_velocity)
            / e_unit,
            transparency * transparency)


@numba.njit(cache=True)
def episode_end_v1(episode, position: float, velocity: float, intent_next: float,
                   finite: bool, generated: float) -> tuple[bool, bool]:
    """Version 1's ``(terminated, truncated)`` after a tick: terminated (unstable) when the
    energy the physical port generated, ``generated`` [J], exceeds the episode's
    ``failure_energy`` (:func:`failure_energy`: more than the hand and the VE can store), or
    when the numbers left the model's range (non-finite, further than
    :data:`GUARD_DISTANCE` from where the intention would hold the device, faster than
    :data:`GUARD_VELOCITY`); truncated at the episode's end otherwise. A soft hand's own
    overshoot is not a failure."""
    if not finite:
        return True, False
    ended = (generated > episode.failure_energy
             or abs(position - intent_next - episode.rest_offset) > GUARD_DISTANCE
             or abs(velocity) > GUARD_VELOCITY)
    return ended, (not ended) and episode.step >= episode.num_steps


@numba.njit(cache=True)
def episode_end(episode, position: float, velocity: float, intent_next: float,
                finite: bool) -> tuple[bool, bool]:
    """Version 0's ``(terminated, truncated)`` after a step: terminated (unstable) when the
    state went non-finite, the device strayed more than :data:`RUNAWAY_DISTANCE` from where the
    hand's intention would hold it, or moved faster than :data:`RUNAWAY_VELOCITY`; truncated at
    the episode's end otherwise.

    Args:
        episode: the env's record, its clock already advanced.
        position: actuator position at ``t_k+1`` [m] (true, not the encoder's).
        velocity: the velocity estimate at ``k + 1`` [m/s].
        intent_next: the intention at ``k + 1`` [m].
        finite: whether the plant state and the observer are finite.
    """
    if not finite:
        return True, False
    runaway = (abs(position - intent_next - episode.rest_offset) > RUNAWAY_DISTANCE
               or abs(velocity) > RUNAWAY_VELOCITY)
    return runaway, (not runaway) and episode.step >= episode.num_steps


def check_version(version: object) -> int:
    """``version`` if it is one of :data:`TASK_VERSIONS`.

    Raises:
        ValueError: naming the versions, on anything else (a bool or a float too).
    """
    if isinstance(version, (bool, np.bool_)) or not isinstance(version, (int, np.integer)) \
            or int(version) not in TASK_VERSIONS:
        raise ValueError(f"unknown task_version {version!r}; choose one of "
                         f"{', '.join(map(str, TASK_VERSIONS))}")
    return int(version)


def task_record(weights: RewardWeights, alpha_max: float, privileged: bool, frame_dim: int,
                num_masses: int, action_type: str = "damping",
                version: int = 0) -> np.recarray:
    """The batch's :data:`TASK_DTYPE` record ``(1,)``: the weights in :data:`REWARD_TERMS`
    order, the termination rate (``termination`` times one step's cost bound, paid per step an
    unstable episode was cut short by), the action's range [N s/m], the observation's layout
    and what an action is (:data:`ACTION_TYPES`). How many ticks an action is held for is the
    env loop's (its record buffer's length, :mod:`haptic_gym.tasks.contact.core`).

    Raises:
        ValueError: on an unknown ``action_type`` or ``version``.
    """
    checks.choice("action_type", action_type, ACTION_TYPES)
    check_version(version)
    task = np.zeros(1, dtype=TASK_DTYPE).view(np.recarray)
    task["weights"] = [getattr(weights, term.name) for term in REWARD_TABLE]
    task["termination_rate"] = weights.termination * weights.per_step_bound
    task["alpha_max"] = alpha_max
    task["privileged"] = privileged
    task["frame_dim"] = frame_dim
    task["num_masses"] = num_masses
    task["action_type"] = ACTION_TYPES.index(action_type)
    task["version"] = version
    return task


@numba.njit(cache=True, inline="always")
def agent_command(shared, action: float, max_force: float) -> tuple[float, float]:
    """What the agent's action asks of the loop, ``(alpha, f_agent)``: a damping [N s/m] and a
    force [N], one of them 0 (:data:`ACTION_TYPES`). ``"damping"`` and ``"force"`` clip ``a``
    to [-1, 1] first (the action box); ``"newtons"`` passes the force as it is."""
    if shared.action_type == ACTION_DAMPING:
        return action_to_damping(min(max(action, -1.0), 1.0), shared.alpha_max), 0.0
    if shared.action_type == ACTION_FORCE:
        return 0.0, min(max(action, -1.0), 1.0) * max_force
    return 0.0, action


@numba.njit(cache=True, inline="always")
def task_step(shared, episode, state, record, ve_force: float, pc_force: float,
              applied_force: float, max_force: float, deficit_before: float,
              generated_before: float, intent_next: float, agent_damping: float,
              finite: bool) -> tuple[float, ...]:
    """The task's side of one servo tick of one env, after the tick: the reward terms, the
    weighted reward, the termination and its penalty, and the episode's clock advanced.

    Args:
        shared: the batch's :data:`TASK_DTYPE` record.
        episode: the env's :data:`EPISODE_DTYPE` record; its clock, intention and last PC
            force advance.
        state: the servo state sensed at ``k + 1``; record: the servo record of sample ``k``.
        ve_force: ``f_2(k)`` [N]; pc_force: the commanded ``f_PC(k)`` [N];
            applied_force: ``sat(f_1)`` over the period [N]; max_force: the saturation [N].
        deficit_before: ``max(0, S + D - E_obsv)`` at ``k`` [J] (version 0's active energy).
        generated_before: ``max(0, S_r + D_r - W)`` at ``k`` [J] (version 1's).
        intent_next: the intention at ``k + 1`` [m]; agent_damping: ``alpha(k)`` [N s/m].
        finite: whether the state sensed at ``k + 1`` is finite (a non-finite env ends here
            and pays no non-finite cost).

    Returns:
        The outputs in :data:`OUTPUT_KEYS` order.
    """
    n_mass = shared.num_masses
    delivered = delivered_pc_force(ve_force, pc_force, max_force)
    z = state.plant
    v_actuator = z[n_mass] if n_mass >= 2 else 0.0
    v_gripper = z[n_mass + 1] if n_mass >= 2 else 0.0
    generated = max(0.0, state.rendered_reference - state.port_work)
    if shared.version == 0:
        terms = reward_terms(episode, ve_force, delivered, applied_force, deficit_before,
                             max(0.0, state.model_reference - state.observed_energy),
                             v_actuator, v_gripper)
    else:
        terms = reward_terms_v1(episode, ve_force, delivered, applied_force, generated_before,
                                generated, max_force, v_actuator, v_gripper)
    cost = 0.0
    for j in range(len(terms)):  # summed in REWARD_TERMS order, left to right
        cost += shared.weights[j] * terms[j]
    episode.step = episode.step + 1
    episode.intent = intent_next
    episode.last_pc_force = delivered
    if not np.isfinite(cost):
        cost = 0.0  # pay no non-finite cost; a non-finite env ends here
    if shared.version == 0:
        ended, time_up = episode_end(episode, z[0], state.velocity, intent_next, finite)
    else:
        ended, time_up = episode_end_v1(episode, z[0], state.velocity, intent_next, finite,
                                        generated)
    penalty = 0.0
    if ended:
        penalty = shared.termination_rate * (max(episode.num_steps - episode.step, 0) + 1)
    # OUTPUT_KEYS: the reward, truncation, then INFO_KEYS (the terms, cost, unstable, ...).
    return ((-cost - penalty, 1.0 if time_up else 0.0) + terms  # noqa: RUF005 (numba)
            + (terms[0], 1.0 if ended else 0.0, delivered, applied_force,
               record.observed_energy, record.model_reference, record.position, agent_damping,
               generated))


def decode_outputs(outputs: Any) -> StepOutputs:
    """The outputs of a step by name: ``outputs`` is the output matrix
    ``(len(OUTPUT_KEYS), num_envs)`` (the arrays returned are views of its rows, but the
    flags), or one env's column as a list (``matrix[:, env].tolist()``: Python numbers, the
    single env's cheap path)."""
    terminated = outputs[_UNSTABLE] != 0.0
    info = dict(zip(INFO_KEYS, outputs[_INFO:], strict=True))
    info["unstable"] = terminated
    return StepOutputs(outputs[_REWARD], terminated, outputs[_TRUNCATED] != 0.0, info)


#: Names that moved to :mod:`haptic_gym.tasks.contact.splits` (the hand splits and the episode
#: samplers);
#: importing them from here still works, with a DeprecationWarning.
