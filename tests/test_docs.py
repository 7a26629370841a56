"""The documentation: the site builds with warnings as errors (broken internal links and
references included), every Python example on its pages and in the README runs, every command
it shows names a real tool and real options, every block the main job writes has a page that
holds it, and the README stays a front door."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from haptic_gym.sim.laws import pc_names

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: The README is a front door: what it is, one figure, the Quick start, an example, the
#: headline table, the leaderboard's top lines, links (issue: "at most about 200 lines").
README_MAX_LINES = 200
#: Where the project's commands live; other ``python -m`` commands (pytest, sphinx) are not ours.
OUR_PACKAGES = ("haptic_gym", "baselines", "agents", "tools")


def pages() -> list[Path]:
    """The README and every Markdown page of the docs that is written by hand (the environment
    pages are generated from the code at build time)."""
    generated = set((DOCS / "environments").glob("*-v*.md"))
    return [ROOT / "README.md", *(p for p in sorted(DOCS.rglob("*.md"))
                                  if "_build" not in p.parts and p not in generated)]


def fenced(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def test_the_site_builds_with_warnings_as_errors(tmp_path: Path) -> None:
    out = tmp_path / "html"
    # -W turns every warning into a failure: a docstring autodoc cannot parse, a broken
    # cross-reference or internal link (MyST), an image that is not there, a page outside the
    # toctree.
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
         str(out)], cwd=ROOT, capture_output=True, text=True, env={**os.environ, "CI": "true"})
    assert result.returncode == 0, result.stderr[-4000:]
    assert (out / "index.html").is_file()
    for name in ("wall-contact-v0", "active-wall-v0", "resetting-v0", "active-display-v0",
                 "randomized-v0"):
        page = (out / "environments" / f"{name}.html").read_text()
        assert "Action space" in page and "Observation space" in page
    # Every page renders what the code says: no reST role left as text, the env pages'
    # Raises as a section, the compiled laws in the API reference with their signatures.
    raw_role = re.compile(r":(?:mod|func|class|meth|data|attr|exc|obj):`")
    for html in out.rglob("*.html"):
        if "_modules" not in html.parts:
            assert not raw_role.search(html.read_text()), html
    wall = (out / "environments" / "wall-contact-v0.html").read_text()
    assert 'id="raises"' in wall and "Raises:" not in wall
    api = (out / "api.html").read_text()
    assert 'id="haptic_gym.controllers.classical.Controller.reset"' in api
    assert 'id="haptic_gym.controllers.classical.Controller.force"' in api
    text = re.sub(r"<[^>]+>", "", api)
    assert "Controller(*args" not in text
    # A grouped attribute (``tuning_seed, tuning_episodes: ...``) is one field per name, not a
    # name whose "type" is the other.
    assert not re.search(r"\w+ \(\w+,\) –", text)
    for compiled in ("haptic_gym.sim.passivity.pc_zero_threshold",
                     "haptic_gym.sim.passivity.pc_reference_following",
                     "haptic_gym.sim.tick.tick_env", "haptic_gym.sim.virtual_env.ve_evaluate"):
        assert f'id="{compiled}"' in api, compiled
    assert _undocumented_functions(api) == []
    # The site opens without a network: every page's stylesheets and scripts are its own files.
    external_asset = re.compile(r'(?:href|src)="https?://[^"]+\.(?:css|js)[^"]*"')
    for html in out.rglob("*.html"):
        assert not external_asset.search(html.read_text()), html


def _undocumented_functions(api_html: str) -> list[str]:
    """Every public function (in a documented module's ``__all__``, defined there, compiled or
    not) that has no entry on the API page."""
    import importlib
    import inspect
    import pkgutil

    import haptic_gym

    sys.path.insert(0, str(DOCS))
    try:
        from haptic_docs import compiled_source
    finally:
        sys.path.remove(str(DOCS))
    api_md = (DOCS / "api.md").read_text()
    without_members = set(re.findall(r"\.\. automodule:: (\S+)\n   :no-members:", api_md))
    names = ["haptic_gym", *(m.name for m in pkgutil.walk_packages(haptic_gym.__path__,
                                                                    "haptic_gym."))]
    missing = []
    for name in names:
        if any(p.startswith("_") for p in name.split(".")) or name in without_members:
            continue
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            source = compiled_source(obj) or (obj if inspect.isfunction(obj) else None)
            if source is not None and source.__module__ == name \
                    and f'id="{name}.{attr}"' not in api_html:
                missing.append(f"{name}.{attr}")
    return missing


def test_the_readme_and_pages_link_to_files_that_exist() -> None:
    for page in pages():
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if re.match(r"[a-z]+:", target):
                continue
            assert (page.parent / target).exists(), f"{page.relative_to(ROOT)} links {target}"


def _module_files(code: str) -> tuple[str, str] | None:
    """A block whose first line is ``# NAME.py: ...`` is a file a user saves, not a script."""
    match = re.match(r"# (\w+)\.py:", code)
    return (match.group(1), code) if match else None


