"""Physical and timing parameters, as frozen dataclasses in SI units.

Every field carries its unit in its docstring. Derived quantities (mode frequencies, discrete
matrices) are computed from these by :mod:`haptic_gym.sim.plant`, never stored here. Variants come
from :func:`dataclasses.replace`, which re-runs the validation.

The :data:`PHANTOM` preset models a PHANToM Premium 1.5 as the two-mass flexible system of the
paper's Fig. 5: an actuator-side mass (the motors' reflected inertia and the capstan; the encoders
sit on the motors, so this is where position is read, force is applied and backdrive friction
acts) joined through a cable / linkage spring-damper to a gripper-side mass (linkage and stylus)
that the hand holds. Its parameters are not set by hand: they are the result of a documented
identification (``python -m baselines.calibrate``, record in
``baselines/results/calibration.json``) within physical bounds (apparent tip mass under the
datasheet's 75 g, friction around its 0.04 N, peak force 8.5 N and encoder 0.03 mm from the
datasheet), against the paper's observations without a PC and with the zero-threshold PC only
(Figs. 2, 3, 4, 6). ``tests/test_baselines_calibrate.py`` checks that the two agree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from haptic_gym import checks

__all__ = [
    "DELAY_SUBDIVISIONS",
    "DEVICES",
    "FIRM_HAND",
    "HAND_RANGES",
    "LIGHT_HAND",
    "NOMINAL_HAND",
    "PHANTOM",
    "PHANTOM_TIMING",
    "RIGID_PHANTOM",
    "DeviceParams",
    "HandParams",
    "TimingParams",
    "rigid_counterpart",
    "split_delay",
]


def _check_finite(obj: object, name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{type(obj).__name__}.{name} must be a finite number, got {value!r}")


def _check_positive(obj: object, name: str, value: float) -> None:
    _check_finite(obj, name, value)
    if value <= 0.0:
        raise ValueError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")


def _check_nonnegative(obj: object, name: str, value: float) -> None:
    _check_finite(obj, name, value)
    if value < 0.0:
        raise ValueError(f"{type(obj).__name__}.{name} must be >= 0, got {value!r}")


#: The calibration's result (``baselines/results/calibration.json``, ``chosen``), written out so
#: the library needs no results file: ``tests/test_baselines_calibrate.py`` checks they agree.
CALIBRATED_MASSES = (0.03884511707234227, 0.02961242566197589)  # [kg]
CALIBRATED_LINK_STIFFNESSES = (55027.79416363353,)  # [N/m]
CALIBRATED_LINK_DAMPINGS = (4.617501318274951,)  # [N s/m]
CALIBRATED_GROUND_DAMPINGS = (0.06738203018750562, 0.01)  # [N s/m]
CALIBRATED_COULOMB_FRICTION = 0.06166639063314384  # [N]
CALIBRATED_DELAY_STEPS = 1  # [samples]

@dataclass(frozen=True)
class DeviceParams:
    """A flexible haptic device as a chain of lumped masses (paper, Fig. 5).

    Mass 0 is the actuator side: the motor force acts on it and the encoder reads its position.
    The last mass is the gripper side, where the hand holds. Neighbouring masses are joined by a
    spring and a damper in parallel; every mass also has viscous damping to ground.

    Attributes:
        masses: lumped masses, actuator first, gripper last [kg]; at least one.
        link_stiffnesses: spring between mass i and i+1 [N/m]; ``len(masses) - 1`` entries.
        link_dampings: damper between mass i and i+1 [N s/m]; ``len(masses) - 1`` entries.
        ground_dampings: viscous damping of each mass to ground [N s/m]; ``len(masses)`` entries.
        max_force: actuator force saturation, symmetric [N].
        encoder_resolution: position quantum of the encoder [m]; 0 means an ideal encoder.
        coulomb_friction: Coulomb backdrive friction on the actuator mass [N] (static and
            kinetic alike); 0 disables it. Stepped exactly, with stick and slip
            (:mod:`haptic_gym.sim.friction`).

    Raises:
        ValueError: naming the field that is not positive, not finite, or of the wrong
            length for the chain.
    """

    masses: tuple[float, ...] = CALIBRATED_MASSES
    link_stiffnesses: tuple[float, ...] = CALIBRATED_LINK_STIFFNESSES
    link_dampings: tuple[float, ...] = CALIBRATED_LINK_DAMPINGS
    ground_dampings: tuple[float, ...] = CALIBRATED_GROUND_DAMPINGS
    max_force: float = 8.5
    encoder_resolution: float = 3.0e-5
    coulomb_friction: float = CALIBRATED_COULOMB_FRICTION

    def __post_init__(self) -> None:
        for name in ("masses", "link_stiffnesses", "link_dampings", "ground_dampings"):
            value = getattr(self, name)
            if not isinstance(value, tuple):
                # Keep the dataclass hashable and immutable: lists are converted, once.
                try:
                    object.__setattr__(self, name, tuple(float(v) for v in value))
                except TypeError as exc:
                    raise ValueError(f"DeviceParams.{name} must be a sequence of numbers") from exc
        n = len(self.masses)
        if n < 1:
            raise ValueError("DeviceParams.masses must hold at least one mass")
        if len(self.link_stiffnesses) != n - 1 or len(self.link_dampings) != n - 1:
            raise ValueError(
                f"DeviceParams needs {n - 1} link_stiffnesses and link_dampings for {n} masses, "
                f"got {len(self.link_stiffnesses)} and {len(self.link_dampings)}"
            )
        if len(self.ground_dampings) != n:
            raise ValueError(
                f"DeviceParams needs {n} ground_dampings for {n} masses, "
                f"got {len(self.ground_dampings)}"
            )
        for i, m in enumerate(self.masses):
            _check_positive(self, f"masses[{i}]", m)
        for i, k in enumerate(self.link_stiffnesses):
            _check_positive(self, f"link_stiffnesses[{i}]", k)
        for i, b in enumerate(self.link_dampings):
            _check_nonnegative(self, f"link_dampings[{i}]", b)
        for i, b in enumerate(self.ground_dampings):
            _check_nonnegative(self, f"ground_dampings[{i}]", b)
        _check_positive(self, "max_force", self.max_force)
        _check_nonnegative(self, "encoder_resolution", self.encoder_resolution)
        _check_nonnegative(self, "coulomb_friction", self.coulomb_friction)

    @property
    def num_masses(self) -> int:
        """Number of lumped masses in the chain."""
        return len(self.masses)

    @property
    def total_mass(self) -> float:
        """Apparent mass at the tip when the chain moves rigidly [kg]."""
        return float(sum(self.masses))


@dataclass(frozen=True)
class HandParams:
    """The operator's hand: a mass rigidly gripping the stylus, and a spring-damper to the
    intention point whose motion the scenario prescribes (a mass-spring-damper arm impedance).

    Physiological ranges used for randomisation (:data:`HAND_RANGES`) follow the haptics
    literature: roughly 0.05-2 kg, 0.5-20 N s/m, 30-1000 N/m. Light, loose grips (small mass and
    damping) are the hard case: they add the least damping to the device.

    Attributes:
        mass: hand mass added to the gripper mass [kg].
        stiffness: arm stiffness to the intention point [N/m].
        damping: arm damping to the intention point [N s/m].
    """

    mass: float = 0.3
    stiffness: float = 200.0
    damping: float = 2.0

    def __post_init__(self) -> None:
        _check_nonnegative(self, "mass", self.mass)
        _check_nonnegative(self, "stiffness", self.stiffness)
        _check_nonnegative(self, "damping", self.damping)


@dataclass(frozen=True)
class TimingParams:
    """The sampled-data loop.

    Attributes:
        servo_dt: servo (sampling) period [s]; 5e-4 for the PHANToM scenarios (2 kHz), 1e-3 for
            the paper's Fig. 7 simulation (1 kHz).
        delay_steps: computation delay in whole samples between reading the encoder and the
            force reaching the actuator, on top of the zero-order hold; 0 means the force computed
            at sample k is held over [t_k, t_k+1).
        computation_delay: the same delay ``tau`` in seconds, any value ``>= 0`` (``None``:
            ``delay_steps`` samples). The force computed at ``t_k`` reaches the actuator at
            ``t_k + tau``; within each period the held force switches from the previous output
            to the new one at ``tau mod T`` (:mod:`haptic_gym.sim.tick`), located on the grid of
            :data:`DELAY_SUBDIVISIONS` per period (the friction events' grid). Give one of the
            two: a ``computation_delay`` with ``delay_steps`` other than 0 is refused.

    Raises:
        ValueError: on a non-positive period, a negative or fractional ``delay_steps``, a
            negative or non-finite ``computation_delay``, or both delays given.
    """

    servo_dt: float = 5.0e-4
    delay_steps: int = 0
    computation_delay: float | None = None

    def __post_init__(self) -> None:
        checks.positive("TimingParams.servo_dt", self.servo_dt, "s")
        checks.whole("TimingParams.delay_steps", self.delay_steps, 0)
        if self.computation_delay is not None:
            checks.nonnegative("TimingParams.computation_delay", self.computation_delay, "s")
            if self.delay_steps != 0:
                raise ValueError("give TimingParams.delay_steps or computation_delay, not both")
            object.__setattr__(self, "computation_delay", float(self.computation_delay))

    @property
    def servo_rate(self) -> float:
        """Sampling rate [Hz]."""
        return 1.0 / self.servo_dt

    @property
    def delay(self) -> float:
        """The computation delay ``tau`` [s]."""
        if self.computation_delay is None:
            return self.delay_steps * self.servo_dt
        return self.computation_delay

    def with_delay(self, samples: float) -> TimingParams:
        """This loop with a computation delay of ``samples`` servo periods, any value ``>= 0``:
        a whole number as ``delay_steps``, a fraction as ``computation_delay`` (so that whole
        samples keep the whole-sample tick bit for bit).

        Raises:
            ValueError: on a negative or non-finite ``samples``.
        """
        checks.nonnegative("delay samples", samples, "samples")
        if float(samples).is_integer():
            return TimingParams(servo_dt=self.servo_dt, delay_steps=int(samples))
        return TimingParams(servo_dt=self.servo_dt, computation_delay=samples * self.servo_dt)

    @property
    def delay_split(self) -> tuple[int, int]:
        """``(whole, switch)``: ``tau = (whole + switch / DELAY_SUBDIVISIONS) T``, the switch
        rounded to the grid (a whole-sample delay has ``switch = 0``, exactly)."""
        return split_delay(self.delay, self.servo_dt) if self.computation_delay is not None \
            else (self.delay_steps, 0)


#: Subdivisions of the servo period on which a fractional delay switches the held force:
#: ``2^23``, the finest binary subdivision of the friction kernel (``FRICTION_LEVELS - 1``
#: levels), about 60 ps at 2 kHz.
DELAY_SUBDIVISIONS = 1 << 23


def split_delay(delay: float, servo_dt: float) -> tuple[int, int]:
    """``(whole, switch)`` of a delay ``tau`` [s]: ``tau / T = whole + switch /
    DELAY_SUBDIVISIONS`` with ``0 <= switch < DELAY_SUBDIVISIONS``, the fraction rounded to
    the nearest grid point (one that rounds up to a whole period counts as the next whole
    sample)."""
    samples = delay / servo_dt
    whole = math.floor(samples)
    switch = round((samples - whole) * DELAY_SUBDIVISIONS)
    if switch >= DELAY_SUBDIVISIONS:
        whole, switch = whole + 1, 0
    return int(whole), int(switch)


#: PHANToM Premium 1.5 as a two-mass flexible device, as calibrated: the dataclass's defaults
#: (see the module docstring; the values are ``baselines/results/calibration.json``'s
#: ``chosen`` record).
PHANTOM = DeviceParams()
#: The PHANToM scenarios' servo loop: 2 kHz, the calibrated computation delay.
PHANTOM_TIMING = TimingParams(servo_dt=5.0e-4, delay_steps=CALIBRATED_DELAY_STEPS)

#: The PHANToM preset made rigid: one mass of the same apparent mass, same encoder, saturation
#: and friction; the control case that isolates the internal mode's role.
def rigid_counterpart(device: DeviceParams) -> DeviceParams:
    """The rigid control device of ``device``: its whole mass as one, its dampings to ground
    summed, the same encoder, saturation and friction, and no internal mode."""
    return dataclasses.replace(
        device, masses=(device.total_mass,), link_stiffnesses=(), link_dampings=(),
        ground_dampings=(sum(device.ground_dampings),),
    )


RIGID_PHANTOM = rigid_counterpart(PHANTOM)

#: Device presets by name (the envs' ``device`` argument).
DEVICES: dict[str, DeviceParams] = {"phantom": PHANTOM, "rigid": RIGID_PHANTOM}

#: The default operator: a moderate grip.
NOMINAL_HAND = HandParams()
#: A light, loose grip: little mass and damping, the hard case for stability.
LIGHT_HAND = HandParams(mass=0.1, stiffness=60.0, damping=0.6)
#: A firm grip: heavy and well damped.
FIRM_HAND = HandParams(mass=1.0, stiffness=600.0, damping=10.0)

#: Documented physiological ranges [low, high] for hand randomisation, per field of HandParams.
HAND_RANGES: dict[str, tuple[float, float]] = {
    "mass": (0.05, 2.0),
    "stiffness": (30.0, 1000.0),
    "damping": (0.5, 20.0),
}

