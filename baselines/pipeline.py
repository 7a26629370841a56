"""The full reproduction as a pipeline: every generated block and record, each step with its
inputs and outputs declared, run by doit.

    python -m baselines.pipeline                 # run what is out of date (2 at a time)
    python -m baselines.pipeline --dry-run       # say what would run, and why, running nothing
    python -m baselines.pipeline references      # the expensive references too, where stale
    python -m baselines.pipeline DOIT-ARGS ...   # anything doit takes (list, info STEP, ...)

Why doit (pydoit): a pipeline of Python commands whose inputs are source files, data and other
steps' outputs, in plain Python, with nothing to install beside it (Snakemake brings a DSL and
dozens of packages; DVC wants its own repository layout and a cache). Its up-to-date check is
pluggable: this one (:class:`ContentChecker`) compares each input's **content** (MD5) with the
content it had when the step last ran, never its modification time, so the state file
(:data:`STATE_FILE`, committed) says the same on every clone: on a fresh clone the shipped
outputs are up to date, and a step reruns when, and only when, an input's content changed.

Two groups of steps (:data:`STEPS`):

- ``main``: the tables, figures, agents, cards and leaderboard (minutes). Their inputs are the
  step's command module and every repository module it imports, directly or not, and the data
  they read.
- ``reference``: the expensive or machine-specific references (the calibration, the learning
  diagnosis, the throughput and latency benches, the soak, the mutation sample). Their inputs
  are their own script and the modules of the model they measure, named with the step (a
  change elsewhere in the library does not make hours of training stale; a change to what they
  measure does). They run only when asked (``references``); ``manual`` ones (the mutation
  sample, which needs worktrees and workers) print their commands instead.

The default run also writes the time each step took (:data:`TIMINGS_FILE`) and the
``pipeline-timings`` block of the reproducing guide.
"""

from __future__ import annotations

import ast
import glob
import hashlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from doit.dependency import FileChangedChecker

ROOT = Path(__file__).resolve().parents[1]
#: The pipeline's state: each step's inputs' content when it last ran (committed).
STATE_FILE = "baselines/results/pipeline-state.json"
#: The seconds each step took when it last ran, and on what machine.
TIMINGS_FILE = "baselines/results/pipeline-timings.json"
#: Generated-looking blocks that no step writes: hand-written text a test checks.
HAND_WRITTEN_BLOCKS = {
    "score-example": "the own-controller guide's example, run by tests/test_score.py",
    "name": "the reproducing guide's own mention of the block syntax",
}
_PACKAGES = ("haptic_gym", "baselines", "agents", "tools")


@dataclass(frozen=True)
class Step:
    """One step of the pipeline.

    Attributes:
        name: the doit task's name.
        command: what runs, after ``python -m``.
        blocks: the generated blocks it writes (README and docs pages).
        outputs: the files it writes (glob patterns, relative to the repository).
        inputs: the data it reads (glob patterns): other steps' outputs, shipped agents.
        code: for a ``main`` step, none (its command module and all it imports are its code);
            for a ``reference`` step, the modules of what it measures.
        group: ``main`` or ``reference``.
        manual: a step that does not run from here (its ``command`` is printed instead).
        cost: what it takes, for the listing.
    """

    name: str
    command: tuple[str, ...]
    blocks: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...] = ()
    code: tuple[str, ...] = ()
    group: str = "main"
    manual: bool = False
    cost: str = ""


def _law_blocks() -> tuple[str, ...]:
    from haptic_gym.sim.laws import pc_names

    return tuple(f"rows-{law}" for law in pc_names())


_SIMULATOR = ("haptic_gym/sim/*.py", "haptic_gym/sim/laws/*.py",
              "haptic_gym/tasks/contact/scenarios.py", "haptic_gym/tasks/contact/splits.py",
              "haptic_gym/tasks/contact/rollout.py", "haptic_gym/tasks/contact/claims.py",
              "haptic_gym/tasks/contact/metrics.py")
_ENV = (*_SIMULATOR, "haptic_gym/tasks/*.py", "haptic_gym/tasks/contact/task.py",
        "haptic_gym/tasks/contact/core.py", "haptic_gym/envs/base.py", "haptic_gym/_threads.py",
        "haptic_gym/tasks/contact/options.py", "haptic_gym/envs/haptic_env.py",
        "haptic_gym/envs/vector.py", "haptic_gym/envs/sb3.py")
