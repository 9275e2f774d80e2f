"""Every ```python block of README.md and docs/*.md runs: the blocks of one file in order, in one namespace, in a
temporary directory. A block preceded by an HTML comment ``<!-- no-run: why -->`` is skipped (a block that needs
a running server or takes more than a few seconds); docs/developer-notes.md documents the marker."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NO_RUN = re.compile(r"<!--\s*no-run\b.*?-->\s*$")
FENCE = re.compile(r"^```python\s*$")


def python_blocks(text: str) -> list[tuple[int, str, bool]]:
    """(line, code, runs) of every ```python block of a Markdown text; ``runs`` is False after a no-run comment."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        if FENCE.match(lines[i]):
            start = i
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            before = next((lines[k] for k in range(start - 1, -1, -1) if lines[k].strip()), "")
            blocks.append((start + 1, "\n".join(lines[start + 1:j]), not NO_RUN.search(before)))
            i = j + 1
        else:
            i += 1
    return blocks


def test_python_blocks_are_found() -> None:
    text = "a\n\n```python\nx = 1\n```\n\n<!-- no-run: needs a server -->\n```python\nserver()\n```\n```bash\nls\n```\n"
    assert python_blocks(text) == [(3, "x = 1", True), (8, "server()", False)]


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_python_blocks_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": f"docs_{page.stem}"}
    for line, code, runs in python_blocks(page.read_text()):
        if not runs:
            continue
        try:
            exec(compile(code, f"{page.relative_to(ROOT)}:{line}", "exec"), namespace)  # noqa: S102
        except Exception as exc:  # the page and line of the block that broke
            raise AssertionError(f"{page.relative_to(ROOT)}, the python block at line {line}: "
                                 f"{type(exc).__name__}: {exc}") from exc
