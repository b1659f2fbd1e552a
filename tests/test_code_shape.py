"""The shape of the code in ``mctp/``: short functions, few parameters, prose without history.

Checked on the source (``ast`` and ``tokenize``), so that a newcomer can read any function
in one screen and the comments say what and why, not when or how it was measured:

* no function (or method, or nested function) is longer than :data:`MAX_LINES` lines,
  from its ``def`` to its last line;
* none takes more than :data:`MAX_PARAMETERS` parameters (``self`` and ``cls`` not
  counted, ``*args`` and ``**kwargs`` counted as one each);
* no comment or docstring names a session, an issue number or the load of the machine
  a figure was measured at, and none keeps a timing log (:data:`HISTORY`).
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "mctp"
SOURCES = sorted(ROOT.rglob("*.py"))

MAX_LINES = 120
MAX_PARAMETERS = 12

#: What history and lab-notebook prose looks like in a comment or a docstring.
HISTORY = re.compile(
    r"\bissues?\s*#?\d+"                 # issue 11, issue #15
    r"|\bsessions?\s+\d+"                 # session 8
    r"|\b(?:this|last|earlier|previous|next) session\b"
    r"|\bat load\s+\d|\bload \d+(?:\.\d+)?(?:-\d+(?:\.\d+)?)?\)"  # (load 1.2), at load 2.3
    r"|\bmachine load\b"
    r"|\bwas \S+ until\b"                 # It was 200 until ...
    r"|\d(?:\.\d+)?\s?s against \d"       # 5.8 s against 8.0 s
    r"|\bCPU s\b",
    re.IGNORECASE)


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def parameter_count(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Parameters of a function, ``self``/``cls`` excluded, ``*a``/``**k`` one each."""
    a = node.args
    names = [p.arg for p in a.posonlyargs + a.args]
    count = len(names) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    return count - (bool(names) and names[0] in ("self", "cls"))


def shape_problems(path: Path, text: str) -> list[str]:
    """``path:line: what`` for every function too long or with too many parameters."""
    out = []
    for node in _functions(ast.parse(text, str(path))):
        lines = node.end_lineno - node.lineno + 1
        if lines > MAX_LINES:
            out.append(f"{path}:{node.lineno}: {node.name} has {lines} lines (> {MAX_LINES})")
        count = parameter_count(node)
        if count > MAX_PARAMETERS:
            out.append(f"{path}:{node.lineno}: {node.name} takes {count} parameters "
                       f"(> {MAX_PARAMETERS})")
    return out


def _docstring_lines(tree: ast.AST) -> set[int]:
    """Lines of the module's, classes' and functions' docstrings."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef
                      | ast.AsyncFunctionDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                lines.update(range(first.lineno, first.end_lineno + 1))
    return lines


def history_problems(path: Path, text: str) -> list[str]:
    """``path:line: text`` for every comment or docstring line that reads as history."""
    docstrings = _docstring_lines(ast.parse(text, str(path)))
    source = text.splitlines()
    out = []
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            rows = [(token.start[0], token.string)]
        elif token.type == tokenize.STRING and token.start[0] in docstrings:
            rows = [(n, source[n - 1]) for n in range(token.start[0], token.end[0] + 1)]
        else:
            continue
        out += [f"{path}:{n}: {line.strip()}" for n, line in rows if HISTORY.search(line)]
    return out


def test_functions_are_short_and_take_few_parameters():
    problems = [p for path in SOURCES for p in shape_problems(path.relative_to(ROOT.parent),
                                                               path.read_text())]
    assert not problems, "\n".join(problems)


def test_comments_and_docstrings_tell_no_history():
    problems = [p for path in SOURCES
                for p in history_problems(path.relative_to(ROOT.parent), path.read_text())]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(("source", "check", "message"), [
    ("def f(" + ", ".join(f"a{k}" for k in range(13)) + "):\n    pass\n", shape_problems,
     "takes 13 parameters"),
    ("def f(self, " + ", ".join(f"a{k}" for k in range(12)) + "):\n    pass\n",
     shape_problems, None),
    ("def f():\n" + "    x = 1\n" * 120, shape_problems, "has 121 lines"),
    ("def f():\n" + "    x = 1\n" * 119, shape_problems, None),
    ('"""Faster since issue 11."""\n', history_problems, "issue 11"),
    ("x = 1  # 5.8 s against 8.0 s (load 1.2)\n", history_problems, "against"),
    ('def f():\n    """It was 200 until the crossover came."""\n', history_problems, "until"),
    ('MESSAGE = "issue 11"\n', history_problems, None),  # a string, not prose: allowed
])
def test_the_checks_catch_a_bad_function(source, check, message):
    """A planted long function, a 13-parameter one and history prose are reported."""
    found = check(Path("mctp/planted.py"), source)
    if message is None:
        assert not found
    else:
        assert found and message in found[0]
