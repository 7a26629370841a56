"""Small helpers shared by the repository's scripts (baselines/, agents/) that write results into
the README and the documentation pages.

A generated block is ``<!-- name:start -->`` ... ``<!-- name:end -->``; the scripts name the
README (``--readme README.md``), and a block lives in the README or in a page of the ``docs/``
folder beside it (the results, baselines, environments and learning pages hold most of them), so
that where a table is shown is the documentation's choice, not the script's.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["block_files", "replace_block"]


def block_files(readme: Path) -> list[Path]:
    """The README and the Markdown pages of the ``docs/`` folder beside it, in a fixed order."""
    docs = readme.parent / "docs"
    pages = sorted(docs.rglob("*.md")) if docs.is_dir() else []
    return [readme, *(page for page in pages if "_build" not in page.parts)]


def _lock(stream) -> None:
    """An exclusive lock on an open file until it is closed (none where ``fcntl`` is missing,
    as on Windows: there run one writer at a time)."""
    try:
        import fcntl
    except ImportError:
        return
    fcntl.flock(stream.fileno(), fcntl.LOCK_EX)


def _replace(content: str, name: str, text: str) -> str:
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    head, rest = content.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{text}\n{end}{tail}"


def replace_block(readme: Path, name: str, text: str) -> list[Path]:
    """Replace the text between ``<!-- name:start -->`` and ``<!-- name:end -->`` in the README
    and in every page of the ``docs/`` folder beside it that holds the block.

    Returns:
        The files rewritten.

    Raises:
        ValueError: if no file holds the block.
    """
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    written = []
    for path in block_files(Path(readme)):
        if not path.is_file():
            continue
        # Read, replace and write under a lock on the page: the pipeline runs steps in
        # parallel, and two of them may rewrite blocks of one page at once.
        with open(path, "r+") as page:
            _lock(page)
            content = page.read()
            if start in content and end in content:
                page.seek(0)
                page.write(_replace(content, name, text))
                page.truncate()
                written.append(path)
    if not written:
        raise ValueError(f"neither {readme} nor a page of {Path(readme).parent / 'docs'} has a "
                         f"{start} ... {end} block")
    return written