def examples(text: str) -> list[tuple[str, str | None]]:
    """A page's Python examples, each with the output the page shows for it: the ``text``
    block that follows it before any other example, or ``None``."""
    blocks = re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)
    out: list[tuple[str, str | None]] = []
    for language, body in blocks:
        if language == "python":
            out.append((body, None))
        elif language == "text" and out and out[-1][1] is None:
            out[-1] = (out[-1][0], body)
    return out


def matches_output(printed: str, expected: str) -> bool:
    """Whether ``printed`` is ``expected``, each ``...`` in it standing for any text on its
    line."""
    pattern = "\n".join(".*".join(re.escape(part) for part in line.split("..."))
                        for line in expected.rstrip("\n").splitlines())
    return re.fullmatch(pattern, printed.rstrip("\n")) is not None


@pytest.mark.parametrize("page", [p for p in pages() if fenced(p.read_text(), "python")],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_example_runs_and_prints_what_the_page_shows(page: Path, tmp_path: Path,
                                                                   monkeypatch) -> None:
    import contextlib
    import io

    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for i, (code, expected) in enumerate(examples(page.read_text())):
        module = _module_files(code)
        if module is not None:
            name, source = module
            unique = f"{name}_{tmp_path.name.replace('-', '_')}"
            (tmp_path / f"{unique}.py").write_text(source)
            __import__(unique)  # the file a user saves imports and defines what it says
            continue
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(code, f"{page.name}[{i}]", "exec"), {"__name__": "__main__"})
        if printed.getvalue():
            assert expected is not None, f"{page.name}[{i}] prints but the page shows nothing"
        if expected is not None:
            assert matches_output(printed.getvalue(), expected), (printed.getvalue(), expected)


def test_an_expected_output_s_ellipsis_stands_for_any_text_on_its_line() -> None:
    assert matches_output("held-out return -167.3\n", "held-out return ...\n")
    assert not matches_output("held-out return -167.3\nmore", "held-out return ...\n")
    assert not matches_output("return -1.0", "return -2.0")
    assert examples("```python\nprint(1)\n```\n```text\n1\n```\n```python\nx = 1\n```\n") == [
        ("print(1)\n", "1\n"), ("x = 1\n", None)]


def _commands() -> dict[str, set[str]]:
    """``{module: {--option, ...}}`` of every ``python -m`` command of ours in a shell block."""
    commands: dict[str, set[str]] = {}
    for page in pages():
        for block in fenced(page.read_text(), "bash"):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.split(" #")[0]
                for part in re.split(r"&&|;|\|", line):
                    match = re.search(r"python -m ([\w.]+)(.*)", part)
                    if match and match.group(1).split(".")[0] in OUR_PACKAGES:
                        options = set(re.findall(r"(?<!\S)(--[a-z][\w-]*)", match.group(2)))
                        commands.setdefault(match.group(1), set()).update(options)
    return commands


