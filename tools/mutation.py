"""Mutation testing of the compiled laws with cosmic-ray, on a seeded sample of its mutants.

    python -m tools.mutation init [--per-module 12] [--seed 0] [--session DIR] [--workers N]
    python -m tools.mutation worker --port PORT      # with --workers N: in each checkout
    python -m tools.mutation exec [--session DIR]
    python -m tools.mutation rerun [--session DIR]   # survivors and timeouts, then exec
    python -m tools.mutation report [--session DIR] [--json PATH] [--readme README.md]

cosmic-ray mutates inside decorated functions (mutmut 3 skips them, and every law here is a
``@numba.njit`` or ``@numba.vectorize``). ``init`` writes the configuration (:data:`MODULES`,
the fast tests of :data:`TESTS`) and cosmic-ray's session, then marks all but a seeded sample
of ``--per-module`` mutants of each module as skipped: the whole (several thousand mutants,
each recompiling the tick) is too slow on 2 cores, so the sample's kill rate is the estimate.
``exec`` runs them: for each, cosmic-ray edits the module on disk, runs ``python -m
tools.mutation test`` (the mutated module's tests, stopping at the first failure, with
the compiled code: a mutant recompiles, since the package's numba cache is keyed by its
source) and restores it. Run it in a clean checkout or a worktree of its own: the sources are
edited in place while it runs. ``rerun`` forgets the survivors' and the timed-out mutants'
results, so that the next ``exec`` tests them against the tests as they are now. ``report``
gives the kill rate per module and every survivor's diff.

A mutant recompiles the tick and its tests run on one core, so one ``exec`` keeps one core
busy. ``--workers N`` spreads the mutants over N cosmic-ray HTTP workers on localhost (ports
:data:`WORKER_PORT`, ``WORKER_PORT + 1``, ...): each mutates and tests its own checkout, so
start ``worker --port ...`` once in each of N worktrees, then ``exec`` from any one.
"""

from __future__ import annotations

import argparse
import ast
import json
import random
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The law modules mutated, by their paths in the package without ``.py``.
MODULES = ("sim/plant", "sim/friction", "sim/passivity", "sim/laws/builtin", "sim/virtual_env",
           "sim/tick", "tasks/contact/task", "sim/channel", "sim/teleop", "tasks/teleop/task",
           "tasks/teleop/core")
#: The two-port code (the teleoperation task's model, channel, task and env): a session of
#: its own (``init --modules``), its report in the reproducing guide's ``mutation-teleop``.
TELEOP_MODULES = ("sim/channel", "sim/teleop", "tasks/teleop/task", "tasks/teleop/core")

#: The fast tests of each module, the most pointed first (a mutant is killed at the first
#: failure). None start a subprocess: the mutated sources are this checkout's.
TESTS: dict[str, tuple[str, ...]] = {
    "sim/plant": ("test_sim_plant.py", "test_sim_plant_reference.py",
                  "test_sim_laws_properties.py", "test_sim_loop_closed_forms.py",
                  "test_sim_friction.py", "test_envs_core.py"),
    "sim/friction": ("test_sim_friction.py", "test_sim_laws_properties.py",
                     "test_sim_loop_closed_forms.py", "test_envs_core.py"),
    "sim/passivity": ("test_sim_laws_properties.py", "test_sim_passivity.py",
                      "test_sim_laws_builtin.py", "test_sim_loop.py", "test_envs_core.py"),
    "sim/laws/builtin": ("test_sim_laws_properties.py", "test_sim_passivity.py",
                         "test_sim_laws_builtin.py", "test_sim_loop.py", "test_envs_core.py"),
    "sim/virtual_env": ("test_sim_laws_properties.py", "test_sim_virtual_env.py",
                        "test_sim_virtual_env_rendered.py", "test_sim_loop.py",
                        "test_sim_laws_builtin.py"),
    "sim/tick": ("test_sim_loop.py", "test_sim_laws_builtin.py",
                 "test_sim_virtual_env_rendered.py", "test_sim_passivity.py",
                 "test_envs_core.py", "test_sim_tick.py"),
    "tasks/contact/task": ("test_sim_laws_properties.py", "test_sim_virtual_env.py", "test_task.py",
             "test_sim_virtual_env_rendered.py", "test_envs_core.py",
             "test_envs_action_repeat.py", "test_metrics.py"),
    "sim/channel": ("test_sim_channel.py", "test_sim_teleop_pinned.py", "test_sim_teleop.py"),
    "sim/teleop": ("test_sim_teleop_pinned.py", "test_sim_teleop.py", "test_teleop_pinned.py",
                   "test_envs_teleop.py"),
    "tasks/teleop/task": ("test_teleop_pinned.py", "test_envs_teleop.py",
                          "test_sim_teleop_pinned.py", "test_score_teleop.py"),
    "tasks/teleop/core": ("test_teleop_pinned.py", "test_envs_teleop.py", "test_score_teleop.py"),
}

