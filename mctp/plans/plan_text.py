"""The plan file's text: exactly ``json.dumps(doc, indent=INDENT)``, written fast.

With an ``indent`` the standard library encodes in pure Python, item by item; a plan
file is mostly trajectories (tens of thousands of numbers), so that is slow.
:func:`indented_json` gives the same text (the test suite
compares them) by handing every container whose items are all scalars to the C encoder
in one call, with the item separator that carries the next line's indentation, and
laying out only the containers above those leaves itself.
"""

from __future__ import annotations

import json
from itertools import chain

#: Indentation of the plan file (spaces per level).
INDENT = 1

#: Types json writes as one token (and accepts as dict keys).
_SCALARS = (str, int, float, bool, type(None))
#: The same exact types, for tests of many values by their types at once.
_SCALAR_TYPES = frozenset(_SCALARS)
_NUMBER_TYPES = frozenset((int, float))


def indented_json(doc, indent: int = INDENT) -> str:
    """``json.dumps(doc, indent=indent)``, the same text (default separators, ASCII,
    ``NaN``/``Infinity`` allowed, keys in insertion order).

    Parameters
    ----------
    doc
        A JSON document of dicts, lists, tuples, strings, numbers, booleans and ``None``
        (anything else goes to :func:`json.dumps` as it stands, which raises its usual
        ``TypeError``).
    indent
        Spaces per level.
    """
    parts: list[str] = []
    _encode(doc, 0, " " * int(indent), parts, {})
    return "".join(parts)


def _encode(obj, level: int, pad: str, out: list[str], leaf: dict) -> None:
    """Append the text of ``obj`` at nesting ``level`` to ``out``."""
    if isinstance(obj, dict):
        items = obj.items()
        if not obj:
            out.append("{}")
            return
        if not all(isinstance(k, _SCALARS) for k in obj):
            out.append(json.dumps(obj))  # raises json's own TypeError
            return
        values = obj.values()
        open_, close = "{", "}"
    elif isinstance(obj, list | tuple):
        if not obj:
            out.append("[]")
            return
        items = None
        values = obj
        open_, close = "[", "]"
    else:
        out.append(json.dumps(obj))
        return
    inner = "\n" + pad * (level + 1)
    if items is None and _number_rows(obj):
        # rows of numbers (a trajectory's points): one C call for all of them, with the
        # rows' own item separator; numbers hold no brackets, so the row boundaries are
        # found by text and get the outer level's layout
        deeper = inner + pad
        encode = leaf.get(level + 1)
        if encode is None:
            encode = leaf[level + 1] = json.JSONEncoder(separators=("," + deeper, ": ")).encode
        text = encode(obj)[2:-2].replace("]," + deeper + "[", deeper[:-len(pad)] + "],"
                                         + inner + "[" + deeper)
        out.append("[" + inner + "[" + deeper + text + inner + "]\n" + pad * level + "]")
        return
    if _all_scalars(values):
        # a leaf: the C encoder lays it out, with the next line's indentation as separator
        encode = leaf.get(level)
        if encode is None:
            encode = leaf[level] = json.JSONEncoder(separators=("," + inner, ": ")).encode
        text = encode(obj)
        out.append(open_ + inner + text[1:-1] + "\n" + pad * level + close)
        return
    out.append(open_)
    if items is None:
        for k, v in enumerate(values):
            out.append(inner if k == 0 else "," + inner)
            _encode(v, level + 1, pad, out, leaf)
    else:
        for k, (key, v) in enumerate(items):
            out.append(inner if k == 0 else "," + inner)
            out.append(_key(key) + ": ")
            _encode(v, level + 1, pad, out, leaf)
    out.append("\n" + pad * level + close)


def _all_scalars(values) -> bool:
    """Whether every one of ``values`` is a scalar (:data:`_SCALARS`, subclasses too);
    their types are looked at all at once first (a trajectory's times are thousands)."""
    return set(map(type, values)) <= _SCALAR_TYPES or all(isinstance(v, _SCALARS)
                                                          for v in values)


def _number_rows(obj) -> bool:
    """Whether ``obj`` is a non-empty list of non-empty lists of numbers (exactly ``int``
    or ``float``: not booleans), tested type by type in C (the rows are thousands)."""
    return set(map(type, obj)) == {list} and all(obj) and set(
        map(type, chain.from_iterable(obj))) <= _NUMBER_TYPES


def _key(key) -> str:
    """A dict key as json writes it (a string; numbers, booleans and null as text)."""
    return json.dumps(key) if isinstance(key, str) else json.dumps({key: 0})[1:-4]