HELP_SCRIPT = """
import contextlib, io, json, runpy, sys
out = {}
for module in json.loads(sys.argv[1]):
    buffer = io.StringIO()
    sys.argv = [module, "--help"]
    with contextlib.redirect_stdout(buffer):
        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
        except SystemExit:
            pass
    out[module] = buffer.getvalue()
print(json.dumps(out))
"""


def test_every_command_on_the_pages_names_a_real_tool_and_real_options() -> None:
    commands = _commands()
    assert "haptic_gym.score" in commands and "baselines.benchmark" in commands
    # One process prints every tool's --help (argparse), so the imports are paid once.
    result = subprocess.run([sys.executable, "-c", HELP_SCRIPT, json.dumps(sorted(commands))],
                            cwd=ROOT, capture_output=True, text=True, check=True)
    helps = json.loads(result.stdout.splitlines()[-1])
    for module, options in commands.items():
        assert "usage:" in helps[module], f"python -m {module} --help printed no usage"
        for option in options:
            assert option in helps[module], f"python -m {module} has no {option}"


def _written_blocks() -> set[str]:
    """Every block name a script of the repository writes with ``replace_block``."""
    names = set()
    for script in [*ROOT.glob("baselines/*.py"), *ROOT.glob("agents/*.py"),
                   *ROOT.glob("tools/*.py")]:
        for name in re.findall(r'replace_block\([^,]+,\s*f?"([\w{}-]+)"', script.read_text()):
            names.update({name.replace("{law}", law) for law in pc_names()}
                         if "{law}" in name else {name})
    return names


def test_every_generated_block_has_one_page_that_holds_it() -> None:
    names = _written_blocks()
    assert {"benchmark", "headline", "leaderboard", "leaderboard-top", "report",
            "rows-zero"} <= names
    for name in names:
        holders = [p for p in pages() if f"<!-- {name}:start -->" in p.read_text()
                   and f"<!-- {name}:end -->" in p.read_text()]
        assert len(holders) == 1, f"block {name!r} is held by {holders}"
    # The numbers that moved out of the README are the docs' now; the README keeps the
    # headline and the leaderboard's top lines.
    readme = (ROOT / "README.md").read_text()
    assert "<!-- headline:start -->" in readme and "<!-- leaderboard-top:start -->" in readme
    assert "<!-- benchmark:start -->" not in readme


def test_the_readme_is_a_front_door() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= README_MAX_LINES
    commands = fenced(readme.split("## Quick start")[1].split("\n## ")[0], "bash")
    assert len(commands) == 2  # the main job, the tests
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1].strip() in ci  # CI runs the README's test command verbatim


def test_a_block_is_rewritten_in_whichever_page_holds_it(tmp_path: Path) -> None:
    from baselines.reporting import replace_block

    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- top:start -->\nold\n<!-- top:end -->\n")
    page = tmp_path / "docs" / "guides" / "page.md"
    page.parent.mkdir(parents=True)
    page.write_text("# p\n\n<!-- table:start -->\nold\n<!-- table:end -->\n\ntail\n")
    assert replace_block(readme, "table", "| new |") == [page]
    assert page.read_text() == "# p\n\n<!-- table:start -->\n| new |\n<!-- table:end -->\n\ntail\n"
    assert replace_block(readme, "top", "new") == [readme]
    assert "old" not in readme.read_text()
    with pytest.raises(ValueError, match="missing"):
        replace_block(readme, "missing", "x")
    # A built site's copy of a page is not a page.
    built = tmp_path / "docs" / "_build" / "page.md"
    built.parent.mkdir()
    built.write_text("<!-- table:start -->\n<!-- table:end -->\n")
    assert replace_block(readme, "table", "again") == [page]


def test_the_api_reference_holds_every_public_module() -> None:
    import pkgutil

    import haptic_gym

    modules = ["haptic_gym", *(m.name for m in pkgutil.walk_packages(haptic_gym.__path__,
                                                                      "haptic_gym."))]
    public = [m for m in modules if not any(p.startswith("_") for p in m.split("."))]
    documented = set(re.findall(r"\.\. automodule:: (\S+)", (DOCS / "api.md").read_text()))
    assert [m for m in public if m not in documented] == []
