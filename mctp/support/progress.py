"""Progress bars for long work, shown on stderr only when asked for and useful."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress_steps(items: Iterable[T], description: str, enabled: bool = True,
                   total: int | None = None) -> Iterator[T]:
    """Yield ``items``, drawing a rich progress bar on stderr when ``enabled``.

    The bar is drawn only when stderr is a terminal, so logs and tests stay clean.
    """
    if not enabled or not sys.stderr.isatty():
        yield from items
        return
    from rich.progress import Progress

    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with Progress(transient=True) as bar:
        task = bar.add_task(description, total=total)
        for item in items:
            yield item
            bar.advance(task)
