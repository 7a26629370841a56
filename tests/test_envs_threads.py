"""Large batches on the package's own threads: the same bits as one chunk, and a child process
forked, spawned or forkserved after a threaded step steps a threaded batch of its own."""

from __future__ import annotations

import itertools
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from haptic_gym._threads import chunk_bounds, run_chunks
from haptic_gym.tasks.contact.core import PARALLEL_MIN_ENVS, HapticCore
from haptic_gym.tasks.contact.options import EnvConfig


def test_chunks_cover_every_row_once_and_none_is_empty() -> None:
    for rows, chunks in ((256, 2), (257, 2), (1000, 3), (5, 5)):
        bounds = chunk_bounds(rows, chunks)
        assert bounds[0][0] == 0 and bounds[-1][1] == rows and len(bounds) == chunks
        assert all(a < b for a, b in bounds)
        assert all(b == a2 for (_, b), (a2, _) in itertools.pairwise(bounds))
    with pytest.raises(ValueError, match="cannot cut 3 envs into 4 chunks"):
        chunk_bounds(3, 4)


def test_run_chunks_runs_every_chunk_and_reraises() -> None:
    seen = []
    run_chunks(lambda k: seen.append(k), [(0,), (1,), (2,)])
    assert sorted(seen) == [0, 1, 2]

    def fail(k: int) -> None:
        if k == 1:
            raise RuntimeError("chunk 1 failed")

    with pytest.raises(RuntimeError, match="chunk 1 failed"):
        run_chunks(fail, [(0,), (1,)])


def test_a_threaded_batch_has_the_bits_of_one_chunk() -> None:
    n = PARALLEL_MIN_ENVS + 7
    config = EnvConfig(scenario="randomized", pc="zero", privileged=True, action_repeat=3)
    threaded = HapticCore(n, config, probe_rng=np.random.default_rng(0))
    serial = HapticCore(n, config, probe_rng=np.random.default_rng(0))
    serial._chunks = chunk_bounds(n, 1)
    threaded._chunks = chunk_bounds(n, 2)  # two chunks whatever this machine's core count
    for core in (threaded, serial):
        core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    actions = np.random.default_rng(1).uniform(-1, 0.3, (60, n))
    for a in actions:
        threaded.step(a)
        serial.step(a)
        np.testing.assert_array_equal(threaded.outputs, serial.outputs)
        np.testing.assert_array_equal(threaded.observation, serial.observation)
        np.testing.assert_array_equal(threaded.ticks, serial.ticks)
    for name in serial.state.dtype.names:
        np.testing.assert_array_equal(threaded.state[name], serial.state[name], err_msg=name)


_CHILD = textwrap.dedent("""
    import multiprocessing as mp, queue, sys
    import numpy as np, gymnasium as gym, haptic_gym

    def child(q):
        w = gym.make_vec("HapticGym/Randomized-v0", num_envs=300)
        w.reset(seed=1)
        for _ in range(20):
            w.step(np.zeros((300, 1), np.float32))
        q.put("ok")

    if __name__ == "__main__":
        v = gym.make_vec("HapticGym/Randomized-v0", num_envs=300)
        v.reset(seed=0)
        for _ in range(20):
            v.step(np.zeros((300, 1), np.float32))
        ctx = mp.get_context(sys.argv[1])
        q = ctx.Queue()
        p = ctx.Process(target=child, args=(q,))
        p.start()
        p.join(120)
        try:
            print(q.get(timeout=5), p.exitcode)
        except queue.Empty:
            print("the child died", p.exitcode)
        for _ in range(5):  # the parent steps on after its child
            v.step(np.zeros((300, 1), np.float32))
""")


@pytest.mark.parametrize("method", ["fork", "spawn", "forkserver"])
def test_a_child_started_after_threaded_steps_steps_its_own_batch(method: str, tmp_path) -> None:
    # The repro: a parent that stepped a large batch starts a child that steps one.
    # Under numba's GNU OpenMP layer the forked child was terminated and its result never came.
    script = tmp_path / "fork_after_steps.py"
    script.write_text(_CHILD)
    out = subprocess.run([sys.executable, str(script), method], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "0"], (out.stdout, out.stderr[-2000:])
    assert "OpenMP" not in out.stderr
