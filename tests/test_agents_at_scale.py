"""Multi-seed training with validation selection, the rliable report and the Optuna sweep with
two workers on one journal (agents-at-scale issue)."""

from __future__ import annotations

import json
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("stable_baselines3")

# The report and sweep extras are part of the test install: their imports must not be skipped.
import optuna
import yaml

import agents.report as report
from agents.sweep import SEARCH_SPACES, best_hyperparams, make_storage, write_conf
from agents.train import main as train_main
from agents.train import validation_env_kwargs
from haptic_gym.evaluation import episodes as evaluation

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "HapticGym/ActiveDisplay-v0"

TINY_PPO = """
HapticGym/ActiveDisplay-v0:
  n_envs: 2
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16])"
"""


@pytest.fixture(scope="module")
def two_seed_runs(tmp_path_factory) -> list[Path]:
    """Two training seeds of a few hundred steps each, three validation evaluations each."""
    tmp = tmp_path_factory.mktemp("scale")
    conf = tmp / "ppo.yml"
    conf.write_text(TINY_PPO)
    out = tmp / "runs"
    assert train_main(["--algo", "ppo", "--env", ENV_ID, "--conf", str(conf), "--seeds", "0",
                       "1", "--timesteps", "384", "--eval-freq", "128", "--eval-episodes", "2",
                       "--out", str(out), "--no-progress"]) == 0
    runs = sorted(out.iterdir())
    assert len(runs) == 2
    return runs


def test_each_seed_is_a_run_and_its_checkpoint_is_the_best_on_validation(two_seed_runs) -> None:
    seeds = []
    for run in two_seed_runs:
        meta = json.loads((run / "agent.json").read_text())
        seeds.append(meta["seed"])
        with np.load(run / "evaluations.npz") as log:
            means = log["results"].mean(axis=1)
            steps = log["timesteps"]
        chosen = meta["selected"]
        assert chosen["split"] == "validation" and chosen["evaluations"] == len(means) == 3
        assert chosen["mean_return"] == pytest.approx(means.max())
        assert chosen["step"] == steps[int(np.argmax(means))]
        for folder in (run, run / "last"):
            assert (folder / "model.zip").is_file()
            assert (folder / "obs_normalization.npz").is_file()
    assert seeds == [0, 1]


def test_the_report_extra_imports_under_its_pinned_pandas() -> None:
    """rliable 1.2 pulls arch, which fails to import under pandas 3 (hence the pin)."""
    import arch.bootstrap
    import pandas
    from rliable import library, metrics, plot_utils

    assert int(pandas.__version__.split(".")[0]) < 3
    assert callable(library.get_interval_estimates) and callable(metrics.aggregate_iqm)
    assert callable(plot_utils.plot_performance_profiles) and arch.bootstrap.IIDBootstrap


def test_validation_envs_draw_validation_hands() -> None:
    assert validation_env_kwargs("HapticGym/Randomized-v0", {}) == {"split": "validation"}
    assert validation_env_kwargs(ENV_ID, {"history": 2}) == {
        "history": 2, "split": "validation", "randomize_hand": True}


