"""The physics role: the flexible device held by a hand, sampled exactly.

Continuous plant (paper, Fig. 5), for a chain of ``n`` masses ``m_i`` at positions ``x_i``::

    m_0 x_0'' = f_a - c_0 x_0' - k_0 (x_0 - x_1) - b_0 (x_0' - x_1')
    m_i x_i'' = ... links to both neighbours ... - c_i x_i'
    (m_n-1 + m_h) x_n-1'' = ... + k_h (x_h - x_n-1) + b_h (x_h' - x_n-1')
    x_h' = v_h

with ``f_a`` the actuator force on mass 0 (where the encoder reads), ``k_i, b_i`` the link spring
and damper, ``c_i`` the damping to ground, and the hand (mass ``m_h`` gripping the last mass, arm
stiffness ``k_h`` and damping ``b_h``) pulled towards the intention point ``x_h`` whose velocity
``v_h`` the scenario prescribes.

Sampling model: between two samples the plant is linear and both inputs ``u = [f_a, v_h]`` are held
(the actuator by the DAC's zero-order hold, the intention as a straight segment between the
intention positions at the two samples). The one-period step is therefore exact::

    z(k+1) = A_d z(k) + B_d u(k),   [[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] * servo_dt)

with state ``z = [x_0..x_n-1, x_0'..x_n-1', x_h]``. No Euler sub-stepping anywhere.

The servo tick (:mod:`haptic_gym.sim.tick`) steps one env at a time with the compiled
:func:`transition_step`, the batch being a loop over envs: a batch of N and N batches of one run
the same function on the same numbers and give the same bits. The product is a fixed-order sum
(a BLAS matrix product would not promise that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym import checks
from haptic_gym.sim.linalg import expm, matmul
from haptic_gym.sim.params import DeviceParams, HandParams

__all__ = [
    "LinearPlant",
    "chain_length",
    "clip_symmetric",
    "continuous_matrices",
    "flexible_plant",
    "internal_mode_frequency",
    "kinematic_probe",
    "mechanical_energy",
    "mode_frequencies",
    "mode_kinetic_energy",
    "moving_masses",
    "quantize",
    "split_force_columns",
    "split_transition_step",
    "transition_step",
    "zoh_discretize",
]

_SMALLEST_FLOAT = 5e-324  # the smallest positive (subnormal) double

#: Input columns of every plant: actuator force [N], intention velocity [m/s].
INPUT_FORCE, INPUT_INTENT_VELOCITY = 0, 1


def moving_masses(device: DeviceParams, hand: HandParams | None) -> np.ndarray:
    """The masses of the chain's bodies [kg]: the device's, the hand's mass riding on the last
    (the gripper; on a one-mass device that is the actuator itself)."""
    masses = np.array(device.masses, dtype=float)
    if hand is not None:
        masses[-1] += hand.mass
    return masses


def continuous_matrices(
    device: DeviceParams, hand: HandParams | None
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``z' = A z + B u`` of the device (and hand, if given).

    Args:
        device: the flexible device.
        hand: the operator's hand; ``None`` leaves the gripper free (no hand mass, no arm).

    Returns:
        ``A`` of shape ``(2n+1, 2n+1)`` and ``B`` of shape ``(2n+1, 2)`` for the state
        ``[x_0..x_n-1, v_0..v_n-1, x_h]`` and the input ``[f_a, v_h]``.
    """
    n = device.num_masses
    masses = moving_masses(device, hand)
    stiffness = np.zeros((n, n))
    damping = np.diag(np.array(device.ground_dampings, dtype=float))
    for i, (k, b) in enumerate(zip(device.link_stiffnesses, device.link_dampings, strict=False)):
        for mat, c in ((stiffness, k), (damping, b)):
            mat[i, i] += c
            mat[i + 1, i + 1] += c
            mat[i, i + 1] -= c
            mat[i + 1, i] -= c
    m = 2 * n + 1
    a = np.zeros((m, m))
    b = np.zeros((m, 2))
    if hand is not None:
        stiffness[-1, -1] += hand.stiffness
        damping[-1, -1] += hand.damping
        # Arm pulls the gripper towards the intention point x_h (state) moving at v_h (input).
        a[n + n - 1, 2 * n] = hand.stiffness / masses[-1]
        b[n + n - 1, INPUT_INTENT_VELOCITY] = hand.damping / masses[-1]
    inv_m = 1.0 / masses
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, :n] = -stiffness * inv_m[:, None]
    a[n : 2 * n, n : 2 * n] = -damping * inv_m[:, None]
    b[n, INPUT_FORCE] = inv_m[0]
    b[2 * n, INPUT_INTENT_VELOCITY] = 1.0
    return a, b


