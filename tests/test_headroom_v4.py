"""Protocol v4's headroom record: the room on the board read from the shipped ceiling (never
below the tuned constant's 100), every row of the Randomized split on the same episodes, and
the block naming each of them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.score import PROTOCOLS
from tools import headroom_v4

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "baselines/results/headroom_v4.json"


def test_the_ceiling_and_the_hindsight_constant_score_at_least_the_tuned_constant() -> None:
    from haptic_gym.score.running import load_references
    from tools.ceiling import ceiling_file

    protocol = PROTOCOLS["v4"]
    room = headroom_v4._room(protocol, json.loads(ceiling_file("v4").read_text()),
                             load_references(protocol))
    for env_id in protocol.aggregate_ids:
        # The ceiling is a max over rows, the tuned constant among them: exactly at or above.
        assert room["ceiling"]["scenarios"][env_id] >= 100.0
        # The hindsight constant is the best of a grid holding the tuned constant, its sums
        # stepped at another action repeat (their last bits only differ).
        assert room["hindsight-constant"]["scenarios"][env_id] >= 100.0 - 1e-9
        assert (room["ceiling"]["scenarios"][env_id]
                >= room["hindsight-constant"]["scenarios"][env_id] - 1e-9)
    assert room["ceiling"]["iqm"][0] >= room["hindsight-constant"]["iqm"][0] - 1e-9


def test_the_shipped_record_holds_every_row_on_the_protocol_s_episodes() -> None:
    record = json.loads(SHIPPED.read_text())
    seeds = PROTOCOLS["v4"].seeds(headroom_v4.RANDOMIZED)
    assert record["seeds"] == seeds
    assert record["order"][0] == "tuned-constant" and record["order"][-1] == "ceiling"
    for name in record["order"]:
        runs = np.array(record["returns"][name])
        assert runs.shape[1] == len(seeds)
        expected = len(headroom_v4.METHODS.get(name, (name,)))
        assert runs.shape[0] == expected, name
    ceiling = np.array(record["returns"]["ceiling"])[0]
    for name in record["order"]:
        if record["kinds"][name].startswith("blind") or name == "tuned-constant":
            assert (np.array(record["returns"][name]) <= ceiling).all(), name
    text = headroom_v4.block(record)
    for name in record["order"]:
        assert f"`{name}`" in text


def test_the_shipped_record_draws_what_each_v1_method_learned() -> None:
    """Each -v1 method's seed-0 damping on the same held-out episodes: quartiles ordered and
    inside the action's range, one mean per episode, beside each episode's hindsight
    constant; a student's curve is its informed teacher's, with the student's own return."""
    from haptic_gym.tasks.contact.task import DEFAULT_ALPHA_MAX

    record = json.loads(SHIPPED.read_text())
    learned = record["learned"]
    assert set(learned["methods"]) == set(headroom_v4.LEARNED_FIGURE_METHODS)
    assert len(learned["hindsight_damping"]) == len(record["seeds"])
    for method in learned["methods"].values():
        q = np.array(method["quartiles"])
        assert (q[0] <= q[1]).all() and (q[1] <= q[2]).all()
        assert q.min() >= 0.0 and q.max() <= DEFAULT_ALPHA_MAX
        assert len(method["episode_mean"]) == len(record["seeds"])
    students = [r for r in record["curves"]["runs"] if r["method"] == "rma-student"]
    assert len(students) == 3
    assert all(r["curve_of"] == "the informed teacher" and r["student_return"] is not None
               for r in students)


def test_a_method_has_one_colour_in_both_figures() -> None:
    record = json.loads(SHIPPED.read_text())
    curve_methods = {headroom_v4._method(r["name"]) for r in record["curves"]["runs"]}
    learned = list(record["learned"]["methods"])
    # Each figure asks for its own methods; a method both draw gets one colour.
    in_curves = headroom_v4.method_colours(curve_methods)
    in_learned = headroom_v4.method_colours(learned)
    assert set(learned) <= curve_methods
    for method in learned:
        assert in_curves[method] == in_learned[method], method
    assert len(set(in_curves.values())) == len(in_curves)
    with pytest.raises(ValueError, match="colours for 10 methods"):
        headroom_v4.method_colours([f"m{i}" for i in range(11)])


def test_methods_are_compared_at_the_shortest_board_run_s_budget() -> None:
    def run(name: str, steps: list[int], returns: list[float], probe: bool = False,
            student: float | None = None, validation: str = "HapticGym/Randomized-v1") -> dict:
        return {"name": name, "steps": steps, "returns": returns, "probe": probe,
                "student_return": student, "validation": validation}

    curves = {"runs": [
        run("ppo-seed0", [100, 200, 300], [-9.0, -5.0, -1.0]),
        run("ppo-seed1", [100, 200, 300], [-4.0, -6.0, -2.0]),
        run("ppo-lstm-seed0", [100, 200], [-7.0, -3.0]),
        # Neither a longer run nor a student (its curve is its informed teacher's) sets the
        # budget or is compared.
        run("ppo-seed0", [50], [-100.0], probe=True),
        run("rma-student-seed0", [50], [0.0], student=-1.0),
        run("ppo-suite-seed0", [100, 200, 300], [-8.0, -8.5, 0.0], validation="suite")]}
    budget, by_method = headroom_v4.budget_matched(curves)
    assert budget == 200
    # The best within 200 decisions: a better evaluation after it is not credited.
    assert by_method == {("ppo", "HapticGym/Randomized-v1"): [-5.0, -4.0],
                         ("ppo-lstm", "HapticGym/Randomized-v1"): [-3.0],
                         ("ppo-suite", "suite"): [-8.0]}
    text = "\n".join(headroom_v4._budget_matched_lines(curves))
    assert "(200 decisions)" in text
    assert "| `ppo-v1` | Randomized-v1 | -4.5 | -5, -4 |" in text
    assert text.index("`ppo-lstm-v1`") < text.index("`ppo-v1`")  # best first, per set


