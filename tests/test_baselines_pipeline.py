"""The reproduction pipeline (``python -m baselines.pipeline``): every generated block has one
producer, the dry run lists every step and runs nothing, the up-to-date check is by content,
a step's code inputs are the modules it imports, and parallel steps can rewrite one page."""

from __future__ import annotations

import multiprocessing
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("doit")

from baselines import pipeline
from baselines.reporting import block_files, replace_block

ROOT = Path(__file__).resolve().parents[1]


def _page_blocks() -> list[str]:
    names = []
    for page in block_files(ROOT / "README.md"):
        names += re.findall(r"<!-- ([A-Za-z0-9_-]+):start -->", page.read_text())
    return names


def test_every_generated_block_has_exactly_one_producer() -> None:
    producers: dict[str, list[str]] = {}
    for step in pipeline.steps():
        for block in step.blocks:
            producers.setdefault(block, []).append(step.name)
    producers.setdefault("pipeline-timings", []).append("timings")
    on_pages = [b for b in _page_blocks() if b not in pipeline.HAND_WRITTEN_BLOCKS]
    assert len(on_pages) == len(set(on_pages))  # each block on one page, once
    missing = sorted(set(on_pages) - set(producers))
    assert not missing, f"blocks no step writes: {missing}"
    twice = {b: p for b, p in producers.items() if len(p) != 1}
    assert not twice, twice
    nowhere = sorted(set(producers) - set(on_pages))
    assert not nowhere, f"steps write blocks no page holds: {nowhere}"


def test_the_dry_run_lists_every_step_once_and_runs_nothing() -> None:
    state = (ROOT / pipeline.STATE_FILE).read_bytes() if (ROOT / pipeline.STATE_FILE).is_file() \
        else None
    result = subprocess.run([sys.executable, "-m", "baselines.pipeline", "--dry-run"],
                            cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr
    listed = [line.split()[1] for line in result.stdout.splitlines()
              if line[:2] in ("R ", "U ", "I ")]
    expected = [s.name for s in pipeline.steps()] + ["timings"]
    assert sorted(listed) == sorted(expected)
    after = (ROOT / pipeline.STATE_FILE).read_bytes() if (ROOT / pipeline.STATE_FILE).is_file() \
        else None
    assert after == state  # nothing ran, nothing was recorded
    # The shipped outputs of every main step are up to date on a clean checkout: the committed
    # state names the modules and data as they are (the reproduction is whole).
    status = {line.split()[1]: line[0] for line in result.stdout.splitlines()
              if line[:2] in ("R ", "U ", "I ")}
    stale = [s.name for s in pipeline.steps() if s.group == "main" and status[s.name] != "U"]
    assert not stale, f"main steps out of date on a clean checkout: {stale}"


def test_a_main_step_never_starts_a_reference_step() -> None:
    """A main step reads reference outputs by content; it has no dependency on the step that
    makes them (the default run never starts an hours-long calibration), while the reference
    steps keep their own order (the profile after the calibration it reads)."""
    tasks = pipeline.tasks()
    specs = {name: make() for name, make in tasks.items() if name.startswith("task_")}
    main = {s.name for s in pipeline.steps() if s.group == "main"}
    targets = {t for spec in specs.values() for t in spec.get("targets", [])}
    reference_outputs = {p for s in pipeline.steps() if s.group == "reference"
                         for p in pipeline._expand(s.outputs)}
    assert not targets & reference_outputs
    for spec in specs.values():
        if spec["basename"] in main:
            assert not set(spec.get("task_dep", [])) - main
    profile = specs["task_calibrate_profile"]
    assert "calibrate" in profile["task_dep"]


def test_up_to_date_is_by_content_not_by_time(tmp_path) -> None:
    checker = pipeline.ContentChecker()
    path = tmp_path / "input.txt"
    path.write_text("wall stiffness 5000 N/m\n")
    state = checker.get_state(str(path), None)
    assert checker.get_state(str(path), state) is None  # unchanged: nothing to save
    os.utime(path, (1.0, 1.0))  # a fresh clone's timestamps: the same content
    assert not checker.check_modified(str(path), path.stat(), state)
    path.write_text("wall stiffness 6000 N/m\n")
    assert checker.check_modified(str(path), path.stat(), state)


def test_a_main_step_s_code_is_every_repository_module_it_imports() -> None:
    cards = next(s for s in pipeline.steps() if s.name == "cards")
    inputs = pipeline.step_inputs(cards)
    # tools.cards -> haptic_gym.score -> haptic_gym.evaluation.episodes -> haptic_gym.envs.vector
    for module in ("tools/cards.py", "haptic_gym/score/__init__.py",
                   "haptic_gym/evaluation/episodes.py",
                   "haptic_gym/envs/vector.py", "haptic_gym/envs/__init__.py",
                   "haptic_gym/__init__.py"):
        assert module in inputs, module
    assert "agents/reference/policy_numpy.npz" in inputs
    assert not any(i.startswith("tests/") for i in inputs)
    assert not set(inputs) & set(pipeline._expand(cards.outputs))


def test_a_step_s_command_expands_its_run_patterns_as_a_shell_does() -> None:
    report = next(s for s in pipeline.steps() if s.name == "agents-report")
    argv = pipeline._argv(report)
    runs = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "agents" / "runs").iterdir()
                  if p.is_dir())
    assert argv[:3] == [sys.executable, "-m", "agents.report"]
    assert argv[3:3 + len(runs)] == runs


def test_the_timings_block_names_every_step() -> None:
    text = pipeline.timings_block()
    for step in pipeline.steps():
        assert f"`{step.name}`" in text


def _lock_shared(stream) -> None:
    import fcntl

    fcntl.flock(stream.fileno(), fcntl.LOCK_SH)


def _rewrite(page: str, name: str, rounds: int, barrier) -> None:
    barrier.wait()  # both writers start together
    for i in range(rounds):
        replace_block(Path(page), name, f"{name} {i}")
        # The other writer must not have put back an older copy of this block.
        with open(page) as stream:
            _lock_shared(stream)
            if f"{name} {i}\n" not in stream.read():
                raise SystemExit(f"{name}: round {i} was lost")


def test_parallel_steps_rewriting_one_page_lose_no_block(tmp_path) -> None:
    pytest.importorskip("fcntl")
    page = tmp_path / "README.md"
    page.write_text("<!-- a:start -->\n<!-- a:end -->\n\n<!-- b:start -->\n<!-- b:end -->\n")
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(2)
    workers = [context.Process(target=_rewrite, args=(str(page), name, 1000, barrier))
               for name in "ab"]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join(timeout=120)
        assert worker.exitcode == 0
    text = page.read_text()
    assert "a 999" in text and "b 999" in text