def zoh_discretize(a: np.ndarray, b: np.ndarray,
                   servo_dt: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation via the augmented matrix exponential.

    ``[[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] * servo_dt)``.

    Args:
        a, b: the continuous ``A`` ``(m, m)`` and ``B`` ``(m, p)``.
        servo_dt: the period [s], or an array of periods: then ``A_d`` ``(k, m, m)`` and
            ``B_d`` ``(k, m, p)``, one per period, from one stacked ``expm`` (each slice has
            the bits of its own call, many times faster than a loop of calls).

    The exponential is :func:`haptic_gym.sim.linalg.expm`: compiled loops in a fixed order,
    no BLAS, so the same matrices give the same bits on every x86-64 CPU (BLAS kernels are
    chosen per CPU and sum in their own orders), and no thread pool is woken for matrices this
    small (on a loaded machine that cost an episode start hundreds of milliseconds).
    """
    m, p = b.shape
    aug = np.zeros((m + p, m + p))
    aug[:m, :m] = a
    aug[:m, m:] = b
    periods = np.asarray(servo_dt, dtype=float)
    phi = expm(aug * periods[..., None, None])
    return phi[..., :m, :m].copy(), phi[..., :m, m:].copy()


def mode_frequencies(device: DeviceParams, hand: HandParams | None = None) -> np.ndarray:
    """Natural frequencies [Hz] of the oscillatory modes, ascending, from the eigenvalues of A.

    The intention point is held fixed (it is an input, not a mode). For a complex pair
    ``lambda = -zeta w +- j w sqrt(1 - zeta^2)`` the natural frequency ``|lambda| / 2 pi`` is
    reported.
    """
    a, _ = continuous_matrices(device, hand)
    n = device.num_masses
    eig = np.linalg.eigvals(a[: 2 * n, : 2 * n])
    osc = eig[eig.imag > 1e-9]
    return np.sort(np.abs(osc)) / (2.0 * np.pi)


def internal_mode_frequency(device: DeviceParams, hand: HandParams | None = None) -> float:
    """The device's internal (flexible) mode [Hz]: the highest oscillatory natural frequency.

    This is the ~200 Hz mode of the paper's Figs. 4-5. With a single-mass device there is none
    and ``nan`` is returned.
    """
    freqs = mode_frequencies(device, hand)
    if device.num_masses < 2 or freqs.size == 0:
        return float("nan")
    return float(freqs[-1])


def mechanical_energy(
    z: np.ndarray, device: DeviceParams, hand: HandParams | None
) -> np.ndarray:
    """Kinetic plus elastic energy of device, hand and arm spring [J], batched over ``z``."""
    n = device.num_masses
    z = np.atleast_2d(z)
    x, v = z[:, :n], z[:, n : 2 * n]
    masses = np.array(device.masses, dtype=float)
    if hand is not None:
        masses[-1] += hand.mass
    energy = 0.5 * (masses * v * v).sum(axis=1)
    for i, k in enumerate(device.link_stiffnesses):
        energy = energy + 0.5 * k * (x[:, i] - x[:, i + 1]) ** 2
    if hand is not None:
        energy = energy + 0.5 * hand.stiffness * (x[:, n - 1] - z[:, 2 * n]) ** 2
    return energy


@numba.vectorize(cache=True)
def quantize(position: float, resolution: float) -> float:
    """Encoder reading: ``x = q rint(x_true / q)``, the position rounded (half to even) to the
    nearest multiple of the resolution ``q`` [m]; ``q = 0`` is an ideal encoder.

    A NumPy ufunc: element-wise on arrays, and called per env inside the compiled tick.
    """
    ideal = not resolution > 0.0
    # No branch around the division: the compiler evaluates it speculatively, and x / 0 for the
    # ideal encoder would raise NumPy's divide-by-zero warning. Any positive resolution is at
    # least the smallest float, so the divisor is the resolution itself wherever it is used.
    counts = np.rint((0.0 if ideal else position) / max(resolution, _SMALLEST_FLOAT))
    return position if ideal else resolution * counts


@numba.vectorize(cache=True)
def mode_kinetic_energy(reduced_mass: float, actuator_velocity: float,
                        gripper_velocity: float) -> float:
    """Kinetic energy of the internal mode, ``mu (v_0 - v_1)^2 / 2`` [J], with ``mu`` the reduced
    mass ``m_0 m_1 / (m_0 + m_1)`` of the link's two ends [kg] (0 for a rigid device)."""
    relative = actuator_velocity - gripper_velocity
    return 0.5 * reduced_mass * relative * relative


@numba.njit(cache=True)
def clip_symmetric(value: float, limit: float) -> float:
    """``clip(value, -limit, limit)``; NaN passes through, as with ``np.clip``. The one clip of
    the tick: actuator saturation, the PC bounds, the observation's range."""
    if value != value:
        return value
    return min(max(value, -limit), limit)


@numba.njit(cache=True)
def transition_step(transition: np.ndarray, z: np.ndarray, force: float,
                    intent_velocity: float, out: np.ndarray) -> None:
    """One exact servo period of one env: ``z(k+1) = A_d z(k) + B_d [f_a(k), v_h(k)]``.

    Args:
        transition: ``[A_d | B_d]``, ``(m, m + 2)``.
        z: the state ``(m,)``.
        force: held actuator force ``f_a`` over the period [N].
        intent_velocity: held intention velocity ``v_h`` [m/s].
        out: ``(m,)``, receives ``z(k+1)`` (may not be ``z``).

    Each row is summed left to right, column 0 first, then the two inputs: a fixed order, so
    every caller gets the same bits for the same numbers.
    """
    m = z.shape[0]
    for i in range(m):
        acc = transition[i, 0] * z[0]
        for j in range(1, m):
            acc += transition[i, j] * z[j]
        acc += transition[i, m] * force
        acc += transition[i, m + 1] * intent_velocity
        out[i] = acc


@numba.njit(cache=True)
def split_transition_step(transition: np.ndarray, previous_force_column: np.ndarray,
                          z: np.ndarray, force_previous: float, force: float,
                          intent_velocity: float, out: np.ndarray) -> None:
    """One exact servo period of one env whose held force switches within it (a fractional
    delay): ``z(k+1) = A_d z(k) + Gamma_new f_new + Gamma_prev f_prev + B_v v_h``, with
    ``transition = [A_d | Gamma_new | B_v]`` and ``previous_force_column = Gamma_prev``
    (:func:`split_force_columns`); summed in :func:`transition_step`'s order, the previous
    force's term after the new one's."""
    m = z.shape[0]
    for i in range(m):
        acc = transition[i, 0] * z[0]
        for j in range(1, m):
            acc += transition[i, j] * z[j]
        acc += transition[i, m] * force
        acc += previous_force_column[i] * force_previous
        acc += transition[i, m + 1] * intent_velocity
        out[i] = acc


@numba.njit(cache=True)
def _transition_batch(transitions: np.ndarray, z: np.ndarray, force: np.ndarray,
                      intent_velocity: np.ndarray, out: np.ndarray) -> None:
    for env in range(z.shape[0]):
        transition_step(transitions[env], z[env], force[env], intent_velocity[env], out[env])


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """A sampled linear plant, batched: the object the servo loop steps.

    Attributes:
        ad: discrete state matrix, ``(m, m)`` shared or ``(num_envs, m, m)`` per env.
        bd: discrete input matrix for ``u = [f_a, v_h]``, ``(m, 2)`` or ``(num_envs, m, 2)``.
        actuator_index: state column of the actuator position (what the encoder reads).
        gripper_index: state column of the gripper position.
        num_masses: lumped device masses (0 for a kinematic probe).
        split_force: with a fractional computation delay, the force's two input columns
            ``[Gamma_prev, Gamma_new]``, ``(m, 2)`` or ``(num_envs, m, 2)``: the actuator force
            is ``f_prev`` over the period's first ``phi dT`` and ``f_new`` over the rest, so
            ``z(k+1) = A_d z(k) + Gamma_prev f_prev + Gamma_new f_new + B_v v_h``
            (:func:`split_force_columns`); ``None`` for a whole-sample delay.
        delay_fraction: the ``phi`` of ``split_force`` (0 without).
    """

    ad: np.ndarray
    bd: np.ndarray
    actuator_index: int
    gripper_index: int
    num_masses: int
    split_force: np.ndarray | None = None
    delay_fraction: float = 0.0

    @property
    def state_dim(self) -> int:
        """Length of the plant state vector."""
        return int(self.ad.shape[-1])

    def transitions(self, num_envs: int) -> np.ndarray:
        """``[A_d | B_d]`` of every env, ``(num_envs, m, m + 2)``."""
        both = np.concatenate([self.ad, self.bd], axis=-1)
        return np.ascontiguousarray(np.broadcast_to(both, (num_envs, *both.shape[-2:])))

    def step(self, z: np.ndarray, force: np.ndarray | float,
             intent_velocity: np.ndarray | float) -> np.ndarray:
        """One exact servo period of every env (:func:`transition_step`).

        Args:
            z: states ``(num_envs, m)``.
            force: held actuator force over the period [N], ``(num_envs,)`` or a float.
            intent_velocity: held intention velocity over the period [m/s], likewise.

        Returns:
            ``z(k+1)``, ``(num_envs, m)``.
        """
        states = np.ascontiguousarray(z, dtype=float)
        n = states.shape[0]
        out = np.empty_like(states)
        _transition_batch(self.transitions(n), states,
                          np.ascontiguousarray(np.broadcast_to(force, (n,)), dtype=float),
                          np.ascontiguousarray(np.broadcast_to(intent_velocity, (n,)),
                                               dtype=float), out)
        return out


def chain_length(devices: list[DeviceParams]) -> int:
    """The number of device masses every env of a batch shares.

    Raises:
        ValueError: when the devices' chains differ in length (one compiled plant step holds
            one state size).
    """
    sizes = {d.num_masses for d in devices}
    if len(sizes) != 1:
        raise ValueError("all envs of one batch must have the same number of device masses")
    return sizes.pop()


def split_force_columns(a: np.ndarray, b: np.ndarray, servo_dt: float,
                        fraction: float) -> np.ndarray:
    """The force's input columns over a period whose held force switches at ``phi dT``
    (the modified z-transform of a fractional delay), ``(m, 2)``: ``Gamma_prev = Phi(dT -
    h) Gamma(h)`` for the previous force, held over ``[0, h)`` with ``h = phi dT``, and
    ``Gamma_new = Gamma(dT - h)`` for the new one over ``[h, dT)``, with ``Phi(t) = e^(A t)``
    and ``Gamma(t) = integral_0^t e^(A s) ds B_f`` (each exact, :func:`zoh_discretize`).
    ``Gamma_prev + Gamma_new`` is the one-period ``B_f``.

    Raises:
        ValueError: unless ``0 < phi < 1``.
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"a split period needs 0 < fraction < 1, got {fraction!r}")
    head = fraction * servo_dt
    _, b_head = zoh_discretize(a, b, head)
    ad_tail, b_tail = zoh_discretize(a, b, servo_dt - head)
    gamma_prev = matmul(ad_tail, b_head[:, INPUT_FORCE:INPUT_FORCE + 1])[:, 0]
    return np.stack([gamma_prev, b_tail[:, INPUT_FORCE]], axis=-1)


def flexible_plant(
    devices: DeviceParams | list[DeviceParams],
    hands: HandParams | list[HandParams | None] | None,
    servo_dt: float,
    delay_fraction: float = 0.0,
) -> LinearPlant:
    """Discretise the device-hand plant, once per parameter set.

    Args:
        devices: one device for every env, or one per env.
        hands: one hand for every env, or one per env (``None``: free gripper).
        servo_dt: servo period [s].
        delay_fraction: ``phi`` in ``[0, 1)``, where within each period the held force switches
            (a fractional computation delay, ``tau mod dT = phi dT``); 0 for a whole-sample
            delay (then no split columns).

    Raises:
        ValueError: on a non-positive period, unequal numbers of devices and hands, an empty
            batch, or chains of different lengths.
    """
    checks.positive("servo_dt", servo_dt, "s")
    shared = isinstance(devices, DeviceParams) and not isinstance(hands, list)
    split = None
    if shared:
        continuous = continuous_matrices(devices, hands)
        ad, bd = zoh_discretize(*continuous, servo_dt)
        if delay_fraction > 0.0:
            split = split_force_columns(*continuous, servo_dt, delay_fraction)
        n = devices.num_masses
    else:
        dev_list = devices if isinstance(devices, list) else None
        hand_list = hands if isinstance(hands, list) else None
        count = len(dev_list) if dev_list is not None else len(hand_list)  # type: ignore[arg-type]
        if count == 0:
            raise ValueError("a batch of plants needs at least one env: got no devices or hands")
        dev_list = dev_list or [devices] * count  # type: ignore[list-item]
        hand_list = hand_list if hand_list is not None else [hands] * count
        if len(dev_list) != len(hand_list):
            raise ValueError(
                f"got {len(dev_list)} devices but {len(hand_list)} hands; give one per env"
            )
        n = chain_length(dev_list)
        models = [continuous_matrices(d, h) for d, h in zip(dev_list, hand_list, strict=True)]
        pairs = [zoh_discretize(*model, servo_dt) for model in models]
        ad = np.stack([p[0] for p in pairs])
        bd = np.stack([p[1] for p in pairs])
        if delay_fraction > 0.0:
            split = np.stack([split_force_columns(*model, servo_dt, delay_fraction)
                              for model in models])
    return LinearPlant(
        ad=ad, bd=bd, actuator_index=0, gripper_index=n - 1,
        num_masses=n, split_force=split, delay_fraction=delay_fraction if split is not None
        else 0.0,
    )


def kinematic_probe(servo_dt: float) -> LinearPlant:
    """An ideal point whose position is the intention itself: the VE force has no effect.

    Used for the paper's Fig. 7 simulation, where a point following a prescribed velocity probes
    the wall. State ``[x]``; ``x(k+1) = x(k) + servo_dt * v_h(k)``, exact for a held ``v_h``.
    """
    ad = np.ones((1, 1))
    bd = np.array([[0.0, servo_dt]])
    return LinearPlant(ad=ad, bd=bd, actuator_index=0, gripper_index=0,
                       num_masses=0)


# copy_into and fill moved to haptic_gym.sim.records (the compiler's plumbing); the old names still
# resolve, with a DeprecationWarning.