#: Seconds a mutant's tests may take before cosmic-ray counts it killed by timeout (a mutant
#: that hangs the loop); the slowest module's tests, recompiling, take about two minutes.
TIMEOUT = 600.0

#: The first HTTP worker's port on localhost (``--workers N`` uses N ports from it).
WORKER_PORT = 9876


def worker_urls(workers: int) -> list[str]:
    """The localhost URLs of ``workers`` HTTP workers."""
    return [f"http://localhost:{WORKER_PORT + i}" for i in range(workers)]


def config_text(workers: int = 1, modules: Sequence[str] | None = None) -> str:
    """cosmic-ray's configuration (TOML) over ``modules`` (default :data:`MODULES`): the
    local distributor for one worker, its HTTP distributor over :func:`worker_urls` for
    more.

    Raises:
        ValueError: when ``workers`` is below 1, or on a module not in :data:`MODULES`.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    modules = MODULES if modules is None else tuple(modules)
    unknown = [m for m in modules if m not in MODULES]
    if unknown or not modules:
        raise ValueError(f"modules must be some of {', '.join(MODULES)}, got {unknown}")
    paths = ", ".join(f'"haptic_gym/{m}.py"' for m in modules)
    text = (f'[cosmic-ray]\nmodule-path = [{paths}]\ntimeout = {TIMEOUT}\n'
            f'excluded-modules = []\ntest-command = "{sys.executable} -m tools.mutation '
            f'test"\n\n[cosmic-ray.distributor]\n')
    if workers == 1:
        return text + 'name = "local"\n'
    urls = ", ".join(f'"{u}"' for u in worker_urls(workers))
    return text + f'name = "http"\n\n[cosmic-ray.distributor.http]\nworker-urls = [{urls}]\n'



def _module_of(path: str) -> str:
    """A mutated file's key in :data:`MODULES`: its path in the package without ``.py``."""
    return Path(path).with_suffix("").as_posix().split("haptic_gym/", 1)[-1]


def _source(module_path) -> str:
    """A mutated module's source as this checkout has it (report in a checkout of the
    sources the session mutated, not in a worker's, which may be mid-mutation)."""
    path = Path(module_path)
    return (path if path.is_absolute() else ROOT / path).read_text()


