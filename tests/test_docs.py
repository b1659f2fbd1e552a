"""The prose for readers: the README's shape, its layer table and commands, the docs' links,
and docs/measurements.md as its script renders it."""

from __future__ import annotations

import argparse
import importlib.util
import re
from pathlib import Path

import pytest

from mctp.cli import build_parser
from tests.test_layering import LAYERS

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
DOCS = REPO / "docs"
MAX_LINES = 450
MAX_WIDTH = 120


def prose_lines(text: str) -> list[tuple[int, str]]:
    """``(line number, line)`` of the lines outside fenced code blocks."""
    out, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            out.append((number, line))
    return out


def section(text: str, title: str) -> str:
    """The body of the ``## title`` section of a markdown text."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    assert match, f"no '## {title}' section"
    return match.group(1)


def layer_path(prefix: str) -> str:
    """How the README names a layer's folder or module: ``mctp/x/`` or ``mctp/x.py``."""
    if prefix == "mctp":
        return "mctp/__init__.py"
    path = prefix.replace(".", "/")
    return f"{path}/" if (REPO / path).is_dir() else f"{path}.py"


def readme_layers() -> list[tuple[str, tuple[str, ...]]]:
    """The rows of the architecture section's layer table: layer and its folders."""
    rows = []
    for line in section(README.read_text(encoding="utf-8"), "Architecture").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or cells[0] in ("layer", "") or set(cells[0]) <= {"-"}:
            continue
        rows.append((cells[0], tuple(re.findall(r"`([^`]+)`", cells[1]))))
    return rows


def subcommands(parser: argparse.ArgumentParser, prefix: str = "mctp") -> list[str]:
    """Every command of the parser as typed: ``mctp city generate``, ``mctp solve``, ..."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.append(f"{prefix} {name}")
                out += subcommands(sub, f"{prefix} {name}")
    return out


def test_readme_is_short():
    """At most 450 lines, none over 120 characters outside code blocks."""
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_LINES
    wide = [(n, len(line)) for n, line in prose_lines(text) if len(line) > MAX_WIDTH]
    assert not wide, f"README lines over {MAX_WIDTH} characters: {wide}"


def test_readme_opens_with_the_two_commands():
    """A fresh machine is set up by ``make demo`` and ``make test``, shown first."""
    text = README.read_text(encoding="utf-8")
    first_block = text.split("```")[1]
    assert "make demo" in first_block and "make test" in first_block


def test_layer_table_is_the_layering_test():
    """The README's layer table lists tests/test_layering.py's LAYERS, bottom up, in order."""
    expected = [(name, tuple(layer_path(p) for p in prefixes)) for name, prefixes in LAYERS]
    assert readme_layers() == expected


def test_every_command_is_in_the_readme():
    """Every subcommand that the ``mctp`` parser has appears in the README."""
    text = README.read_text(encoding="utf-8")
    commands = subcommands(build_parser())
    assert len(commands) > 15
    missing = [c for c in commands if not re.search(rf"{re.escape(c)}(?![\w-])", text)]
    assert not missing, f"commands missing from the README: {missing}"


def anchors(text: str) -> set[str]:
    """GitHub's anchors of a markdown text's headings."""
    out = set()
    for heading in re.findall(r"^#+ (.+)$", text, re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


@pytest.mark.parametrize("page", [README, *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name)
def test_relative_links_resolve(page):
    """Every relative link of the README and the docs names a file (and heading) that exists."""
    text = page.read_text(encoding="utf-8")
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(target)
            continue
        if anchor and file.suffix == ".md" and anchor not in anchors(file.read_text("utf-8")):
            broken.append(target)
    assert not broken, f"{page.name}: broken links {broken}"


def test_docs_name_no_sessions_or_branches():
    """The prose for readers names no sessions, branches or machine loads (unlike code
    comments, :data:`tests.test_code_shape.HISTORY`, the docs may compare timings)."""
    words = re.compile(r"\bsession \d|\bbranch [a-z]|\bload (average )?\d|\bissue \d+", re.I)
    for page in [README, *sorted(DOCS.glob("*.md"))]:
        found = words.findall(page.read_text(encoding="utf-8"))
        assert not found, f"{page.name}: {found}"


def test_measurements_page_is_rendered():
    """docs/measurements.md is exactly what benchmarks/measurements.py renders from its data."""
    spec = importlib.util.spec_from_file_location("measurements",
                                                  REPO / "benchmarks" / "measurements.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = module.load(REPO / "benchmarks" / "measurements.json")
    rendered = module.render(data)
    assert (DOCS / "measurements.md").read_text(encoding="utf-8") == rendered, (
        "docs/measurements.md is stale: run python benchmarks/measurements.py")
    for sec in data["sections"]:
        for fig in sec["figures"]:
            assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", fig["date"]), fig["id"]
            assert fig["command"].strip(), fig["id"]
