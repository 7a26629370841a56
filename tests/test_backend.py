"""The float path of the one transition function gives the batch's bits (haptic_gym.backend)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.backend import NUMPY, SCALAR, ops_for
from haptic_gym.physics import quantize
from haptic_gym.scenarios import batch_config, make_scenario, randomize
from haptic_gym.servo import initial_state, sense, step
from haptic_gym.task import action_to_damping, signed_log

# Values where float and array semantics could part: signed zeros, ties, specials, extremes.
SPECIAL = st.sampled_from([0.0, -0.0, 0.5, -0.5, 1.5, 2.5, -2.5, 1e308, -1e308, 5e-324,
                           float("inf"), float("-inf"), float("nan")])
FLOATS = st.one_of(SPECIAL, st.floats(allow_nan=True, allow_infinity=True))


def _bits(value: float) -> bytes:
    return np.float64(value).tobytes()


def _same(scalar_value: float, array_value: np.ndarray) -> bool:
    return _bits(scalar_value) == np.asarray(array_value, dtype=float).reshape(-1)[0].tobytes() \
        or (np.isnan(scalar_value) and bool(np.isnan(array_value).all()))


@settings(max_examples=400, deadline=None)
@given(a=FLOATS, b=FLOATS, c=FLOATS)
def test_scalar_ops_match_numpy_bit_for_bit(a: float, b: float, c: float) -> None:
    arr = [np.array([x]) for x in (a, b, c)]
    assert _same(SCALAR.where(a < b, a, c), NUMPY.where(arr[0] < arr[1], arr[0], arr[2]))
    assert _same(SCALAR.maximum(a, b), NUMPY.maximum(arr[0], arr[1]))
    assert _same(SCALAR.rint(a), NUMPY.rint(arr[0]))
    low, high = min(abs(b), abs(c)), max(abs(b), abs(c))
    if not (np.isnan(low) or np.isnan(high)):
        assert _same(SCALAR.clip(a, -high, high), NUMPY.clip(arr[0], -high, high))
        assert _same(SCALAR.clip(a, low, high), NUMPY.clip(arr[0], low, high))


@settings(max_examples=300, deadline=None)
@given(energy=st.one_of(SPECIAL, st.floats(-1e3, 1e3)),
       position=st.floats(-0.1, 0.1), action=st.floats(-1.0, 1.0))
def test_float_path_helpers_match_their_array_versions(energy: float, position: float,
                                                       action: float) -> None:
    with np.errstate(over="ignore"):  # 1e308 J / 1e-4 J overflows on both paths alike
        assert _same(signed_log(energy), signed_log(np.array([energy])))
        block = np.array([[energy, -energy]])
        signed_log(block, out=block)  # in place, as the vector env's observation uses it
        assert _same(block[0, 0], signed_log(np.array([energy])))
    assert _same(quantize(position, 3e-5), quantize(np.array([position]), 3e-5))
    assert _same(action_to_damping(action, 1000.0), action_to_damping(np.array([action]), 1000.0))


def test_ops_are_chosen_by_type() -> None:
    assert ops_for(1.0) is SCALAR
    assert ops_for(np.zeros(3)) is NUMPY
    assert ops_for(np.float64(1.0)) is NUMPY  # a NumPy scalar stays on the array path


def _scenarios(name: str, count: int, **replace_timing: int) -> list:
    rng = np.random.default_rng(5)
    base = make_scenario(name)
    if replace_timing:
        base = dataclasses.replace(base, timing=dataclasses.replace(base.timing, **replace_timing))
    if base.kinematic:
        return [base] * count
    scenarios = []
    for _ in range(count):
        s = randomize(base, rng)
        # Coulomb friction exercises the stick-slip kernel on both number types.
        scenarios.append(dataclasses.replace(s, device=dataclasses.replace(
            s.device, coulomb_friction=float(rng.uniform(0.0, 0.05)))))
    return scenarios


@pytest.mark.parametrize("name", ["wall-contact", "nonlinear-wall", "resetting",
                                  "active-display", "active-wall"])
@pytest.mark.parametrize("pc", ["none", "zero", "model", "model-free", "coupling", "pc-limited"])
def test_float_path_tick_is_bit_identical_to_the_batch(name: str, pc: str) -> None:
    # Every VE, every PC law, one sample of computation delay, a random learned damping.
    scenarios = _scenarios(name, 3, delay_steps=1)
    config = batch_config(scenarios, pc=pc)
    z0 = np.stack([s.initial_plant_state() for s in scenarios])
    batch = initial_state(config, z0)
    singles = [(config.single(i), batch.single(i)) for i in range(len(scenarios))]
    rng = np.random.default_rng(0)
    dt = config.servo_dt
    intents = np.stack([s.intent_positions() for s in scenarios])
    steps = min(3000, intents.shape[1] - 1)
    contact, pc_acted = False, False
    for k in range(steps):
        velocity = (intents[:, k + 1] - intents[:, k]) / dt
        damping = rng.uniform(0.0, 30.0, len(scenarios))
        batch, record = step(config, batch, velocity, damping)
        for i, (cfg_i, state_i) in enumerate(singles):
            state_i, record_i = step(cfg_i, state_i, float(velocity[i]), float(damping[i]))
            singles[i] = (cfg_i, state_i)
            assert np.array(state_i.plant).tobytes() == batch.plant[i].tobytes(), (k, i)
            for key in ("pc_force", "applied_force", "observed_energy", "model_reference",
                        "model_free_reference"):
                assert _bits(record_i[key]) == record[key][i].tobytes(), (key, k, i)
        contact |= bool(np.any(record["in_contact"]))
        pc_acted |= bool(np.any(record["pc_force"] != 0.0))
    # The comparison saw the loop at work: contact and PC force.
    assert contact and pc_acted
    assert np.all(np.isfinite(sense(config, batch).observed_energy))


def test_ops_records_pickle_as_themselves() -> None:
    import copy
    import pickle

    for ops in (SCALAR, NUMPY):
        assert pickle.loads(pickle.dumps(ops)) is ops
        assert copy.deepcopy(ops) is ops