def init(session: Path, per_module: int, seed: int, workers: int = 1,
         modules: Sequence[str] | None = None) -> dict[str, int]:
    """Write the configuration (for ``workers`` workers, over ``modules``) and the session,
    then keep a seeded sample of each module's mutants (the others are marked skipped);
    returns the sampled count per module."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    session.mkdir(parents=True, exist_ok=True)
    config, db = session / "cosmic-ray.toml", session / "session.sqlite"
    config.write_text(config_text(workers, modules))
    db.unlink(missing_ok=True)
    subprocess.run(["cosmic-ray", "init", str(config), str(db)], check=True, cwd=ROOT)
    rng = random.Random(seed)
    kept: dict[str, int] = {}
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        by_module: dict[str, list[tuple]] = {}
        for item in work_db.work_items:
            m = item.mutations[0]
            # Ordered by what the mutant is (job ids are random): the same seed, the same sample.
            by_module.setdefault(_module_of(str(m.module_path)), []).append(
                (m.operator_name, m.occurrence, tuple(m.start_pos), tuple(m.end_pos),
                 item.job_id))
        skipped, in_annotations = [], {}
        for module, entries in sorted(by_module.items()):
            # Mutants of postponed annotations are equivalent by construction: not sampled.
            spans = annotation_spans(_source(f"haptic_gym/{module}.py"))
            candidates = [e for e in sorted(entries)
                          if not in_annotation("", e[2], e[3], spans)]
            in_annotations[module] = len(entries) - len(candidates)
            jobs = [entry[-1] for entry in candidates]
            sample = set(rng.sample(jobs, min(per_module, len(jobs))))
            kept[module] = len(sample)
            skipped += [entry[-1] for entry in entries if entry[-1] not in sample]
        work_db.set_multiple_results(skipped, WorkResult(worker_outcome=WorkerOutcome.SKIPPED))
    (session / "sample.json").write_text(json.dumps(
        {"seed": seed, "per_module": per_module, "sampled": kept,
         "mutants": {m: len(j) for m, j in sorted(by_module.items())},
         "annotation_mutants": in_annotations}, indent=1) + "\n")
    return kept


def rerun(session: Path) -> int:
    """Forget the results of the mutants that survived (but for the equivalent ones, inside
    postponed annotations: no test can kill them) or ran out of time, so that ``exec`` tests
    them again against the tests as they are now (after tests were added for the survivors,
    say); returns how many."""
    import sqlite3

    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome

    def equivalent(mutation) -> bool:
        return in_annotation(_source(mutation.module_path), mutation.start_pos,
                             mutation.end_pos)

    with use_db(str(session / "session.sqlite"), WorkDB.Mode.open) as work_db:
        again = [item.job_id for item, result in work_db.completed_work_items
                 if (result.test_outcome == TestOutcome.SURVIVED
                     and not equivalent(item.mutations[0]))
                 or (result.output or "").strip() == "timeout"]
    with sqlite3.connect(session / "session.sqlite") as db:
        db.executemany("DELETE FROM work_results WHERE job_id = ?", [(j,) for j in again])
    return len(again)


def run_tests() -> int:
    """cosmic-ray's test command: the tests of the module it mutated (the one ``git diff``
    names), stopping at the first failure."""
    changed = subprocess.run(["git", "diff", "--name-only", "--", "haptic_gym"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.split()
    modules = [m for m in (_module_of(p) for p in changed) if m in TESTS] or list(MODULES)
    tests = list(dict.fromkeys(f"tests/{t}" for m in modules for t in TESTS[m]))
    return subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                           "no:cacheprovider", *tests], cwd=ROOT).returncode


def annotation_spans(source: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The ``((line, column), (line, column))`` spans of the type annotations of a module
    that postpones its annotations (``from __future__ import annotations``); none for a
    module that evaluates them."""
    tree = ast.parse(source)
    postponed = any(isinstance(node, ast.ImportFrom) and node.module == "__future__"
                    and any(alias.name == "annotations" for alias in node.names)
                    for node in tree.body)
    if not postponed:
        return []
    spans = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            annotation = node.returns
        elif isinstance(node, (ast.arg, ast.AnnAssign)):
            annotation = node.annotation
        else:
            continue
        if annotation is not None:
            spans.append(((annotation.lineno, annotation.col_offset),
                          (annotation.end_lineno, annotation.end_col_offset)))
    return spans


def in_annotation(source: str, start: Sequence[int], end: Sequence[int],
                  spans: list | None = None) -> bool:
    """Whether the source span ``start``-``end`` (cosmic-ray's ``(line, column)`` positions,
    lines from 1) lies inside a type annotation of a module that postpones its annotations:
    such a mutant is equivalent by construction, since nothing evaluates the annotation (numba
    and the dataclasses here take types from values, not from annotations). ``spans``: the
    module's :func:`annotation_spans`, when already computed."""
    spans = annotation_spans(source) if spans is None else spans
    return any(lo <= tuple(start) and tuple(end) <= hi for lo, hi in spans)


#: Test output that says numba refused to compile the mutant.
_COMPILER_REFUSALS = ("TypingError", "NumbaTypeError", "unsupported operand type")


