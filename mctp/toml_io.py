"""Reading TOML input files with one-line errors naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path

from mctp.errors import InputError


def load_toml(path: str | Path) -> dict:
    """The parsed document of the TOML file at ``path``.

    Raises
    ------
    InputError
        One line naming the file when it is missing, unreadable or malformed.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path.name}: malformed TOML: {exc}") from None