def test_report_runs_end_to_end_with_intervals_and_profiles(two_seed_runs, tmp_path) -> None:
    out, figures = tmp_path / "report.json", tmp_path / "figures"
    readme = tmp_path / "README.md"
    readme.write_text("x\n<!-- report:start -->\nold\n<!-- report:end -->\n")
    assert report.main([*map(str, two_seed_runs), "--env", ENV_ID, "HapticGym/Resetting-v0",
                        "--episodes", "3", "--pc", "none", "zero", "--workers", "1",
                        "--bootstrap-reps", "200", "--json", str(out),
                        "--figures", str(figures), "--readme", str(readme)]) == 0
    data = json.loads(out.read_text())
    summary = data["summary"]
    assert set(summary) == {f"{ENV_ID}[test]", "HapticGym/Resetting-v0[test]"}
    for entry in summary.values():
        assert entry["runs"] == {"none": 1, "zero": 1, "tuned-constant": 1, "random": 1,
                                 "oracle-constant": 1, "ppo": 2}
        assert set(entry["improvement"]["ppo"]) == {"none", "zero", "tuned-constant", "random",
                                                    "oracle-constant"}
        assert entry["episodes"] == 3 and entry["bootstrap_reps"] == 200
        for key, _, _ in report.METRICS:
            for point, lo, hi in entry["iqm"][key].values():
                assert lo <= point + 1e-9 and point <= hi + 1e-9
        for cls in ("stable", "limit-cycle", "unstable"):
            for point, lo, hi in entry["classes"][cls].values():
                assert 0.0 <= lo <= point <= hi <= 1.0
        total = sum(entry["classes"][c]["ppo"][0] for c in ("stable", "limit-cycle", "unstable"))
        assert total == pytest.approx(1.0)
        for point, lo, hi in entry["improvement"]["ppo"].values():
            assert 0.0 <= lo <= point <= hi <= 1.0
    # 2 runs x 3 episodes x 2 scenarios of the agent, 3 x 2 of each baseline and trivial
    # controller.
    assert len(data["records"]) == 2 * 3 * 2 + 5 * 3 * 2
    assert (figures / "profiles.png").stat().st_size > 10_000
    assert (figures / "iqm.png").stat().st_size > 10_000
    text = readme.read_text()
    assert "\nold\n" not in text and "IQM [95% CI]" in text and "P(`ppo` return" in text
    # The oracle is said apart, never among the baselines a method clears, overlaps or trails.
    for line in text.splitlines():
        if line.startswith(f"- {ENV_ID}[test], `ppo`"):
            head, _, oracle = line.partition("(the oracle `oracle-constant`: it ")
            assert oracle and "oracle-constant" not in head


def test_scores_are_laid_out_runs_by_episodes() -> None:
    records = [{"scenario": "s", "controller": "ppo", "run": run, "seed": seed,
                "return": 10 * i + seed}
               for i, run in enumerate(["b", "a"]) for seed in (2, 0, 1)]
    np.testing.assert_array_equal(report.score_matrix(records, "s", "ppo", "return"),
                                  [[10, 11, 12], [0, 1, 2]])


def test_probability_of_improvement_counts_episodes_won_by_each_run() -> None:
    """Two runs against a one-run baseline (1.0 everywhere) on four episodes: both runs win
    episode 0 (P = 1), one wins episode 1 (1/2), none wins episode 2 (0), and on episode 3 one
    loses and one ties, a tie counting a half (1/4): P = (1 + 1/2 + 0 + 1/4) / 4."""
    learned = np.array([[5.0, 5.0, 0.0, 0.0], [5.0, 0.0, 0.0, 1.0]])
    baseline = np.array([[1.0, 1.0, 1.0, 1.0]])

    def records(learned: np.ndarray) -> list[dict]:
        out = []
        for name, m in (("ppo", learned), ("none", baseline)):
            for r in range(m.shape[0]):
                for e in range(4):
                    out.append({"scenario": "s", "controller": name,
                                "run": f"ppo{r}" if name == "ppo" else "none", "seed": e,
                                "return": float(m[r, e]), "stability": "stable",
                                **{k: 0.0 for k, _, _ in report.METRICS[1:]}})
        return out

    summary = report.aggregate(records(learned), reps=200)
    mean, mean_lo, mean_hi = summary["s"]["mean_return"]["ppo"]
    assert mean == pytest.approx(learned.mean()) and mean_lo <= mean <= mean_hi
    assert summary["s"]["mean_return"]["none"][0] == pytest.approx(baseline.mean())
    point, lo, hi = summary["s"]["improvement"]["ppo"]["none"]
    assert point == pytest.approx(1.75 / 4)
    np.random.seed(123)  # noqa: NPY002  (the intervals do not depend on its state)
    assert report.aggregate(records(learned), reps=200) == summary
    assert lo < point < hi   # the episodes and runs are resampled
    learned[1, 3] = 2.0      # the tie becomes a win
    assert report.aggregate(records(learned), reps=200)["s"]["improvement"]["ppo"]["none"][0] == \
        pytest.approx(2.0 / 4)


