"""``python -m haptic_gym``: what this install has, the env ids, the PC laws and the tools.

The library (the wheel) holds the envs and the laws; the tools that regenerate the benchmark,
train and report are the repository's (``baselines/``, ``agents/``), listed when they can be
imported (a clone, run from its root).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
from collections.abc import Sequence
from pathlib import Path

#: The library's own commands (in the wheel).
LIBRARY_TOOLS = ("haptic_gym.score",)
#: The repository's tools, by module, in the order a user meets them.
TOOLS = ("baselines.benchmark", "baselines.evaluate", "baselines.figures", "baselines.maps",
         "baselines.calibrate", "baselines.teleop", "baselines.pipeline",
         "agents.sweep", "agents.train", "agents.select", "agents.evaluate", "agents.report",
         "agents.diagnose", "agents.figures", "agents.video", "agents.export",
         "tools.cards", "tools.bench", "tools.soak", "tools.mutation")


def _summary(module: str) -> str | None:
    """The first line of ``module``'s docstring, read without importing it; ``None`` when the
    module is not importable here."""
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None or not Path(spec.origin).is_file():
        return None
    docstring = ast.get_docstring(ast.parse(Path(spec.origin).read_text())) or ""
    return docstring.splitlines()[0] if docstring else ""


def describe() -> str:
    """The listing ``python -m haptic_gym`` prints."""
    import haptic_gym
    from haptic_gym.sim.laws import pc_laws
    from haptic_gym.sim.teleop import STABILISERS
    from haptic_gym.tasks import task_specs

    lines = [f"haptic-gym {haptic_gym.__version__}"]
    for spec in task_specs():
        lines += ["", f"Task {spec.name!r} ({spec.summary}); ids (gymnasium.make, make_vec):"]
        lines += [f"  {env_id:34s} " + " ".join(f"{k}={v}" for k, v in kwargs.items())
                  for env_id, kwargs in spec.env_ids.items()]
        lines.append("  options: " + ", ".join(spec.option_names))
    lines += ["", "Teleoperation stabilisers (stabiliser=..., haptic_gym.sim.teleop):"]
    lines += [f"  {s.name:18s} {s.summary}" for s in STABILISERS.values()]
    lines += ["", "PC laws (pc=..., haptic_gym.sim.laws; plugins by HAPTIC_GYM_PC_LAWS):"]
    lines += [f"  {law.name:18s} {law.summary}" for law in pc_laws()]
    lines += ["", "Commands (python -m <command> --help):"]
    lines += [f"  {module:22s} {_summary(module)}" for module in LIBRARY_TOOLS]
    found = [(module, summary) for module in TOOLS
             if (summary := _summary(module)) is not None]
    lines += ["", "The repository's tools (python -m <tool> --help):"]
    if found:
        lines += [f"  {module:22s} {summary}" for module, summary in found]
    else:
        lines.append("  none here: the tools are the repository's (baselines/, agents/); run "
                     "them from a clone's root")
    lines += ["", "Documentation: docs/ of a clone (python -m sphinx -b html docs "
              "docs/_build/html, then open docs/_build/html/index.html)."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptic_gym", description=describe(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(argv)
    print(describe())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
