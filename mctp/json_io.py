"""Reading JSON input files (plans, cities, intents) with one-line errors naming the file."""

from __future__ import annotations

import json
from pathlib import Path

from mctp.errors import InputError


def load_json(path: str | Path) -> object:
    """The parsed document of the JSON file at ``path``.

    Raises
    ------
    InputError
        One line naming the file when it is missing, unreadable, malformed or nested too
        deeply to parse.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path.name}: malformed JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"{path.name}: malformed JSON: nested too deeply") from None