@settings(max_examples=60, deadline=None)
@given(runs=st.integers(1, 6), episodes=st.integers(1, 12), seed=st.integers(0, 10**6),
       levels=st.integers(2, 50))
def test_fast_statistics_equal_rliables(runs: int, episodes: int, seed: int,
                                        levels: int) -> None:
    """The vectorised IQM and probability of improvement equal rliable's own functions, ties
    included (scores drawn from few levels)."""
    from rliable import metrics

    rng = np.random.default_rng(seed)
    x = rng.integers(0, levels, size=(runs, episodes)).astype(float)
    y = rng.integers(0, levels, size=(1, episodes)).astype(float)
    assert report.iqm(x)[0] == pytest.approx(metrics.aggregate_iqm(x), rel=1e-12, abs=1e-12)
    pair = np.stack([x, np.repeat(y, runs, axis=0)], axis=-1)
    assert report.probability_of_improvement(pair)[0] == pytest.approx(
        metrics.probability_of_improvement(x, y), rel=1e-12, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(runs=st.lists(st.integers(1, 5), min_size=1, max_size=3), episodes=st.integers(1, 12),
       seed=st.integers(0, 10**6), levels=st.integers(2, 50))
def test_the_vectorised_intervals_are_rliables_to_the_bit(runs: list[int], episodes: int,
                                                          seed: int, levels: int) -> None:
    """``intervals`` (the bootstrap's indices drawn once for every metric) gives each score set
    what one rliable call per set gives (``interval``), point and bounds, to the bit."""
    from haptic_gym.evaluation.statistics import interval, intervals

    rng = np.random.default_rng(seed)
    sets = {key: {f"c{i}": rng.integers(0, levels, size=(r, episodes)).astype(float)
                  for i, r in enumerate(runs)} for key in ("return", "is_stable")}
    mean = lambda x: np.array([np.mean(x)])  # noqa: E731
    for statistic, func in (("iqm", report.iqm), ("mean", mean)):
        fast = intervals(sets, statistic, reps=150)
        for key, scores in sets.items():
            assert fast[key] == interval(scores, func, reps=150), (statistic, key)
    with pytest.raises(ValueError, match="statistic"):
        intervals(sets, "median")
    with pytest.raises(ValueError, match="shapes differ"):
        intervals({"a": {"c0": np.zeros((1, 3))}, "b": {"c0": np.zeros((2, 3))}}, "mean")


def test_clearance_sorts_baselines_by_where_their_intervals_lie() -> None:
    entry = {"learned": ["ppo"], "baselines": ["a", "b", "c"], "runs": {"ppo": 5},
             "iqm": {"return": {"ppo": (0.0, -1.0, 1.0), "a": (-5.0, -6.0, -2.0),
                                "b": (0.5, -0.5, 3.0), "c": (4.0, 2.0, 5.0)}},
             "classes": {"stable": {"ppo": (1.0, 0.9, 1.0), "a": (0.5, 0.3, 0.7),
                                    "b": (0.6, 0.4, 0.8), "c": (0.1, 0.0, 0.2)}}}
    (line,) = report.clearance({"s": entry})
    assert line == ("- s, `ppo` (5 runs). IQM return: clears `a`; overlaps `b`; trails `c`. "
                    "Stable fraction: clears every baseline's interval.")
    # The mean return, which keeps the episodes the IQM trims, is read between the two.
    entry["mean_return"] = {"ppo": (-1.0, -2.0, 0.0), "a": (-9.0, -12.0, -3.0),
                            "b": (-8.0, -10.0, -6.0), "c": (-0.5, -1.0, 0.5)}
    (line,) = report.clearance({"s": entry})
    assert ("IQM return: clears `a`; overlaps `b`; trails `c`. Mean return: clears `a`, `b`; "
            "overlaps `c`. Stable fraction") in line


def test_report_never_counts_repeated_identical_episodes(monkeypatch) -> None:
    # The kinematic probe's motion is imposed: a drawn hand changes nothing, one episode.
    assert report.episode_seeds("HapticGym/ActiveWall-v0", [0, 1, 2]) == [0]
    assert report.episode_seeds("HapticGym/Resetting-v0", [0, 1, 2]) == [0, 1, 2]
    # Without random hands a preset's seeds would all be one episode.
    monkeypatch.setattr(evaluation, "env_kwargs_for",
                        lambda env_id, split, **kw: {"scenario": "resetting", **kw})
    assert report.episode_seeds("HapticGym/Resetting-v0", [0, 1, 2]) == [0]


def test_some_repeated_episodes_are_an_error(monkeypatch) -> None:
    prints = iter(["a", "b", "a"])
    monkeypatch.setattr(evaluation, "episode_fingerprint", lambda env, seed: next(prints))
    with pytest.raises(ValueError, match="3 seeds draw only 2 distinct episodes"):
        report.episode_seeds("HapticGym/Resetting-v0", [0, 1, 2])


def test_report_bad_input_is_a_clear_error(tmp_path, capsys) -> None:
    assert report.main(["--episodes", "1", "--pc"]) == 2
    assert "--episodes" in capsys.readouterr().err
    assert report.main([str(tmp_path), "--pc"]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert report.main(["--env", "HapticGym/Moon-v0", "--pc"]) == 2
    assert "unknown env id" in capsys.readouterr().err
    assert report.main(["--bootstrap-reps", "10", "--pc"]) == 2
    assert "--bootstrap-reps" in capsys.readouterr().err
    with pytest.raises(ValueError, match="bootstrap reps"):
        report.aggregate([], reps=True)


def test_storage_is_a_journal_for_a_path_and_an_rdb_for_a_url(tmp_path) -> None:
    assert isinstance(make_storage(str(tmp_path / "j.log")), optuna.storages.JournalStorage)
    assert isinstance(make_storage(f"sqlite:///{tmp_path / 's.db'}"),
                      optuna.storages.RDBStorage)
    with pytest.raises(ValueError, match="--storage"):
        make_storage("")


def test_best_trial_replays_into_the_entry_it_was_drawn_as(tmp_path) -> None:
    study = optuna.create_study(direction="maximize")
    drawn = {}

    def objective(trial):
        drawn[trial.number] = SEARCH_SPACES["sac"](trial)
        return trial.params["learning_rate"]

    study.optimize(objective, n_trials=5)
    assert best_hyperparams(study, "sac") == drawn[study.best_trial.number]


def test_a_studys_conf_holds_the_best_trial_for_its_task_version_only(tmp_path) -> None:
    study = optuna.create_study(direction="maximize", study_name="v1-study")
    drawn = {}

    def objective(trial):
        drawn[trial.number] = SEARCH_SPACES["ppo"](trial)
        return trial.params["learning_rate"]

    study.optimize(objective, n_trials=3)
    base = tmp_path / "base.yml"
    base.write_text(yaml.safe_dump({
        "HapticGym/Randomized-v0": {"n_envs": 8, "gamma": 0.9, "policy_kwargs": "dict()"},
        "HapticGym/WallContact-v0": {"n_envs": 8, "gamma": 0.9, "policy_kwargs": "dict()"},
        "HapticGym/Randomized-v1": {"n_envs": 4, "gamma": 0.9, "policy_kwargs": "dict()"}}))
    out = tmp_path / "tuned.yml"
    write_conf(out, study, "ppo", "the command", base, "HapticGym/Randomized-v1")
    table = yaml.safe_load(out.read_text())
    # A -v1 study writes no -v0 entry: it says nothing of v0's reward.
    assert list(table) == ["HapticGym/Randomized-v1"]
    assert table["HapticGym/Randomized-v1"] == {"n_envs": 4,
                                                **drawn[study.best_trial.number]}
    assert "the command" in out.read_text().splitlines()[2]
    with pytest.raises(ValueError, match="no v2 id"):
        write_conf(out, study, "ppo", "the command", base, "HapticGym/Randomized-v2")


def _postgres_url() -> str:
    """The test database's URL (``.ci/postgres.sh start`` exports it); skips with the reason
    where there is none, but fails in CI (``CI=true``), where ``.ci/run`` starts one."""
    import os

    url = os.environ.get("HAPTIC_GYM_TEST_POSTGRES")
    if not url:
        reason = ("no PostgreSQL to test against: run `source .ci/postgres.sh start` first "
                  "(HAPTIC_GYM_TEST_POSTGRES unset)")
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    return url


@pytest.mark.parametrize("kind", ["journal", "postgresql"])
def test_two_workers_contribute_finished_trials_to_one_study(kind: str, tmp_path) -> None:
    # The multi-machine command of the learning page, two workers on one machine: on the journal
    # file, and on a real PostgreSQL server.
    conf = tmp_path / "ppo.yml"
    conf.write_text(TINY_PPO)
    storage = str(tmp_path / "sweep.journal") if kind == "journal" else _postgres_url()
    name = f"two-{uuid.uuid4().hex}"  # a database outlives the test: a study of its own
    command = [sys.executable, "-m", "agents.sweep", "--algo", "ppo", "--env", ENV_ID,
               "--trials", "6", "--n-timesteps", "256", "--evaluations", "2",
               "--eval-episodes", "1", "--storage", storage, "--study-name", name,
               "--conf", str(conf), "--no-progress"]
    workers = [subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [w.communicate(timeout=600) for w in workers]
    for worker, (_, err) in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, err
    study = optuna.load_study(study_name=name, storage=make_storage(storage))
    finished = [t for t in study.trials
                if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)]
    assert len(finished) == 6
    assert {t.user_attrs["worker_pid"] for t in finished} == {w.pid for w in workers}
    # Whatever is not finished is a surplus trial a worker was handed and never ran.
    assert all(t.user_attrs.get("surplus") for t in study.trials if t not in finished)


def test_reference_is_the_run_best_on_validation_and_runs_ship_by_seed(two_seed_runs,
                                                                       tmp_path) -> None:
    from agents.select import main as select_main

    scores = [json.loads((r / "agent.json").read_text())["selected"]["mean_return"]
              for r in two_seed_runs]
    out, ship = tmp_path / "reference", tmp_path / "runs"
    assert select_main([*map(str, two_seed_runs), "--out", str(out), "--ship", str(ship)]) == 0
    selection = json.loads((out / "selection.json").read_text())
    assert selection["chosen"] == str(two_seed_runs[int(np.argmax(scores))])
    assert (out / "model.zip").read_bytes() == (Path(selection["chosen"]) / "model.zip"
                                                ).read_bytes()
    assert sorted(p.name for p in ship.iterdir()) == ["ppo-seed0", "ppo-seed1"]
    assert sorted(p.name for p in (ship / "ppo-seed0").iterdir()) == [
        "agent.json", "evaluations.npz", "policy_numpy.npz"]
    # The report runs a shipped run's export: the same actions as the run's own checkpoint.
    meta, shipped = report.load_run_policy(ship / "ppo-seed0")
    _, original = report.load_run_policy(two_seed_runs[0])
    assert meta["seed"] == 0
    obs = np.random.default_rng(0).normal(size=(50, original.layers[0][0].shape[1]))
    np.testing.assert_array_equal(shipped(obs), original(obs))
    meta = json.loads((two_seed_runs[0] / "agent.json").read_text())
    del meta["selected"]
    unselected = tmp_path / "unselected"
    unselected.mkdir()
    (unselected / "agent.json").write_text(json.dumps(meta))
    assert select_main([str(unselected), "--out", str(tmp_path / "x")]) == 2
