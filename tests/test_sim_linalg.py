"""The fixed-order linear algebra of the discretisation (:mod:`haptic_gym.sim.linalg`) against
SciPy's and NumPy's, and the records it feeds, bit for bit, under other BLAS kernels and other
NumPy CPU features (what another x86-64 CPU would choose)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.linalg import expm, matmul, solve
from haptic_gym.sim.params import PHANTOM, HandParams
from haptic_gym.sim.plant import continuous_matrices, zoh_discretize

ROOT = Path(__file__).resolve().parents[1]


def _augmented(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m, p = b.shape
    aug = np.zeros((m + p, m + p))
    aug[:m, :m], aug[:m, m:] = a, b
    return aug


@pytest.mark.parametrize(("servo_dt", "tolerance"), [(1e-5, 1e-15), (5e-4, 1e-15), (1e-3, 1e-14),
                                                     (2e-2, 1e-12)])
def test_the_plants_exponential_is_scipys_to_an_ulp(servo_dt: float, tolerance: float) -> None:
    # To an ulp or two of the largest entry at the servo periods the loops use; forty periods
    # at once (many squarings) to 1e-12.
    aug = _augmented(*continuous_matrices(PHANTOM, HandParams())) * servo_dt
    ours, scipys = expm(aug), scipy.linalg.expm(aug)
    assert np.max(np.abs(ours - scipys)) <= tolerance * np.max(np.abs(scipys))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 9), st.floats(1e-3, 8.0))
def test_the_exponential_of_any_small_matrix_is_scipys(seed: int, n: int, scale: float) -> None:
    a = np.random.default_rng(seed).normal(size=(n, n)) * scale
    ours, scipys = expm(a), scipy.linalg.expm(a)
    assert np.max(np.abs(ours - scipys)) <= 1e-11 * max(1.0, np.max(np.abs(scipys)))


def test_a_stack_of_exponentials_has_each_slices_bits() -> None:
    aug = _augmented(*continuous_matrices(PHANTOM, HandParams()))
    periods = np.array([1e-4, 5e-4, 3e-3])
    stacked = expm(aug * periods[:, None, None])
    for k, period in enumerate(periods):
        np.testing.assert_array_equal(stacked[k], expm(aug * period))
    a_d, _ = zoh_discretize(*continuous_matrices(PHANTOM, HandParams()), periods)
    np.testing.assert_array_equal(a_d[1], zoh_discretize(*continuous_matrices(
        PHANTOM, HandParams()), 5e-4)[0])


def test_the_exponential_of_a_known_matrix_and_bad_input() -> None:
    # A rotation: expm([[0, -w], [w, 0]] t) is the rotation by w t.
    angle = 0.7
    np.testing.assert_allclose(expm(np.array([[0.0, -angle], [angle, 0.0]])),
                               [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(expm(np.zeros((3, 3))), np.eye(3))
    with pytest.raises(ValueError, match="square"):
        expm(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        expm(np.array([[np.nan]]))


def test_the_solve_and_the_product_are_numpys() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(6, 6)), rng.normal(size=(6, 2))
    np.testing.assert_allclose(solve(a, b), np.linalg.solve(a, b), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(matmul(a, b), a @ b, rtol=1e-14, atol=1e-14)
    with pytest.raises(ValueError, match="singular"):
        solve(np.zeros((2, 2)), np.ones((2, 1)))


# What feeds the records: the discrete plant, a rollout's unquantised states and every metric
# of its episode (the mode excitation among them), and a few scored episodes' records.
_RECORDS = """
import hashlib, json, sys
import numpy as np
import haptic_gym
from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
from haptic_gym.controllers.policies import ConstantPolicy
from haptic_gym.sim.params import PHANTOM
from haptic_gym.sim.plant import continuous_matrices, zoh_discretize
from haptic_gym.tasks.contact.metrics import episode_metrics
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import make_scenario

digest = lambda a: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
out = {"zoh": digest(np.concatenate([m.ravel() for m in zoh_discretize(
    *continuous_matrices(PHANTOM, None), 5e-4)]))}
scenarios = [make_scenario("wall-contact"), make_scenario("wall-contact", wall_stiffness=9000.0)]
run = rollout(scenarios, pc="model")
out["plant"] = digest(run["plant"])
out["metrics"] = episode_metrics(run, scenarios)
records = evaluate_policy("constant", env_kwargs_for("HapticGym/Randomized-v0", "test"),
                          lambda env: ConstantPolicy(-0.4), [0, 1, 2], "randomized")
out["scored"] = [{k: v for k, v in r.items() if isinstance(v, (int, float, str, bool))}
                 for r in records]
print(json.dumps(out, sort_keys=True))
"""


def _records(**env: str) -> str:
    result = subprocess.run([sys.executable, "-c", _RECORDS], capture_output=True, text=True,
                            cwd=ROOT, env={**os.environ, **env}, timeout=600, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout.strip().splitlines()[-1]


def test_the_records_are_the_same_under_other_blas_kernels_and_cpu_features() -> None:
    # OpenBLAS's kernels for another CPU (Prescott: SSE3 only) and NumPy's baseline paths
    # (no AVX2/FMA3): what a machine of another kind would choose. Before the fixed-order
    # exponential, the plant and the mode excitation differed here in their last bits.
    here = _records()
    assert json.loads(here)["scored"], "no episode scored"
    assert _records(OPENBLAS_CORETYPE="Prescott") == here
    assert _records(NPY_DISABLE_CPU_FEATURES="X86_V3") == here
