"""One documentation page per registered Gymnasium id, written from the code at build time.

Each page holds what Gymnasium's environment pages hold: a description, a summary table (action
and observation spaces as instantiated, the servo period, the episode's length, how to make
it), then the sections of :class:`haptic_gym.envs.HapticEnv`'s docstring (physics, spaces,
rewards, starting state, episode end, arguments, info, version history), which every id shares.
The pages are generated, not committed (``docs/environments/*.md`` but ``index.md``).
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import gymnasium as gym

import haptic_gym
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.tasks.contact.splits import RANDOMIZED_RANGES
from haptic_gym.tasks.contact.task import REWARD_TABLE, REWARD_TABLES, RewardWeights
from haptic_gym.tasks.reward import TERMINATION_DOC

#: What each id is for, beyond its scenario's one-line description.
PURPOSE = {
    "HapticGym/WallContact-v0": (
        "The paper's main experiment: the hand pushes the stylus into a stiff wall and holds it "
        "there. Without a PC the contact goes unstable (Fig. 2); the zero-threshold PC "
        "stabilises it with impulsive forces that shake the internal mode (Fig. 3); the "
        "reference-following PCs act smoothly (Figs. 9, 10)."),
    "HapticGym/ActiveWall-v0": (
        "The Fig. 7 probe: an ideal, kinematic probe (no device, no hand dynamics) moved "
        "sinusoidally against a wall of negative damping, so that the port is active by design; "
        "the observed energy after each bounce shows the PO's drift."),
    "HapticGym/Resetting-v0": (
        "The resetting problem (Figs. 11, 12): strokes in a damped field fill the PO with "
        "dissipated energy, so that the zero PC stays idle when the wall contact that follows "
        "goes unstable; a reference-following PC acts in it."),
    "HapticGym/ActiveDisplay-v0": (
        "Intended active behaviour (Sec. IV.2): a held virtual mass lowered under gravity "
        "releases the energy it stored; a PC should let that release through to the hand."),
    "HapticGym/Randomized-v0": (
        "The training mix: each episode draws a hand, a device, a wall and an approach within "
        "its split (``split=\"train\"``, ``\"validation\"`` or ``\"test\"``, the held-out hands)."),
}


# The -v1 ids run the -v0 ids' scenarios under the corrected reward and termination.
for _env_id, _purpose in list(PURPOSE.items()):
    PURPOSE[_env_id.replace("-v0", "-v1")] = (
        _purpose + " Version 1: bounded physical costs and the energy failure (the version "
        "history below); the benchmark's protocol v4 scores it.")


#: Units of the randomised quantities (the device's are factors on the preset).
RANGE_UNITS = {"wall_stiffness": "N/m", "wall_damping": "N s/m", "approach_speed": "m/s",
               "push_depth": "m", "hand_mass": "kg", "hand_stiffness": "N/m",
               "hand_damping": "N s/m"}


def _page_name(env_id: str) -> str:
    name = re.sub(r"(?<!^)(?=[A-Z])", "-", env_id.split("/")[1]).lower()
    return re.sub(r"-+", "-", name)  # Teleop-WallContact: teleop-wall-contact


#: A reST cross-reference role in a docstring (``:mod:`~haptic_gym.sim.plant```).
_ROLE = re.compile(r":(mod|func|class|meth|data|attr|exc|obj):`(~?)([^`]+)`")


def markdown_of_docstring(text: str) -> str:
    """A docstring's reST inline markup as MyST Markdown: each cross-reference role a MyST
    role that links (``{py:mod}`...```), each ``literal`` a Markdown literal, and a Google-style
    ``Raises:`` section a heading with one item per exception."""
    text = _ROLE.sub(lambda m: f"{{py:{m.group(1)}}}`{m.group(2)}{m.group(3)}`", text)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    head, raises, tail = text.partition("\nRaises:\n")
    if not raises:
        return text
    items: list[str] = []
    for line in tail.splitlines():
        entry = re.match(r"    ([A-Za-z_][A-Za-z0-9_.]*): (.*)", line)
        if entry:
            items.append(f"- `{entry.group(1)}`: {entry.group(2)}")
        elif line.strip() and items:
            items[-1] += " " + line.strip()
    return head + "\n\n## Raises\n" + "\n".join(items) + "\n"


def reward_table(table: tuple = REWARD_TABLE, weights: type = RewardWeights) -> str:
    """The reward's terms as a Markdown table, one row per row of ``table`` (default
    :data:`haptic_gym.tasks.contact.task.REWARD_TABLE`), then the termination penalty."""
    rows = ["| term | default weight | per step | what it prices |", "|---|---|---|---|"]
    def cell(text: str) -> str:
        return text.replace("|", "\\|")  # a pipe in a cell, even in a literal, ends the cell

    rows += [f"| `{t.name}` | {t.weight:g} | `{cell(t.formula)}` | {cell(t.doc)} |"
             for t in table]
    rows.append(f"| `termination` | {weights().termination:g} | once, at an unstable end "
                f"| {TERMINATION_DOC} |")
    return "\n".join(rows) + "\n"


def _docstring_sections(env_class: type = HapticEnv, table: str | None = None) -> str:
    """The shared sections of an env class's docstring (Markdown; ``HapticEnv``'s by default),
    its ``Raises`` included, with the reward table after the rewards' section."""
    text = markdown_of_docstring(inspect.cleandoc(env_class.__doc__))
    table = reward_table() if table is None else table
    text = text.replace("\n## Starting State", "\n" + table + "\n## Starting State", 1)
    return text.replace("## ", "### ")


