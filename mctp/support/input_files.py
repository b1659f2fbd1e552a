"""Reading input files (TOML scenarios and configs; JSON plans, cities and intents) with
one-line errors naming the file.

A JSON file may be gzip-compressed (experiment plans are ``.plan.json.gz``): it is
recognised by the gzip magic bytes, whatever its name.
"""

from __future__ import annotations

import gzip
import io
import json
import tomllib
import zlib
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


#: The first two bytes of every gzip stream (RFC 1952).
GZIP_MAGIC = b"\x1f\x8b"


def read_json_text(path: str | Path) -> str:
    """The UTF-8 text of the JSON file at ``path``, decompressed when it is gzip.

    Raises
    ------
    InputError
        One line naming the file when it is missing or unreadable, or, as for a malformed
        JSON file, when its gzip stream is corrupt or truncated.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if data.startswith(GZIP_MAGIC):
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as exc:
            raise InputError(f"{path.name}: malformed JSON: corrupt gzip: {exc}") from None
    try:  # decoded as text mode reads a file (universal newlines), as read_text does
        return io.TextIOWrapper(io.BytesIO(data), encoding="utf-8").read()
    except UnicodeDecodeError as exc:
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
    """The parsed document of the JSON file at ``path`` (plain or gzip, see
    :func:`read_json_text`).

    Raises
    ------
    InputError
        One line naming the file when it is missing, unreadable, malformed (a corrupt gzip
        stream included) or nested too deeply to parse.
    """
    text = read_json_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{Path(path).name}: malformed JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"{Path(path).name}: malformed JSON: nested too deeply") from None
