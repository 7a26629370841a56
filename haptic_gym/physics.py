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

Everything is batched: states are shaped ``(num_envs, state_dim)`` and the discrete matrices
``(num_envs, state_dim, state_dim)`` or, when every env shares them, ``(state_dim, state_dim)``.
The product is written as an explicit, fixed-order sum of element-wise terms, so a batch of N and N
batches of one give bit-identical trajectories (a BLAS matrix product would not promise that).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from haptic_gym.backend import SCALAR
from haptic_gym.params import DeviceParams, HandParams

__all__ = [
    "LinearPlant",
    "continuous_matrices",
    "flexible_plant",
    "internal_mode_frequency",
    "kinematic_probe",
    "mechanical_energy",
    "mode_frequencies",
    "quantize",
    "zoh_discretize",
]

#: Input columns of every plant: actuator force [N], intention velocity [m/s].
INPUT_FORCE, INPUT_INTENT_VELOCITY = 0, 1

_rint = SCALAR.rint  # the encoder's rounding on the float path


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
    masses = np.array(device.masses, dtype=float)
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
        masses[-1] += hand.mass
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


def zoh_discretize(a: np.ndarray, b: np.ndarray, servo_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation via the augmented matrix exponential.

    ``[[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] * servo_dt)``.
    """
    m, p = b.shape
    aug = np.zeros((m + p, m + p))
    aug[:m, :m] = a
    aug[:m, m:] = b
    phi = scipy.linalg.expm(aug * servo_dt)
    return phi[:m, :m].copy(), phi[:m, m:].copy()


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


def quantize(position: np.ndarray | float, resolution: float) -> np.ndarray | float:
    """Encoder reading: position rounded to the nearest multiple of ``resolution`` [m].

    A resolution of 0 is an ideal encoder. Takes an array or one Python float
    (:mod:`haptic_gym.backend`).
    """
    if type(position) is float:
        return resolution * _rint(position / resolution) if resolution > 0.0 else position
    if resolution <= 0.0:
        return np.asarray(position, dtype=float).copy()
    return resolution * np.rint(np.asarray(position, dtype=float) / resolution)


def _columns(matrix: np.ndarray, j: int) -> np.ndarray:
    """Column ``j`` of a shared ``(m, k)`` or per-env ``(num_envs, m, k)`` matrix, as ``(m, 1)``
    or ``(m, num_envs)``."""
    column = matrix[..., j]
    return column[:, None] if column.ndim == 1 else column.T


@functools.cache
def _unrolled_matvec(m: int) -> Callable[..., list[float]]:
    """``A_d z + B_d [f, v_h]`` for one env of state size ``m`` on Python floats, written out.

    Generated once per ``m``: a Python loop over 35 products costs three times as much. Each row
    is summed left to right, column 0 first, then the two inputs: exactly the order of the
    batched :meth:`LinearPlant.step`, so both give the same bits.
    """
    names = ", ".join(f"z{j}" for j in range(m))
    rows = [" + ".join([f"a[{i * m + j}] * z{j}" for j in range(m)]
                       + [f"b[{2 * i}] * f", f"b[{2 * i + 1}] * w"]) for i in range(m)]
    source = (f"def matvec(a, b, z, f, w):\n    {names}, = z\n"
              f"    return [{', '.join(rows)}]\n")
    namespace: dict[str, Callable[..., list[float]]] = {}
    exec(source, namespace)  # the source is built from integers only
    return namespace["matvec"]


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """A sampled linear plant, batched: the object the servo loop steps.

    Attributes:
        ad: discrete state matrix, ``(m, m)`` shared or ``(num_envs, m, m)`` per env.
        bd: discrete input matrix for ``u = [f_a, v_h]``, ``(m, 2)`` or ``(num_envs, m, 2)``.
        actuator_index: state column of the actuator position (what the encoder reads).
        gripper_index: state column of the gripper position.
        num_masses: lumped device masses (0 for a kinematic probe).
    """

    ad: np.ndarray
    bd: np.ndarray
    actuator_index: int
    gripper_index: int
    num_masses: int

    @property
    def state_dim(self) -> int:
        """Length of the plant state vector."""
        return len(self.bd) // 2 if isinstance(self.bd, tuple) else int(self.ad.shape[-1])

    def step(self, z: np.ndarray | list[float], force: np.ndarray | float,
             intent_velocity: np.ndarray | float) -> np.ndarray | list[float]:
        """One exact servo period: ``z(k+1) = A_d z(k) + B_d [f_a(k), v_h(k)]``.

        Args:
            z: states ``(num_envs, m)``; or one env's state as a list of floats, with ``ad`` and
                ``bd`` as row-major tuples (:meth:`single`).
            force: held actuator force over the period [N], ``(num_envs,)`` or a float.
            intent_velocity: held intention velocity over the period [m/s], likewise.
        """
        ad, bd = self.ad, self.bd
        # Fixed-order accumulation, column 0 first, then the inputs: identical bits for any
        # batch size and for the float path.
        if type(z) is list:
            return _unrolled_matvec(len(z))(ad, bd, z, force, intent_velocity)
        # Accumulated as (m, num_envs) blocks, returned as its (num_envs, m) transpose: every
        # operand row is then contiguous when ad is laid out (column, row, env), as the env core
        # lays it out, and the next step's state columns z[:, j] are contiguous too.
        out = _columns(ad, 0) * z[:, 0]
        product = np.empty_like(out)
        for j in range(1, z.shape[1]):
            out += np.multiply(_columns(ad, j), z[:, j], out=product)
        out += np.multiply(_columns(bd, INPUT_FORCE), force, out=product)
        out += np.multiply(_columns(bd, INPUT_INTENT_VELOCITY), intent_velocity, out=product)
        return out.T

    def single(self, env: int = 0) -> LinearPlant:
        """Env ``env``'s plant for the float path: ``ad``, ``bd`` as row-major tuples of
        floats."""
        ad = self.ad if self.ad.ndim == 2 else self.ad[env]
        bd = self.bd if self.bd.ndim == 2 else self.bd[env]
        return dataclasses.replace(self, ad=tuple(ad.ravel().tolist()),
                                   bd=tuple(bd.ravel().tolist()))


def flexible_plant(
    devices: DeviceParams | list[DeviceParams],
    hands: HandParams | list[HandParams | None] | None,
    servo_dt: float,
) -> LinearPlant:
    """Discretise the device-hand plant, once per parameter set.

    Args:
        devices: one device for every env, or one per env.
        hands: one hand for every env, or one per env (``None``: free gripper).
        servo_dt: servo period [s].
    """
    if servo_dt <= 0 or not np.isfinite(servo_dt):
        raise ValueError(f"servo_dt must be a positive finite period in seconds, got {servo_dt!r}")
    shared = isinstance(devices, DeviceParams) and not isinstance(hands, list)
    if shared:
        ad, bd = zoh_discretize(*continuous_matrices(devices, hands), servo_dt)
        n = devices.num_masses
    else:
        dev_list = devices if isinstance(devices, list) else None
        hand_list = hands if isinstance(hands, list) else None
        count = len(dev_list) if dev_list is not None else len(hand_list)  # type: ignore[arg-type]
        dev_list = dev_list or [devices] * count  # type: ignore[list-item]
        hand_list = hand_list if hand_list is not None else [hands] * count
        if len(dev_list) != len(hand_list):
            raise ValueError(
                f"got {len(dev_list)} devices but {len(hand_list)} hands; give one per env"
            )
        sizes = {d.num_masses for d in dev_list}
        if len(sizes) != 1:
            raise ValueError("all envs of one batch must have the same number of device masses")
        n = sizes.pop()
        pairs = [zoh_discretize(*continuous_matrices(d, h), servo_dt)
                 for d, h in zip(dev_list, hand_list, strict=True)]
        ad = np.stack([p[0] for p in pairs])
        bd = np.stack([p[1] for p in pairs])
    return LinearPlant(
        ad=ad, bd=bd, actuator_index=0, gripper_index=n - 1,
        num_masses=n,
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