#: What each teleoperation id is for.
TELEOP_PURPOSE = {
    "HapticGym/Teleop-WallContact-v0": (
        "Delayed bilateral teleoperation, fixed: the hand moves the master PHANToM, a 1-DOF "
        "slave follows over a channel of 20 samples (10 ms) each way and meets a 5000 N/m "
        "wall. Without a stabiliser the position-force teleoperator goes unstable in contact; "
        "the wave channel and the time-domain passivity network keep it passive (the "
        "[teleoperation page](../teleoperation.md))."),
    "HapticGym/Teleop-Randomized-v0": (
        "The teleoperation training mix: each episode draws the delay, jitter and loss of "
        "each direction, a hand within its split and a slave."),
}


for _env_id, _purpose in list(TELEOP_PURPOSE.items()):
    TELEOP_PURPOSE[_env_id.replace("-v0", "-v1")] = (
        _purpose + " Version 1: each cost term saturated at its full scale (the version "
        "history below); protocol v5 scores it.")


def teleop_env_page(env_id: str) -> str:
    """The Markdown page of one teleoperation id."""
    from haptic_gym.envs.teleop import TeleopEnv
    from haptic_gym.tasks.teleop.task import (
        CHANNEL_RANGES,
        TELEOP_REWARD_TABLES,
        TeleopRewardWeights,
    )

    env = _make_documented(env_id)
    try:
        core = env.unwrapped.core
        spec = env.spec
        env.reset(seed=0)
        scenario = env.unwrapped.scenario  # the first episode's draws
        rows = [
            ("Action space", f"`{env.action_space}`"),
            ("Observation space", f"`{env.observation_space}`"),
            ("Observation features", ", ".join(f"`{n}`" for n in env.unwrapped.feature_names)),
            ("Servo period", f"{core.servo_dt * 1e3:g} ms ({1 / core.servo_dt:g} Hz) at both "
                             f"sites; one step is `action_repeat` = {core.action_repeat} "
                             "samples"),
            ("Episode", f"{scenario.num_steps * core.servo_dt:.3f} s (truncated at its end)"),
            *_make_rows(env_id, spec),
        ]
    finally:
        env.close()
    table = "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)
    extra = ""
    if env_id.startswith("HapticGym/Teleop-Randomized-"):
        ranges = "\n".join(f"| `{k}` (each direction) | {lo:g} to {hi:g} |"
                           for k, (lo, hi) in CHANNEL_RANGES.items())
        extra = ("\n\n## What each episode draws\n\n`haptic_gym.tasks.teleop.task.CHANNEL_RANGES` "
                 "(uniform), a hand within the split (`haptic_gym.sim.params.HAND_RANGES`, "
                 "log-uniform) and a slave (`haptic_gym.sim.teleop.SLAVE_RANGES`, log-uniform "
                 f"factors):\n\n| quantity | range |\n|---|---|\n{ranges}\n")
    sections = _docstring_sections(TeleopEnv, reward_table(TELEOP_REWARD_TABLES[spec.version],
                                                           TeleopRewardWeights))
    return (f"# {env_id}\n\n{TELEOP_PURPOSE[env_id]} The scenario: {scenario.description}."
            f"\n\n{table}{extra}\n\n{_options_section(env_id)}\n\n"
            f"## The teleoperation environments' shared definition\n\n"
            f"The sections below are those of `haptic_gym.envs.teleop.TeleopEnv`'s docstring, "
            f"which both ids share.\n\n{sections}\n")


