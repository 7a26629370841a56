"""The mutation-testing driver: its configuration is cosmic-ray's, each law module has fast
tests that exist, and the sample keeps the asked number of mutants per module."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("cosmic_ray")

from tools import mutation

ROOT = Path(__file__).resolve().parents[1]


def test_the_configuration_is_cosmic_rays_and_names_every_law_module() -> None:
    from cosmic_ray.config import deserialize_config

    config = deserialize_config(mutation.config_text())
    assert config["module-path"] == [f"haptic_gym/{m}.py" for m in mutation.MODULES]
    assert config.test_command.endswith("-m tools.mutation test")
    assert config.distributor_name == "local" and config.timeout > 0


def test_several_workers_get_cosmic_rays_http_distributor_one_port_each() -> None:
    from cosmic_ray.config import deserialize_config

    config = deserialize_config(mutation.config_text(workers=3))
    assert config.distributor_name == "http"
    urls = config.distributor_config["worker-urls"]
    assert urls == mutation.worker_urls(3) and len(set(urls)) == 3
    assert config["module-path"] == deserialize_config(mutation.config_text())["module-path"]
    with pytest.raises(ValueError, match="workers"):
        mutation.config_text(workers=0)


def test_every_module_has_fast_tests_that_exist() -> None:
    assert set(mutation.TESTS) == set(mutation.MODULES)
    for module, files in mutation.TESTS.items():
        assert files, module
        for name in files:
            assert (ROOT / "tests" / name).is_file(), name


def test_the_sample_keeps_the_asked_mutants_per_module_and_skips_the_rest(tmp_path,
                                                                          monkeypatch) -> None:
    if shutil.which("cosmic-ray") is None:
        pytest.skip("the cosmic-ray command is not on PATH")
    from cosmic_ray.work_db import WorkDB, use_db

    monkeypatch.setattr(mutation, "MODULES", ("sim/friction",))
    kept = mutation.init(tmp_path, per_module=5, seed=3)
    assert kept == {"sim/friction": 5}
    with use_db(str(tmp_path / "session.sqlite"), WorkDB.Mode.open) as db:
        outcomes = [r.worker_outcome for _, r in db.completed_work_items]
        assert db.num_work_items > 100 and len(outcomes) == db.num_work_items - 5
        assert set(outcomes) == {"skipped"}
    def sampled(session: Path) -> set:
        with use_db(str(session / "session.sqlite"), WorkDB.Mode.open) as db:
            return {(m.operator_name, m.occurrence, tuple(m.start_pos))
                    for item in db.pending_work_items for m in item.mutations}

    again = tmp_path / "again"
    mutation.init(again, per_module=5, seed=3)
    assert sampled(again) == sampled(tmp_path) and len(sampled(tmp_path)) == 5  # seeded
    # Mutants of the module's (postponed) annotations exist and are never sampled.
    spans = mutation.annotation_spans((ROOT / "haptic_gym" / "sim" / "friction.py").read_text())
    excluded = json.loads((tmp_path / "sample.json").read_text())["annotation_mutants"]
    assert spans and excluded["sim/friction"] > 0
    with use_db(str(tmp_path / "session.sqlite"), WorkDB.Mode.open) as db:
        for item in db.pending_work_items:
            m = item.mutations[0]
            assert not mutation.in_annotation("", m.start_pos, m.end_pos, spans)
    report = mutation.report(tmp_path)
    assert report["pending"] == 5 and report["modules"] == {}
    # Survivors: one sampled mutant, and one inside an annotation (as a session drawn before
    # annotations were left out would hold). rerun queues the first again, never the second.
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

    with use_db(str(tmp_path / "session.sqlite"), WorkDB.Mode.open) as db:
        sampled_job = next(iter(db.pending_work_items)).job_id
        annotated_job = next(item.job_id for item, _ in db.completed_work_items
                             if mutation.in_annotation("", item.mutations[0].start_pos,
                                                       item.mutations[0].end_pos, spans))
        survived = WorkResult(worker_outcome=WorkerOutcome.NORMAL,
                              test_outcome=TestOutcome.SURVIVED, output="", diff="")
        db.set_multiple_results([sampled_job, annotated_job], survived)
    result = mutation.report(tmp_path)["modules"]["sim/friction"]
    assert (result["survived"], result["equivalent"], result["kill_rate"]) == (2, 1, 0.0)
    assert mutation.rerun(tmp_path) == 1
    with use_db(str(tmp_path / "session.sqlite"), WorkDB.Mode.open) as db:
        assert sampled_job in {item.job_id for item in db.pending_work_items}
        assert annotated_job not in {item.job_id for item in db.pending_work_items}


def test_time_outs_are_shown_apart_and_left_out_of_the_decided_kill_rate() -> None:
    row = {"run": 10, "killed": 8, "survived": 2, "incompetent": 0, "killed_by_compiler": 1,
           "killed_by_timeout": 4, "kill_rate": 0.8, "kill_rate_decided": 4 / 6}
    result = {"seed": 0, "per_module": 12, "sampled": {"sim/plant": 12}, "pending": 2,
              "mutants": {m: 100 for m in mutation.MODULES}, "modules": {"sim/plant": row},
              "survivors": []}
    text = mutation.markdown(result)
    assert "2 of the sample not run yet" in text
    assert "| `sim/plant` | 100 | 12 | 10 | 4 (1) | 4 | 2 (0) | 0.80 | 0.67 |" in text
    assert "| `sim/friction` | 100 | 0 | 0 | 0 (0) | 0 | 0 (0) | nan | nan |" in text


def test_a_mutant_inside_a_postponed_annotation_is_equivalent_and_no_other_is() -> None:
    source = ("from __future__ import annotations\n"
              "def law(x: float | None, n: int = 1 | 2) -> float | None:\n"
              "    y: int | None = x | n\n"
              "    return y\n")
    # cosmic-ray's span of each `|` operator token in the source above (line from 1).
    assert mutation.in_annotation(source, (2, 17), (2, 18))       # x: float | None
    assert mutation.in_annotation(source, (2, 50), (2, 51))       # -> float | None
    assert mutation.in_annotation(source, (3, 11), (3, 12))       # y: int | None
    assert not mutation.in_annotation(source, (2, 36), (2, 37))   # the default 1 | 2
    assert not mutation.in_annotation(source, (3, 22), (3, 23))   # the value x | n
    # Without postponed annotations, a def evaluates them: not equivalent.
    evaluated = source.split("\n", 1)[1]
    assert not mutation.in_annotation(evaluated, (1, 17), (1, 18))


def test_a_session_of_some_modules_mutates_those_alone() -> None:
    text = mutation.config_text(1, mutation.TELEOP_MODULES)
    assert 'module-path = ["haptic_gym/sim/channel.py", "haptic_gym/sim/teleop.py", ' \
           '"haptic_gym/tasks/teleop/task.py", "haptic_gym/tasks/teleop/core.py"]' in text
    assert set(mutation.TELEOP_MODULES) <= set(mutation.MODULES)
    with pytest.raises(ValueError, match="modules must be some of"):
        mutation.config_text(1, ["sim/moon"])