_CARDS_AND_AGENTS = ("agents/reference/*", "agents/runs/*/*", "agents/runs/*/*/*",
                     "agents/runs-v1/*/*")


def steps() -> tuple[Step, ...]:
    """The pipeline's steps, in the order the reproducing guide lists them."""
    return (
        Step("calibrate", ("baselines.calibrate", "--json", "baselines/results/calibration.json"),
             (), ("baselines/results/calibration.json",), code=("baselines/calibrate.py",
                                                                *_SIMULATOR),
             group="reference", cost="35 min alone, its record's seconds"),
        Step("calibrate-delay", ("baselines.calibrate", "--continuous-delay", "--json",
                                 "baselines/results/calibration_delay.json", "--readme",
                                 "README.md"),
             ("calibration-delay",), ("baselines/results/calibration_delay.json",),
             code=("baselines/calibrate.py", *_SIMULATOR), group="reference",
             cost="30 min alone, its record's seconds"),
        Step("calibrate-profile", ("baselines.calibrate", "--delay-profile", "--json",
                                   "baselines/results/calibration_profile.json", "--readme",
                                   "README.md"),
             ("calibration-profile",), ("baselines/results/calibration_profile.json",),
             inputs=("baselines/results/calibration.json",),
             code=("baselines/calibrate.py", *_SIMULATOR), group="reference",
             cost="a few minutes"),
        Step("calibrate-predictions", ("baselines.calibrate", "--predictions", "--json",
                                       "baselines/results/claims_by_delay.json", "--readme",
                                       "README.md"),
             ("calibration-predictions",), ("baselines/results/claims_by_delay.json",),
             inputs=("baselines/results/calibration.json",
                     "baselines/results/calibration_delay.json"),
             code=("baselines/calibrate.py", *_SIMULATOR), group="reference", cost="3 min"),
        Step("benchmark", ("baselines.benchmark", "--readme", "README.md"),
             ("headline", "benchmark", *_law_blocks(), "returns"),
             ("baselines/results/baselines.md", "baselines/results/baselines.json",
              "baselines/results/claims.json", "baselines/results/returns.md",
              "baselines/results/figures/fig*.png"),
             inputs=("baselines/results/calibration.json",), cost="minutes"),
        Step("maps", ("baselines.maps", "--readme", "README.md"), ("maps", "zwidth"),
             ("baselines/results/maps.json", "baselines/results/figures/map_*.png"),
             cost="minutes"),
        Step("teleop", ("baselines.teleop", "--cards", "--readme", "README.md"),
             ("teleop-predictions", "teleop-rows", "teleop-stabilisers", "teleop-leaderboard",
              "teleop-leaderboard-v5", "teleop-position-position"),
             ("baselines/results/teleop.json", "baselines/results/figures/teleop_*.png",
              "baselines/results/cards/teleop/*/card.json",
              "baselines/results/cards/teleop/*/card.md",
              "baselines/results/cards/teleop-v5/*/card.json",
              "baselines/results/cards/teleop-v5/*/card.md"),
             inputs=("agents/teleop/*/*",), cost="a few minutes"),
        Step("agents-evaluate", ("agents.evaluate", "--agent", "agents/reference", "--seeds",
                                 "20", "--readme", "README.md", "--json",
                                 "baselines/results/agents.json"),
             ("agents",), ("baselines/results/agents.json",), inputs=("agents/reference/*",),
             cost="minutes"),
        Step("agents-report", ("agents.report", "agents/runs/*", "--readme", "README.md",
                               "--json", "baselines/results/report.json", "--figures",
                               "agents/figures"),
             ("report",), ("baselines/results/report.json", "agents/figures/iqm.png",
                           "agents/figures/profiles.png"),
             inputs=("agents/runs/*/*", "agents/runs/*/*/*"), cost="minutes"),
        Step("agents-figures", ("agents.figures", "--curves", "agents/runs/*", "--policy",
                                "agents/reference", "--out", "agents/figures", "--readme",
                                "README.md"),
             ("curves",), ("agents/figures/learning_curves.png",
                           "agents/figures/policy_damping.png"),
             inputs=_CARDS_AND_AGENTS, cost="about a minute"),
        Step("cards", ("tools.cards", "--readme", "README.md"),
             ("leaderboard-top", "leaderboard"),
             ("LEADERBOARD.md", "baselines/results/cards-v4/*/card.json",
              "baselines/results/cards-v4/*/card.md", "baselines/results/figures/profiles_v4.png"),
             inputs=(*_CARDS_AND_AGENTS, "baselines/results/cards-v4/submitted/*/card.json",
                     "haptic_gym/references/references-v4.json"),
             cost="a few minutes"),
        Step("validity", ("tools.validity", "--readme", "README.md"), ("validity",),
             ("baselines/results/validity.json",),
             inputs=("baselines/results/cards-v4/*/card.json",),
             cost="a few minutes: 4000 episodes of the laws on both versions"),
        Step("headroom-v4", ("tools.headroom_v4", "--readme", "README.md"), ("headroom-v4",),
             ("baselines/results/headroom_v4.json", "agents/figures/ppo_v1_curves.png",
              "agents/figures/v1_damping.png"),
             inputs=("baselines/results/cards-v4/*/card.json", "agents/runs-v1/*/*",
                     "agents/runs-v1-long/*/*", "haptic_gym/references/ceiling-v4.json",
                     "haptic_gym/references/known-hand-constant.json",
                     "haptic_gym/references/references-v4.json"),
             cost="a minute: the references' v4 scores, the known-hand constant on 100 "
                  "held-out episodes, the -v1 runs' curves and dampings"),
        Step("headroom", ("agents.headroom", "--readme", "README.md"),
             ("headroom", "headroom-top"),
             ("baselines/results/headroom.json", "agents/figures/headroom.png"),
             inputs=("agents/reference/*", "agents/variants/*/*/*",
                     "haptic_gym/references/*.json"),
             cost="about 15 min: 13 learned runs on 401 episodes"),
        Step("variants", ("agents.variants", "--readme", "README.md"), ("variants",),
             ("baselines/results/variants.json",), inputs=("agents/variants/*/*/*",),
             cost="a few minutes"),
        Step("ablations-v1", ("agents.variants", "--root", "agents/ablations-v1", "--budget",
                              "2007040", "--split-episodes", "0", "--json",
                              "baselines/results/ablations_v1.json", "--readme", "README.md",
                              "--block", "ablations-v1"), ("ablations-v1",),
             ("baselines/results/ablations_v1.json",), inputs=("agents/ablations-v1/*/*/*",),
             cost="seconds"),
        Step("training-compare", ("tools.bench_training", "--compare-runs",
                                  "shipped (8 envs)=agents/throughput/shipped/*",
                                  "large batch (64 envs)=agents/throughput/large/*", "--json",
                                  "baselines/results/training_compare.json", "--readme",
                                  "README.md"),
             ("training-compare",), ("baselines/results/training_compare.json",),
             inputs=("agents/throughput/*/*/*",), cost="seconds"),
        Step("references", ("haptic_gym.score", "--write-references", "--protocol", "v2"), (),
             ("haptic_gym/references/references-v2.json",),
             code=("haptic_gym/score/running.py", "haptic_gym/score/contestants.py",
                   "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="about a minute"),
        Step("references-v4", ("haptic_gym.score", "--write-references", "--protocol", "v4"),
             (), ("haptic_gym/references/references-v4.json",),
             code=("haptic_gym/score/running.py", "haptic_gym/score/contestants.py",
                   "haptic_gym/score/protocol.py", "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="a few minutes (the constant tuned on validation)"),
        Step("cards-v2", ("tools.cards", "--protocol", "v2"), (),
             ("LEADERBOARD-v2.md", "baselines/results/cards/*/card.json",
              "baselines/results/cards/*/card.md"),
             inputs=(*_CARDS_AND_AGENTS, "haptic_gym/references/references-v2.json",
                     "haptic_gym/references/ceiling-v2.json"),
             code=("tools/cards.py", "haptic_gym/score/*.py", "haptic_gym/evaluation/*.py",
                   *_ENV), group="reference",
             cost="a few minutes: protocol v2's board and cards, frozen (its cards replay)"),
        Step("references-v1", ("haptic_gym.score", "--write-references", "--protocol", "v1"),
             (), ("haptic_gym/references/references-v1.json",),
             code=("haptic_gym/score/running.py", "haptic_gym/score/contestants.py",
                   "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="under a minute"),
        Step("training-bench", ("tools.bench_training", "--json",
                                "baselines/results/bench_training.json", "--readme",
                                "README.md"),
             ("training-bench",), ("baselines/results/bench_training.json",),
             code=("tools/bench_training.py", "agents/train.py", "haptic_gym/envs/*.py",
                   "haptic_gym/sim/linalg.py"), group="reference",
             cost="about 10 min, machine-specific (a worktree of the peer commit)"),
        Step("ceiling", ("haptic_gym.headroom", "--protocol", "v2"), (),
             ("haptic_gym/references/ceiling-v2.json",),
             code=("haptic_gym/headroom.py", "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="about 20 min alone, its record's seconds"),
        Step("ceiling-v4", ("tools.ceiling", "--protocol", "v4", "--readme", "README.md"),
             ("ceiling-v4",), ("haptic_gym/references/ceiling-v4.json",
                               "haptic_gym/references/ceiling-v4-plans.npz"),
             inputs=("baselines/results/cards-v4/*/card.json",
                     "haptic_gym/references/references-v4.json", *_CARDS_AND_AGENTS),
             code=("tools/ceiling.py", "tools/cards.py", "haptic_gym/ceiling.py",
                   "haptic_gym/score/contestants.py", "haptic_gym/evaluation/episodes.py",
                   *_ENV), group="reference",
             cost="about half an hour alone, its record's seconds: every shipped row replayed "
                  "and a CMA-ES per held-out episode, started from the previous ceiling's "
                  "plans"),
        Step("known-hand-fit", ("haptic_gym.known_hand",), (),
             ("haptic_gym/references/known-hand-constant.json",),
             code=("haptic_gym/known_hand.py", "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="about 10 min alone, its record's seconds: 2400 "
                                     "episodes x 14 constants"),
        Step("adaptive", ("haptic_gym.adaptive",), (),
             ("haptic_gym/references/identify-then-damp.json",),
             code=("haptic_gym/adaptive.py", "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="about 10 min, its record's seconds"),
        Step("bench", ("tools.bench", "--json", "baselines/results/bench.json", "--readme",
                       "README.md"),
             ("bench",), ("baselines/results/bench.json",),
             code=("tools/bench.py", *_ENV), group="reference",
             cost="several minutes, machine-specific"),
        Step("teleop-bench", ("tools.bench", "--teleop", "--json",
                              "baselines/results/bench_teleop.json", "--readme", "README.md"),
             ("teleop-bench",), ("baselines/results/bench_teleop.json",),
             code=("tools/bench.py", "haptic_gym/tasks/teleop/task.py",
                   "haptic_gym/tasks/teleop/core.py", "haptic_gym/envs/teleop.py",
                   *_ENV), group="reference", cost="about a minute, machine-specific"),
        Step("delay-bench", ("tools.bench", "--fractional-delay", "--readme", "README.md"),
             ("delay-bench",), (), code=("tools/bench.py", *_SIMULATOR),
             group="reference", cost="a few minutes, machine-specific"),
        Step("scoring-bench", ("tools.bench", "--scoring", "--readme", "README.md"),
             ("scoring-bench",), (), code=("tools/bench.py", "haptic_gym/score/*.py",
                                           "haptic_gym/evaluation/episodes.py", *_ENV),
             group="reference", cost="about 5 min, machine-specific"),
        Step("latency", ("agents.export", "agents/reference", "--bench", "--readme",
                         "README.md"),
             ("latency",), ("agents/reference/policy_numpy.npz",),
             inputs=("agents/reference/model.zip",),
             code=("agents/export.py", "haptic_gym/controllers/numpy_policy.py"), group="reference",
             cost="a minute, machine-specific"),
        Step("diagnosis", ("agents.diagnose", "--seeds", "0", "1", "2", "--budget", "2000000",
                           "--readme", "README.md"),
             ("diagnosis",), ("agents/diagnosis/diagnosis.json", "agents/diagnosis/diagnosis.md"),
             code=("agents/diagnose.py", "agents/train.py", *_ENV), group="reference",
             cost="hours"),
        Step("soak", ("tools.soak", "--minutes", "10", "--readme", "README.md"),
             ("soak",), (), code=("tools/soak.py", *_ENV), group="reference",
             cost="10 min"),
        Step("mutation", ("tools.mutation", "report", "--session", "../mutation",
                          "--readme", "README.md"),
             ("mutation",), (),
             code=("tools/mutation.py", *_SIMULATOR, "haptic_gym/tasks/contact/task.py"),
             group="reference", manual=True,
             cost="about an hour on 2 workers: the reproducing guide's commands"),
        Step("mutation-teleop", ("tools.mutation", "report", "--session", "../mutation-teleop",
                                 "--block", "mutation-teleop", "--readme", "README.md"),
             ("mutation-teleop",), (),
             code=("tools/mutation.py", "haptic_gym/sim/channel.py", "haptic_gym/sim/teleop.py",
                   "haptic_gym/tasks/teleop/task.py",
                   "haptic_gym/tasks/teleop/core.py", "haptic_gym/envs/teleop.py"),
             group="reference", manual=True,
             cost="about half an hour on one worker: the reproducing guide's commands"),
    )


def local_imports(module_file: Path) -> set[Path]:
    """The repository's modules ``module_file`` imports, directly or through others (its
    absolute imports of :data:`_PACKAGES`, read from the source, nothing executed)."""
    found: set[Path] = set()
    todo = [module_file]
    while todo:
        tree = ast.parse(todo.pop().read_text())
        names: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
                names |= {f"{node.module}.{alias.name}" for alias in node.names}
        for name in names:
            parts = name.split(".")
            if parts[0] not in _PACKAGES:
                continue
            # The module (or package) itself, and every package above it: importing
            # a.b.c runs a/__init__.py and a/b/__init__.py first.
            base = ROOT.joinpath(*parts)
            candidates = [base.with_suffix(".py"), base / "__init__.py",
                          *(ROOT.joinpath(*parts[:i], "__init__.py") for i in range(1, len(parts)))]
            for path in candidates:
                if path.is_file() and path not in found:
                    found.add(path)
                    todo.append(path)
    return found


def _module_file(module: str) -> Path:
    base = ROOT / module.replace(".", "/")
    return base.with_suffix(".py") if base.with_suffix(".py").is_file() else base / "__init__.py"


def _expand(patterns: Sequence[str]) -> list[str]:
    out: list[str] = []
    for pattern in patterns:
        out += sorted(p for p in glob.glob(pattern, root_dir=ROOT) if (ROOT / p).is_file())
    return list(dict.fromkeys(out))


def step_inputs(step: Step) -> list[str]:
    """Every file ``step`` reads, relative to the repository: its code and its data."""
    if step.group == "main":
        module = _module_file(step.command[0])
        code = {module, *local_imports(module)}
        files = sorted(str(p.relative_to(ROOT)) for p in code)
    else:
        files = _expand(step.code)  # a reference step's code, its patterns expanded
    outputs = set(_expand(step.outputs))
    return [f for f in dict.fromkeys([*files, *_expand(step.inputs)]) if f not in outputs]


class ContentChecker(FileChangedChecker):
    """doit's up-to-date check by content alone: an input is unchanged when its MD5 is the one
    recorded when the step last ran (no modification time is stored or compared, so the
    committed state holds on every clone)."""

    def check_modified(self, file_path: str, file_stat: os.stat_result, state) -> bool:
        return state != _md5(file_path)

    def get_state(self, dep: str, current_state):
        md5 = _md5(dep)
        return None if current_state == md5 else md5


def _md5(path: str) -> str:
    return hashlib.md5(Path(path).read_bytes()).hexdigest()


_TIMINGS_LOCK = threading.Lock()


def _argv(step: Step) -> list[str]:
    """The step's command, its ``agents/runs/*`` patterns expanded as a shell would."""
    argv: list[str] = []
    for word in step.command:
        matches = sorted(glob.glob(word, root_dir=ROOT)) if "*" in word else []
        argv += matches or [word]
    return [sys.executable, "-m", *argv]


def run_step(step: Step) -> bool:
    """Run ``step``'s command in the repository and record how long it took."""
    if step.manual:
        print(f"{step.name} does not run from the pipeline ({step.cost}); its last command: "
              f"python -m {' '.join(step.command)}")
        return False
    started = time.perf_counter()
    result = subprocess.run(_argv(step), cwd=ROOT, check=False)
    seconds = time.perf_counter() - started
    if result.returncode != 0:
        print(f"{step.name} failed (exit {result.returncode})", file=sys.stderr)
        return False
    with _TIMINGS_LOCK:
        path = ROOT / TIMINGS_FILE
        timings = json.loads(path.read_text()) if path.is_file() else {"steps": {}}
        timings["steps"][step.name] = round(seconds, 1)
        timings["machine"] = {"cores": os.cpu_count(), "python": sys.version.split()[0]}
        path.write_text(json.dumps(timings, indent=1, sort_keys=True) + "\n")
    return True


def timings_block() -> str:
    """The ``pipeline-timings`` block: each step's last time, in the order of :func:`steps`."""
    path = ROOT / TIMINGS_FILE
    timings = json.loads(path.read_text()) if path.is_file() else {"steps": {}}
    lines = ["Each step's wall time when it last ran (`python -m baselines.pipeline` writes "
             f"them to `{TIMINGS_FILE}` and this table; "
             f"{timings.get('machine', {}).get('cores', '?')} cores):", "",
             "| step | group | seconds | what it writes |", "|---|---|---|---|"]
    for step in steps():
        seconds = timings["steps"].get(step.name)
        shown = f"{seconds:.0f}" if seconds is not None else f"not timed ({step.cost})"
        writes = ", ".join([*(f"`{b}`" for b in step.blocks if not b.startswith("rows-")),
                            *(["`rows-LAW`"] if any(b.startswith("rows-")
                                                    for b in step.blocks) else [])])
        lines.append(f"| `{step.name}` | {step.group} | {shown} | {writes or '(records only)'} |")
    main = [timings["steps"][s.name] for s in steps()
            if s.group == "main" and s.name in timings["steps"]]
    lines += ["", f"The main group's steps add up to {sum(main):.0f} s; run two at a time, "
                  f"the pipeline takes less."]
    return "\n".join(lines)


def write_timings_block() -> bool:
    from baselines.reporting import replace_block

    replace_block(ROOT / "README.md", "pipeline-timings", timings_block())
    return True


def tasks() -> dict:
    """The doit task generators, one per step, and the timings block after the main ones."""
    out: dict = {}
    produced = {path: step.name for step in steps() if step.group == "reference"
                for path in _expand(step.outputs)}
    for step in steps():
        def task(step: Step = step) -> dict:
            inputs = step_inputs(step)
            spec = {"basename": step.name,
                    "doc": f"{step.group}: {' '.join(step.command[:1])} ({step.cost})",
                    "actions": [(run_step, [step])], "file_dep": inputs, "verbosity": 2}
            if step.group == "main":
                # A main step's targets only: doit runs the step that makes a file before any
                # step that reads it, and a main step must never start an hours-long reference
                # step. A reference output read by a main step is an input by content: when
                # `references` rewrites it, the main step is stale.
                spec["targets"] = _expand(step.outputs)
            else:
                spec["task_dep"] = sorted({produced[f] for f in inputs if f in produced}
                                          - {step.name})
            return spec
        out[f"task_{step.name.replace('-', '_')}"] = task
    main_steps = [s.name for s in steps() if s.group == "main"]

    def task_timings() -> dict:
        return {"basename": "timings", "doc": "main: the pipeline-timings block",
                "actions": [write_timings_block], "task_dep": main_steps,
                "file_dep": [TIMINGS_FILE] if (ROOT / TIMINGS_FILE).is_file() else [],
                "verbosity": 2}
    out["task_timings"] = task_timings
    out["DOIT_CONFIG"] = {"dep_file": STATE_FILE, "backend": "json",
                          "check_file_uptodate": ContentChecker,
                          "default_tasks": [*main_steps, "timings"],
                          "num_process": 2, "par_type": "thread", "verbosity": 2}
    return out


def dry_run() -> int:
    """Print every step, R where it would run and U where it is up to date (doit's ``list
    --status``), running nothing; doit's exit code."""
    from doit.cmd_base import ModuleTaskLoader
    from doit.doit_cmd import DoitMain

    os.chdir(ROOT)
    loader = ModuleTaskLoader(tasks())
    main = DoitMain(loader)
    print("what `python -m baselines.pipeline` would run (R) and what is up to date (U); "
          "reference steps run with `references`:")
    return main.run(["list", "--all", "--status", "--sort", "definition"])


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from doit.cmd_base import ModuleTaskLoader
    from doit.doit_cmd import DoitMain

    parser = argparse.ArgumentParser(
        prog="python -m baselines.pipeline", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Any other arguments go to doit (e.g. `list`, `info STEP`, `run STEP`).")
    parser.add_argument("--dry-run", action="store_true",
                        help="list every step, R where it would run, U where up to date")
    own, rest = parser.parse_known_args(argv)
    os.chdir(ROOT)
    if own.dry_run:
        return dry_run()
    if rest[:1] == ["references"]:
        rest = ["run", *(s.name for s in steps() if s.group == "reference" and not s.manual)]
    return DoitMain(ModuleTaskLoader(tasks())).run(rest)


if __name__ == "__main__":
    sys.exit(main())