def _options_section(env_id: str) -> str:
    """The options every id of the task takes, printed from the task's options record."""
    from haptic_gym.tasks import task_of
    from haptic_gym.tasks.options import options_table

    task = task_of(env_id)
    return (f"## Options\n\n`gymnasium.make(id, **options)` and `make_vec` take these, the "
            f"fields of `{task.options.__module__}.{task.options.__name__}` (the task "
            f"`{task.name}`'s options record; an unknown option is refused by name):\n\n"
            f"{options_table(task.options)}")


def _make_rows(env_id: str, spec) -> list[tuple[str, str]]:
    """The summary rows every id's page ends with: how to make it, its entry points, its
    registered kwargs and its version."""
    return [
        ("Make", f'`gymnasium.make("{env_id}")`, `gymnasium.make_vec("{env_id}", '
                 "num_envs=N)` (native vector env)"),
        ("Entry points", f"`{spec.entry_point}`, `{spec.vector_entry_point}`"),
        ("Registered kwargs", f"`{spec.kwargs}`"),
        ("Version", f"v{spec.version}"),
    ]


def _make_documented(env_id: str) -> gym.Env:
    """``gym.make(env_id)`` without Gymnasium's make-time notice that a frozen ``-v0`` id has
    a newer version: its page documents it on purpose (the build turns warnings into
    errors)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        return gym.make(env_id)


def env_page(env_id: str) -> str:
    """The Markdown page of one registered id."""
    env = _make_documented(env_id)
    try:
        core = env.unwrapped.core
        scenario = core.template
        servo_dt = float(core.servo_dt)
        spec = env.spec
        rows = [
            ("Action space", f"`{env.action_space}`"),
            ("Observation space", f"`{env.observation_space}`"),
            ("Observation features", ", ".join(f"`{n}`" for n in env.unwrapped.feature_names)),
            ("Servo period", f"{servo_dt * 1e3:g} ms ({1 / servo_dt:g} Hz): one step is one "
                             "servo tick (or `action_repeat` ticks)"),
            ("Episode", (f"{scenario.duration:.3f} s of the scenario `{scenario.name}` "
                         "(truncated at its end)")
                        if not env_id.startswith("HapticGym/Randomized-") else
                        ("a wall contact whose length follows the approach speed and push depth "
                         f"drawn (the first draw: {scenario.duration:.3f} s; truncated at its "
                         "end)")),
            *_make_rows(env_id, spec),
        ]
    finally:
        env.close()
    table = "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)
    extra = ""
    if env_id.startswith("HapticGym/Randomized-"):
        ranges = "\n".join(
            f"| `{k}` | {lo:g} to {hi:g} {RANGE_UNITS.get(k, '(a factor on the preset)')} |"
            for k, (lo, hi) in RANDOMIZED_RANGES.items())
        extra = ("\n\n## What each episode draws\n\n"
                 "`haptic_gym.tasks.contact.splits.RANDOMIZED_RANGES`:\n\n"
                 f"| quantity | range |\n|---|---|\n{ranges}\n")
    which = ("Its template, before each episode's draws"
             if env_id.startswith("HapticGym/Randomized-") else "The scenario")
    return (f"# {env_id}\n\n{PURPOSE[env_id]} {which}: {scenario.description}.\n\n"
            f"{table}{extra}\n\n{_options_section(env_id)}\n\n"
            f"## The environments' shared definition\n\n"
            f"The sections below are those of `haptic_gym.envs.HapticEnv`'s docstring, which "
            f"every id shares (the reward table below is this version's).\n\n"
            f"{_docstring_sections(table=reward_table(REWARD_TABLES[spec.version]))}\n")


def write_env_pages(directory: Path) -> list[Path]:
    """Write ``directory/<name>.md`` for each id of :data:`haptic_gym.ENV_IDS` and
    :data:`haptic_gym.TELEOP_ENV_IDS` (only when its text changed, so that Sphinx rebuilds what
    moved)."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for env_id in (*haptic_gym.ENV_IDS, *haptic_gym.TELEOP_ENV_IDS):
        path = directory / f"{_page_name(env_id)}.md"
        text = env_page(env_id) if env_id in haptic_gym.ENV_IDS else teleop_env_page(env_id)
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
        paths.append(path)
    return paths
