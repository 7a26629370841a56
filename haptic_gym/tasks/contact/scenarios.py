"""Named scenarios (the task's intent of the hand, the VE and the device preset) and rollouts.

A :class:`Scenario` is a frozen description of one episode: device, hand, timing, VE, the
intention trajectory and the duration. The presets follow the paper:

==================  =====================================================================
``wall-contact``    PHANToM held by a hand, pushed at 0.28 m/s into a K = 5000 N/m wall at
                    2 kHz, held about 2 s, withdrawn (Figs. 2, 3, 9, 10).
``active-wall``     the Fig. 7 simulation: an ideal point with velocity ``cos(pi t)`` m/s
                    (the paper's ``sin(pi t)`` with its phase chosen so that the probe starts
                    at the wall surface and not inside it) oscillating about a K = 710 N/m,
                    B = -50 N s/m wall at 1 kHz; ``wall_damping=0`` gives the passive case.
``resetting``       strokes in a highly damped field build up positive PO energy, then the
                    hand goes to the stiff wall (Figs. 11, 12).
``active-display``  a virtual 0.4 kg mass held under gravity is lowered 0.15 m: its
                    released energy is meant to be felt (Sec. IV.2).
``nonlinear-wall``  ``wall-contact`` against a Hunt-Crossley contact, the kind of VE whose
                    energy the model-free reference (Eqn. 6) is for.
==================  =====================================================================

Each builder is registered beside its definition (:func:`register_scenario`, as dm_control's
suite tags its tasks) with its tags and the Gymnasium id that runs it, if any;
:data:`SUITE` holds the registrations and :data:`ENV_IDS` (the ids ``import haptic_gym``
registers) derives from it, the training mix ``randomized`` (its sampler is
:func:`haptic_gym.tasks.contact.options.make_sampler`'s) among them. A protocol's ids are a
literal of their own (:data:`haptic_gym.score.protocol.PROTOCOL_ENV_IDS`): a new registration
changes no protocol.

:func:`randomize` draws hands and devices from documented ranges;
:func:`haptic_gym.tasks.contact.rollout.rollout`
runs a batch of scenarios through the one compiled servo tick.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym.sim.linalg import solve
from haptic_gym.sim.params import (
    HAND_RANGES,
    PHANTOM,
    PHANTOM_TIMING,
    DeviceParams,
    HandParams,
    TimingParams,
)
from haptic_gym.sim.plant import continuous_matrices
from haptic_gym.sim.virtual_env import (
    DampedFieldWall,
    HeldMass,
    HuntCrossleyWall,
    SpringDamperWall,
    VirtualEnvironment,
)

__all__ = [
    "DEVICE_RANGES",
    "ENV_IDS",
    "MAX_WAYPOINTS",
    "REGISTERED_VERSIONS",
    "SCENARIO_NAMES",
    "SUITE",
    "PiecewiseLinearIntent",
    "Scenario",
    "SinusoidalIntent",
    "SuiteEntry",
    "log_uniform",
    "make_scenario",
    "piecewise_linear_position",
    "randomize",
    "register_scenario",
    "sinusoid_position",
    "tagged",
    "versioned_id",
]

#: Most waypoints an intention may have (the env keeps them per episode, not a table per step).
MAX_WAYPOINTS = 32


@numba.njit(cache=True)
def piecewise_linear_position(times: np.ndarray, positions: np.ndarray, count: int,
                              t: float) -> float:
    """The intention at time ``t`` [s] through the first ``count`` waypoints, linear between
    them and held beyond the ends [m]: ``np.interp``'s arithmetic (the slope of the segment,
    times the time since its start, plus its start)."""
    if t >= times[count - 1]:
        return positions[count - 1]
    if t < times[0]:
        return positions[0]
    low, high = 0, count - 1  # times[low] <= t < times[high]
    while high - low > 1:
        middle = (low + high) // 2
        if times[middle] <= t:
            low = middle
        else:
            high = middle
    if times[low] == t:
        return positions[low]
    slope = (positions[low + 1] - positions[low]) / (times[low + 1] - times[low])
    return slope * (t - times[low]) + positions[low]


@numba.njit(cache=True)
def sinusoid_position(amplitude: float, angular_frequency: float, offset: float,
                      t: float) -> float:
    """``offset + amplitude sin(omega t)`` [m] at time ``t`` [s]."""
    return offset + amplitude * np.sin(angular_frequency * t)


@numba.njit(cache=True)
def _piecewise_linear_positions(times: np.ndarray, positions: np.ndarray,
                                t: np.ndarray) -> np.ndarray:
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = piecewise_linear_position(times, positions, times.shape[0], t[i])
    return out


@numba.njit(cache=True)
def _sinusoid_positions(amplitude: float, angular_frequency: float, offset: float,
                        t: np.ndarray) -> np.ndarray:
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = sinusoid_position(amplitude, angular_frequency, offset, t[i])
    return out


@dataclass(frozen=True)
class PiecewiseLinearIntent:
    """Intention position through ``(time, position)`` waypoints, linear between them.

    Attributes:
        times: strictly increasing waypoint times [s], the first 0.
        positions: intention position at each waypoint [m].

    Raises:
        ValueError: on unmatched, too few or too many waypoints, non-finite ones, or times
            that do not start at 0 and increase.
    """

    times: tuple[float, ...]
    positions: tuple[float, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        if len(self.times) != len(self.positions) or len(self.times) < 2:
            raise ValueError("PiecewiseLinearIntent needs matching times and positions (>= 2)")
        if len(self.times) > MAX_WAYPOINTS:
            raise ValueError(f"PiecewiseLinearIntent has {len(self.times)} waypoints, at most "
                             f"{MAX_WAYPOINTS} are supported")
        if not np.all(np.isfinite(t)) or not np.all(np.isfinite(self.positions)):
            raise ValueError("PiecewiseLinearIntent waypoints must be finite")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError("PiecewiseLinearIntent.times must start at 0 and increase")

    def position(self, t: np.ndarray) -> np.ndarray:
        """Intention position [m] at times ``t`` [s] (held at the last waypoint after it;
        :func:`piecewise_linear_position`)."""
        times = np.asarray(t, dtype=float)
        return _piecewise_linear_positions(np.array(self.times, dtype=float),
                                           np.array(self.positions, dtype=float),
                                           times.ravel()).reshape(times.shape)


@dataclass(frozen=True)
class SinusoidalIntent:
    """``x(t) = offset + amplitude sin(omega t)``: velocity ``amplitude omega cos(omega t)``.

    Attributes:
        amplitude: [m].
        angular_frequency: omega [rad/s].
        offset: [m].
    """

    amplitude: float = 1.0 / np.pi
    angular_frequency: float = np.pi
    offset: float = 0.0

    def position(self, t: np.ndarray) -> np.ndarray:
        """Intention position [m] at times ``t`` [s] (:func:`sinusoid_position`)."""
        times = np.asarray(t, dtype=float)
        return _sinusoid_positions(float(self.amplitude), float(self.angular_frequency),
                                   float(self.offset), times.ravel()).reshape(times.shape)


Intent = PiecewiseLinearIntent | SinusoidalIntent


@dataclass(frozen=True)
class Scenario:
    """One episode's setting.

    Attributes:
        name: preset name.
        device: the device; ignored when ``kinematic``.
        hand: the hand holding it.
        timing: servo period and delay.
        ve: the virtual environment.
        intent: the hand's intention trajectory.
        duration: episode length [s].
        kinematic: if true the VE is probed by an ideal point following ``intent`` exactly
            (Fig. 7), not by the device.
        contact_window: ``(start, end)`` [s] of the intended contact (or, for the held mass,
            of the lowering), for metrics.
        settle_end: end [s] of the window in which stability is judged (the last
            :data:`haptic_gym.tasks.contact.metrics.STABILITY_WINDOW` s before it); ``None``: end of
            contact.
        description: one line for tables.

    Raises:
        ValueError: on a non-positive duration.
    """

    name: str
    device: DeviceParams
    hand: HandParams
    timing: TimingParams
    ve: VirtualEnvironment
    intent: Intent
    duration: float
    kinematic: bool = False
    contact_window: tuple[float, float] = (0.0, 0.0)
    settle_end: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"Scenario.duration must be > 0 s, got {self.duration!r}")

    @property
    def num_steps(self) -> int:
        """Servo samples in an episode."""
        return round(self.duration / self.timing.servo_dt)

    def intent_positions(self) -> np.ndarray:
        """Intention position at every sample time ``t_0 .. t_T`` [m], ``(num_steps + 1,)``."""
        return self.intent.position(np.arange(self.num_steps + 1) * self.timing.servo_dt)

    def initial_plant_state(self) -> np.ndarray:
        """Plant state at rest in static equilibrium at the first intention point.

        The device and hand settle under the VE's initial force (e.g. the held mass's weight),
        so an episode starts without a spurious transient.
        """
        x0 = float(self.intent_positions()[0])
        if self.kinematic:
            return np.array([x0])
        n = self.device.num_masses
        a, b = continuous_matrices(self.device, self.hand)
        port_force = 0.0
        if isinstance(self.ve, HeldMass):
            port_force = float(np.asarray(self.ve.mass) * 9.81)
        # Rest: 0 = A_xx x + A_xh x_h + B_f f_a over the velocity rows, v = 0.
        rows = slice(n, 2 * n)
        lhs = a[rows, :n]
        rhs = -(a[rows, 2 * n] * x0 + b[rows, 0] * (-port_force))
        x = solve(np.ascontiguousarray(lhs), rhs[:, None])[:, 0]  # fixed order: no LAPACK
        return np.concatenate([x, np.zeros(n), [x0]])


@dataclass(frozen=True)
class SuiteEntry:
    """A registered scenario choice.

    Attributes:
        name: the env's ``scenario=`` name.
        tags: what it is for (``"paper"``: a figure or claim of the seed paper;
            ``"extension"``: beyond the paper; ``"training"``: the randomised mix).
        env_id: the Gymnasium id that runs it, or ``None``.
        build: the builder of its scenario (``None`` for ``randomized``, whose episodes the
            env's sampler draws).
    """

    name: str
    tags: frozenset[str]
    env_id: str | None
    build: Callable[[dict[str, float]], Scenario] | None


#: The registered scenario choices, in registration order (:func:`register_scenario`).
SUITE: dict[str, SuiteEntry] = {}


def register_scenario(name: str, *tags: str, env_id: str | None = None,
                      sampled: bool = False) -> Callable:
    """Register the scenario ``name`` with its ``tags`` and the id ``env_id`` that runs it:
    as a decorator of its builder, or at once with ``sampled=True`` for a choice whose
    episodes the env's sampler draws (no builder).

    Raises:
        ValueError: on a name or id registered already, or no tags.
    """
    if name in SUITE or (env_id is not None
                         and any(e.env_id == env_id for e in SUITE.values())):
        raise ValueError(f"scenario {name!r} or id {env_id!r} is registered already")
    if not tags:
        raise ValueError(f"scenario {name!r} needs at least one tag")

    def add(builder: Callable[[dict[str, float]], Scenario] | None) -> Callable | None:
        SUITE[name] = SuiteEntry(name, frozenset(tags), env_id, builder)
        return builder

    if sampled:
        add(None)
    return add


def tagged(tag: str) -> tuple[str, ...]:
    """The registered scenario names with ``tag``, in registration order."""
    return tuple(name for name, entry in SUITE.items() if tag in entry.tags)


@register_scenario("wall-contact", "paper", env_id="HapticGym/WallContact-v0")
def _wall_contact(overrides: dict[str, float]) -> Scenario:
    start, hold = 0.02, 2.0
    speed = overrides.pop("approach_speed", 0.28)
    depth = -overrides.pop("push_depth", 0.01)
    t_in = (start - depth) / speed
    times = (0.0, 0.05, 0.05 + t_in, 0.05 + t_in + hold, 0.05 + 2 * t_in + hold)
    ve = SpringDamperWall(stiffness=overrides.pop("wall_stiffness", 5000.0),
                          damping=overrides.pop("wall_damping", 0.0))
    return Scenario(
        name="wall-contact", device=PHANTOM, hand=HandParams(), timing=PHANTOM_TIMING,
        ve=ve, intent=PiecewiseLinearIntent(times, (start, start, depth, depth, start)),
        duration=times[-1] + 0.25, contact_window=(0.05 + start / speed, times[3] + 0.0),
        description="PHANToM pushed at 0.28 m/s into a K=5000 N/m wall, held 2 s (Figs. 2-3, 9-10)",
    )


@register_scenario("active-wall", "paper", env_id="HapticGym/ActiveWall-v0")
def _active_wall(overrides: dict[str, float]) -> Scenario:
    ve = SpringDamperWall(stiffness=overrides.pop("wall_stiffness", 710.0),
                          damping=overrides.pop("wall_damping", -50.0))
    return Scenario(
        name="active-wall", device=PHANTOM, hand=HandParams(), timing=TimingParams(servo_dt=1e-3,
                                                                                    delay_steps=0),
        ve=ve, intent=SinusoidalIntent(), duration=6.5, kinematic=True,
        contact_window=(1.0, 6.0),
        description="Fig. 7: ideal probe, velocity cos(pi t), K=710 N/m, B=-50 N s/m, 1 kHz",
    )


@register_scenario("resetting", "paper", env_id="HapticGym/Resetting-v0")
def _resetting(overrides: dict[str, float]) -> Scenario:
    centre, stroke, stroke_period, strokes = 0.05, 0.02, 0.25, 4
    times, positions = [0.0], [centre]
    for i in range(strokes):
        times += [times[-1] + stroke_period / 4, times[-1] + 3 * stroke_period / 4]
        positions += [centre + stroke, centre - stroke]
        if i == strokes - 1:
            times.append(times[-1] + stroke_period / 4)
            positions.append(centre)
    depth, speed, hold = -0.01, 0.28, 2.0
    times += [times[-1] + (centre - depth) / speed]
    positions += [depth]
    contact_start = times[-2] + centre / speed
    times += [times[-1] + hold]
    positions += [depth]
    times += [times[-1] + (0.02 - depth) / speed]
    positions += [0.02]
    ve = DampedFieldWall(stiffness=overrides.pop("wall_stiffness", 5000.0),
                         field_damping=overrides.pop("field_damping", 15.0))
    return Scenario(
        name="resetting", device=PHANTOM, hand=HandParams(), timing=PHANTOM_TIMING,
        ve=ve, intent=PiecewiseLinearIntent(tuple(times), tuple(positions)),
        duration=times[-1] + 0.25, contact_window=(contact_start, times[-2]),
        description="strokes in a 15 N s/m field, then the K=5000 N/m wall (Figs. 11-12)",
    )


@register_scenario("active-display", "paper", env_id="HapticGym/ActiveDisplay-v0")
def _active_display(overrides: dict[str, float]) -> Scenario:
    drop, lower_time = 0.15, 1.0
    times = (0.0, 0.3, 0.3 + lower_time, 0.3 + lower_time + 1.0)
    ve = HeldMass(mass=overrides.pop("held_mass", 0.4))
    return Scenario(
        name="active-display", device=PHANTOM, hand=HandParams(), timing=PHANTOM_TIMING,
        ve=ve, intent=PiecewiseLinearIntent(times, (0.0, 0.0, -drop, -drop)),
        duration=times[-1], contact_window=(0.3, 0.3 + lower_time), settle_end=times[-1],
        description="a held 0.4 kg virtual mass lowered 0.15 m: intended release (Sec. IV.2)",
    )


@register_scenario("nonlinear-wall", "extension")
def _nonlinear_wall(overrides: dict[str, float]) -> Scenario:
    scenario = _wall_contact(overrides)
    ve = HuntCrossleyWall(stiffness=overrides.pop("contact_stiffness", 1.58e5))
    return dataclasses.replace(
        scenario, name="nonlinear-wall", ve=ve,
        description="wall-contact against a Hunt-Crossley contact (n = 1.5, 5 N at 1 mm)",
    )


# The training mix: hands, devices, walls and approaches drawn per episode within a split (its
# sampler is the env's, haptic_gym.tasks.contact.options.make_sampler).
register_scenario("randomized", "training", env_id="HapticGym/Randomized-v0", sampled=True)

#: The names with a builder (:func:`make_scenario`), in registration order.
SCENARIO_NAMES = tuple(name for name, entry in SUITE.items() if entry.build is not None)
_BUILDERS: dict[str, Callable[[dict[str, float]], Scenario]] = {
    name: SUITE[name].build for name in SCENARIO_NAMES}  # type: ignore[misc]
#: The task versions whose ids are registered: ``-v0``, frozen (its reward and termination as
#: first published, kept scoreable), and ``-v1``, the bounded physical costs and the energy
#: failure (:mod:`haptic_gym.tasks.contact.task`, ``task_version``).
REGISTERED_VERSIONS = (0, 1)


def versioned_id(env_id: str, version: int) -> str:
    """``env_id`` (a ``-v0`` id) with the suffix of task ``version``."""
    if not env_id.endswith("-v0"):
        raise ValueError(f"{env_id!r} is not a -v0 id")
    return f"{env_id[:-3]}-v{version}"


#: The Gymnasium ids and the options each registers with (its scenario, and from ``-v1`` on
#: its task version), derived from :data:`SUITE`: every scenario's ids, version by version.
ENV_IDS: dict[str, dict[str, object]] = {
    versioned_id(entry.env_id, version): (
        {"scenario": entry.name} if version == 0
        else {"scenario": entry.name, "task_version": version})
    for version in REGISTERED_VERSIONS for entry in SUITE.values() if entry.env_id}

#: Documented ranges for device randomisation: multiplicative factors (low, high) on the preset.
DEVICE_RANGES: dict[str, tuple[float, float]] = {
    "mass_scale": (0.8, 1.25),
    "link_stiffness_scale": (0.8, 1.25),
    "link_damping_scale": (0.5, 2.0),
}


def make_scenario(name: str, **overrides: float) -> Scenario:
    """Build a preset by name.

    Args:
        name: one of :data:`SCENARIO_NAMES`.
        overrides: preset-specific knobs (``wall_stiffness``, ``wall_damping``,
            ``approach_speed``, ``push_depth``, ``field_damping``, ``held_mass``,
            ``contact_stiffness``); any other keyword is an error.

    Raises:
        ValueError: on an unknown name or a non-finite override.
        TypeError: on an override the preset does not take.
    """
    if name not in _BUILDERS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIO_NAMES)}")
    for key, value in overrides.items():
        if not np.isfinite(value):
            raise ValueError(f"scenario override {key} must be finite, got {value!r}")
    remaining = dict(overrides)
    scenario = _BUILDERS[name](remaining)
    # The builders pop what they use; anything left was not understood.
    unknown = set(remaining)
    if unknown:
        raise TypeError(
            f"make_scenario({name!r}) got unknown keyword(s): {', '.join(sorted(unknown))}")
    return scenario


def log_uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """A log-uniform draw in [low, high]. The logarithm and the exponential are the C library's
    (``math``), not NumPy's: NumPy's AVX-512 ``exp``/``log`` differ from libm in the last bit,
    which would make an episode, and its fingerprint, depend on the CPU that drew it."""
    return math.exp(rng.uniform(math.log(low), math.log(high)))


def randomize(scenario: Scenario, rng: np.random.Generator,
              hand_ranges: dict[str, tuple[float, float]] | None = None,
              device_ranges: dict[str, tuple[float, float]] | None = None) -> Scenario:
    """The scenario with a hand and a device drawn log-uniformly from documented ranges.

    Args:
        scenario: the preset.
        rng: the random generator (seeded by the caller).
        hand_ranges: ranges per :class:`HandParams` field, default :data:`HAND_RANGES`.
        device_ranges: scale ranges, default :data:`DEVICE_RANGES`.
    """
    hr = HAND_RANGES if hand_ranges is None else hand_ranges
    dr = DEVICE_RANGES if device_ranges is None else device_ranges
    hand = HandParams(**{k: log_uniform(rng, *hr[k]) for k in ("mass", "stiffness", "damping")})
    mass_scale = log_uniform(rng, *dr["mass_scale"])
    k_scale = log_uniform(rng, *dr["link_stiffness_scale"])
    b_scale = log_uniform(rng, *dr["link_damping_scale"])
    dev = scenario.device
    device = dataclasses.replace(
        dev,
        masses=tuple(m * mass_scale for m in dev.masses),
        link_stiffnesses=tuple(k * k_scale for k in dev.link_stiffnesses),
        link_dampings=tuple(b * b_scale for b in dev.link_dampings),
    )
    return dataclasses.replace(scenario, hand=hand, device=device)


#: Names that moved to :mod:`haptic_gym.sim.loop` (the batch builders, beside the tick's batch
#: loops); importing them from here still works, with a DeprecationWarning.
