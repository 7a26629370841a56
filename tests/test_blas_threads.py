"""An episode start's small linear algebra goes through no BLAS and no thread pool: the
discretisation is :mod:`haptic_gym.sim.linalg`'s compiled loops, and nothing is set at import."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_info

from haptic_gym.sim.params import PHANTOM
from haptic_gym.sim.plant import continuous_matrices, zoh_discretize


def test_the_discretisation_calls_no_blas(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the discretisation called SciPy's (BLAS) expm")

    before = [lib["num_threads"] for lib in threadpool_info()]
    monkeypatch.setattr(scipy.linalg, "expm", refuse)
    monkeypatch.setattr(np, "dot", refuse)
    a_d, b_d = zoh_discretize(*continuous_matrices(PHANTOM, None), 5e-4)
    assert np.isfinite(a_d).all() and np.isfinite(b_d).all()
    assert [lib["num_threads"] for lib in threadpool_info()] == before


def test_importing_and_making_an_env_sets_nothing_global() -> None:
    code = (
        "import threadpoolctl, numpy, scipy.linalg\n"
        "before = [l['num_threads'] for l in threadpoolctl.threadpool_info()]\n"
        "import haptic_gym\n"
        "import gymnasium as gym\n"
        "env = gym.make('HapticGym/Randomized-v0'); env.reset(seed=0)\n"
        "after = [l['num_threads'] for l in threadpoolctl.threadpool_info()]\n"
        "assert after == before, (before, after)\n"
        "print('ok')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