def report(session: Path) -> dict:
    """Kill rate per module of the sampled mutants, and each survivor."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    sample = json.loads((session / "sample.json").read_text())
    modules: dict[str, dict[str, int]] = {}
    survivors = []
    with use_db(str(session / "session.sqlite"), WorkDB.Mode.open) as work_db:
        for item, result in work_db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            mutation = item.mutations[0]
            module = _module_of(str(mutation.module_path))
            row = modules.setdefault(module, {"run": 0, "killed": 0, "survived": 0,
                                              "equivalent": 0, "incompetent": 0,
                                              "killed_by_compiler": 0,
                                              "killed_by_timeout": 0})
            row["run"] += 1
            output = result.output or ""
            if result.test_outcome == TestOutcome.KILLED:
                # Killed, but by numba refusing to compile it (a bit operator on floats, say)
                # or by the time limit, rather than by an assertion: counted apart.
                if any(mark in output for mark in _COMPILER_REFUSALS):
                    row["killed_by_compiler"] += 1
                elif output.strip() == "timeout":
                    row["killed_by_timeout"] += 1
            if result.test_outcome == TestOutcome.SURVIVED:
                row["survived"] += 1
                equivalent = in_annotation(_source(mutation.module_path),
                                           mutation.start_pos, mutation.end_pos)
                row["equivalent"] += equivalent
                survivors.append({"module": module, "job": item.job_id,
                                  "operator": mutation.operator_name,
                                  "line": mutation.start_pos[0],
                                  "function": mutation.definition_name, "diff": result.diff,
                                  "equivalent": "a type annotation (postponed: never "
                                                "evaluated)" if equivalent else None})
            elif result.test_outcome == TestOutcome.INCOMPETENT:
                row["incompetent"] += 1
            else:
                row["killed"] += 1
        pending = work_db.num_work_items - work_db.num_results
    for row in modules.values():
        # Equivalent mutants (a change nothing can observe) are no test's to kill.
        competent = row["run"] - row["incompetent"] - row["equivalent"]
        row["kill_rate"] = row["killed"] / competent if competent else float("nan")
        # A time-out says nothing when the machine was loaded: the rate of the decided ones.
        decided = competent - row["killed_by_timeout"]
        row["kill_rate_decided"] = ((row["killed"] - row["killed_by_timeout"]) / decided
                                    if decided else float("nan"))
    return {**sample, "modules": modules, "survivors": survivors, "pending": pending}


def markdown(result: dict) -> str:
    """The per-module table and the survivors' lines."""
    pending = result.get("pending", 0)
    lines = [f"Mutants of the compiled laws (cosmic-ray; a seeded sample of "
             f"{result['per_module']} per module, seed {result['seed']}"
             + (f"; {pending} of the sample not run yet" if pending else "") + "):", "",
             "| module | mutants | sampled | run | killed (by numba refusing it) | timed out "
             "| survived (equivalent) | kill rate | kill rate without time-outs |",
             "|---|---|---|---|---|---|---|---|---|"]
    for module in [m for m in MODULES if m in result["mutants"]]:  # the session's modules
        row = result["modules"].get(module, {"run": 0, "killed": 0, "killed_by_compiler": 0,
                                             "killed_by_timeout": 0, "survived": 0,
                                             "equivalent": 0,
                                             "kill_rate": float("nan"),
                                             "kill_rate_decided": float("nan")})
        lines.append(f"| `{module}` | {result['mutants'][module]} | "
                     f"{result['sampled'].get(module, 0)} | {row['run']} | "
                     f"{row['killed'] - row['killed_by_timeout']} ({row['killed_by_compiler']}) | "
                     f"{row['killed_by_timeout']} | {row['survived']} "
                     f"({row.get('equivalent', 0)}) | "
                     f"{row['kill_rate']:.2f} | {row.get('kill_rate_decided', float('nan')):.2f} |")
    excluded = result.get("annotation_mutants")
    if excluded:
        lines += ["", f"Left out of the sample: {sum(excluded.values())} mutants inside type "
                  f"annotations, which these modules postpone (never evaluated: equivalent by "
                  f"construction).", ""]
    for s in result["survivors"]:
        lines.append(f"- survived: `{s['module']}.{s['function']}` line {s['line']}, "
                     f"{s['operator']}" + (f" (equivalent: {s['equivalent']})"
                                           if s.get("equivalent") else ""))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.mutation", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", choices=("init", "exec", "rerun", "report", "test", "worker"))
    parser.add_argument("--session", type=Path, default=Path("runs/mutation"))
    parser.add_argument("--per-module", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="with init: HTTP workers on "
                        f"localhost ports {WORKER_PORT}...")
    parser.add_argument("--port", type=int, default=WORKER_PORT, help="with worker")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--readme", type=Path, help="with report: replace the README's "
                        "mutation block")
    parser.add_argument("--modules", nargs="+",
                        help="with init: the modules to mutate (default all; the two-port "
                             "code: " + " ".join(TELEOP_MODULES) + ")")
    parser.add_argument("--block", default="mutation", help="with report and --readme: the "
                        "block to replace (mutation-teleop for the two-port session)")
    args = parser.parse_args(argv)
    if args.command == "test":
        return run_tests()
    if args.command == "worker":
        # cosmic-ray's HTTP worker, mutating and testing this checkout.
        return subprocess.run(["cosmic-ray", "http-worker", "--port", str(args.port)],
                              cwd=ROOT).returncode
    if args.command == "init":
        for option, value in (("--per-module", args.per_module), ("--workers", args.workers)):
            if value < 1:
                print(f"error: {option} must be >= 1", file=sys.stderr)
                return 2
        try:
            kept = init(args.session, args.per_module, args.seed, args.workers, args.modules)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(json.dumps(kept))
        return 0
    if args.command == "rerun":
        print(f"{rerun(args.session)} mutants to test again: run exec")
        return 0
    if args.command == "exec":
        return subprocess.run(["cosmic-ray", "exec", str(args.session / "cosmic-ray.toml"),
                               str(args.session / "session.sqlite")], cwd=ROOT).returncode
    result = report(args.session)
    text = markdown(result)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        from baselines.reporting import replace_block

        replace_block(args.readme, args.block, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
