"""An episode start's small linear algebra runs on one BLAS thread, and only while it runs:
nothing is set at import and every library's thread count is restored afterwards."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_info

from haptic_gym.sim import plant
from haptic_gym.sim.params import PHANTOM
from haptic_gym.sim.plant import continuous_matrices, zoh_discretize


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_the_discretisation_runs_on_one_blas_thread_and_restores_the_count(monkeypatch) -> None:
    seen: list[list[int]] = []
    real_expm = scipy.linalg.expm

    def expm(matrix):
        seen.append(_blas_threads())
        return real_expm(matrix)

    before = _blas_threads()
    monkeypatch.setattr(plant.scipy.linalg, "expm", expm)
    a_d, b_d = zoh_discretize(*continuous_matrices(PHANTOM, None), 5e-4)
    assert seen and all(count == 1 for count in seen[0])  # every BLAS library, one thread
    assert _blas_threads() == before  # and as it was afterwards
    # The same numbers as a direct call's (one thread changes no bit of these products).
    monkeypatch.undo()
    a, b = continuous_matrices(PHANTOM, None)
    m, p = b.shape
    aug = np.zeros((m + p, m + p))
    aug[:m, :m], aug[:m, m:] = a, b
    direct = real_expm(aug * 5e-4)
    np.testing.assert_array_equal(a_d, direct[:m, :m])
    np.testing.assert_array_equal(b_d, direct[:m, m:])


def test_importing_and_making_an_env_sets_nothing_global() -> None:
    code = (
        "import threadpoolctl, numpy, scipy.linalg\n"
        "before = [l['num_threads'] for l in threadpoolctl.threadpool_info()]\n"
        "import haptic_gym, haptic_gym._blas as b\n"
        "assert b._controller is None, 'a BLAS controller made at import'\n"
        "import gymnasium as gym\n"
        "env = gym.make('HapticGym/Randomized-v0'); env.reset(seed=0)\n"
        "after = [l['num_threads'] for l in threadpoolctl.threadpool_info()]\n"
        "assert after == before, (before, after)\n"
        "print('ok')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
