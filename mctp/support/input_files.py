"""Reading input files (TOML scenarios and configs; JSON plans, cities and intents) with
one-line errors naming the file."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from mctp.errors import InputError


def read_text(path: str | Path) -> str:
    """The UTF-8 text of the file at ``path``; one line naming it when missing or unreadable."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None


def load_toml(path: str | Path) -> dict:
    """The parsed document of the TOML file at ``path``.

    Raises
    ------
    InputError
        One line naming the file when it is missing, unreadable or malformed.
    """
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{Path(path).name}: malformed TOML: {exc}") from None


def load_json(path: str | Path) -> object:
    """The parsed document of the JSON file at ``path``.

    Raises
    ------
    InputError
        One line naming the file when it is missing, unreadable, malformed or nested too
        deeply to parse.
    """
    text = read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{Path(path).name}: malformed JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"{Path(path).name}: malformed JSON: nested too deeply") from None