def test_methods_are_compared_again_at_a_longer_budget_two_of_them_reached() -> None:
    def run(name: str, steps: list[int], returns: list[float],
            validation: str = "HapticGym/Randomized-v1") -> dict:
        return {"name": name, "steps": steps, "returns": returns, "probe": False,
                "student_return": None, "validation": validation}

    curves = {"runs": [
        run("ppo-lstm-seed0", [100, 200], [-7.0, -3.0]),
        # 400 and 402 decisions are one nominal budget: one column, at the shorter.
        run("ppo-seed0", [200, 400, 402], [-9.0, -5.0, -1.0]),
        run("sac-seed0", [200, 400], [-20.0, -2.0]),
        run("sac-seed1", [200, 400], [-4.0, -6.0]),
        # Reached by one method of its selection set alone: no column of its own.
        run("tqc-seed0", [200, 400, 800], [-8.0, -7.0, 0.0]),
        run("ppo-suite-seed0", [200, 800], [-8.0, 0.0], validation="suite")]}
    assert headroom_v4.matched_budgets(curves) == [200, 400]
    _, at_400 = headroom_v4.budget_matched(curves, 400)
    # ppo-lstm stopped at 200: not compared at 400; the best within 400, not after it.
    assert at_400 == {("ppo", "HapticGym/Randomized-v1"): [-5.0],
                      ("sac", "HapticGym/Randomized-v1"): [-2.0, -4.0],
                      ("tqc", "HapticGym/Randomized-v1"): [-7.0],
                      ("ppo-suite", "suite"): [-8.0]}
    text = "\n".join(headroom_v4._budget_matched_lines(curves))
    assert "(200 and 400 decisions)" in text
    assert "| `ppo-lstm-v1` | Randomized-v1 | -3 | -3 | - | - |" in text
    assert "| `sac-v1` | Randomized-v1 | -12 | -20, -4 | -3 | -2, -4 |" in text
    assert "best within 800" not in text


def test_the_mean_s_shares_name_how_few_episodes_decide_it() -> None:
    # Two runs of four episodes; the episodes' costs over the runs are 1, 2, 3 and 14.
    returns = np.array([[-1.0, -1.0, -4.0, -10.0], [-1.0, -3.0, -2.0, -18.0]])
    largest, three = headroom_v4.mean_cost_shares(returns)
    assert largest == pytest.approx(14 / 20) and three == pytest.approx(19 / 20)
    with pytest.raises(ValueError, match="not a cost"):
        headroom_v4.mean_cost_shares(np.array([[1.0, -2.0]]))
    # The shipped record's block prints every row's shares.
    record = json.loads(SHIPPED.read_text())
    text = headroom_v4.block(record)
    for name in record["order"]:
        largest, three = headroom_v4.mean_cost_shares(np.array(record["returns"][name]))
        row = next(line for line in text.splitlines()
                   if line.startswith(f"| `{name}` | {record['kinds'][name]} |"))
        assert row.endswith(f"| {100 * largest:.0f}% / {100 * three:.0f}% |"), name


def test_a_curve_that_swings_keeps_its_spread_whatever_its_two_ends() -> None:
    swinging = np.array([-100.0, -40.0, -40.0, -90.0, -15.0, -80.0, -12.0, -40.0])
    flat = np.array([-100.0, -40.0, -40.0, -40.5, -40.2, -40.9, -40.1, -40.0])
    # The change over the last five evaluations is the same for both ...
    assert swinging[-1] - swinging[-6] == flat[-1] - flat[-6] == 0.0
    # ... and only the spread tells them apart.
    assert headroom_v4.tail_spread(swinging) == 78.0
    assert headroom_v4.tail_spread(flat) == pytest.approx(0.9)
    assert headroom_v4.tail_spread(np.array([-3.0, -5.0])) == 2.0
    with pytest.raises(ValueError, match="at least two evaluations"):
        headroom_v4.tail_spread(np.array([]))


def test_a_row_s_mean_and_iqm_per_id_pool_its_runs() -> None:
    seeds = {"A": [1, 2, 3, 4], "B": [7, 8, 9, 10]}
    one = {"A": {1: -1.0, 2: -2.0, 3: -3.0, 4: -1000.0}, "B": {s: -5.0 for s in seeds["B"]}}
    two = {"A": {1: -1.0, 2: -2.0, 3: -3.0, 4: -4.0}, "B": {s: -7.0 for s in seeds["B"]}}
    got = headroom_v4.per_id_means_and_iqms({"row": [one, two]}, seeds)
    # Pooled: the middle half of the 8 returns of A, the tail episode dropped.
    assert got["row"]["A"] == [pytest.approx(-127.0), pytest.approx(-2.5)]
    assert got["row"]["B"] == [-6.0, -6.0]
    with pytest.raises(ValueError, match="row 'row' has no return of B episode 11"):
        headroom_v4.per_id_means_and_iqms({"row": [one]}, {"B": [7, 11]})
