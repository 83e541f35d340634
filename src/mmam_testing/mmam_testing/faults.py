"""Fault injection for the execution layer's tests (mmam_experiments.execution): picklable
wrappers that a worker process imports from the installed workspace."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["KillOnce", "KillAt", "FailAt", "Recorded"]


class KillOnce:
    """``fn``, but the first process to reach its ``at_call``-th task (counted in that process)
    while ``marker`` does not exist creates ``marker`` and ends itself at once (``os._exit``: a
    worker killed mid-chunk). Every later attempt finds the marker and runs ``fn``: the sweep
    completes wherever the scheduler runs the lost chunk again, whatever the order."""

    def __init__(self, fn: Callable[[Any], Any], marker: str | Path, at_call: int = 2) -> None:
        self.fn, self.marker, self.at_call = fn, str(marker), at_call
        self._calls = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"fn": self.fn, "marker": self.marker, "at_call": self.at_call}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, _calls=0)

    def __call__(self, task: Any) -> Any:
        self._calls += 1
        if self._calls == self.at_call:
            try:
                os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass
            else:
                os._exit(70)
        return self.fn(task)


class KillAt:
    """``fn``, but a process that reaches the task ``at`` while ``marker`` does not exist ends
    itself at once (``os._exit(70)``: a worker killed mid-chunk, whichever worker runs it). With
    ``once``, the dying process first creates ``marker``: every later attempt runs ``fn``;
    without, every attempt dies until the test creates ``marker``."""

    def __init__(self, fn: Callable[[Any], Any], at: Any, marker: str | Path, *, once: bool = True) -> None:
        self.fn, self.at, self.marker, self.once = fn, at, str(marker), once

    def __call__(self, task: Any) -> Any:
        if task == self.at and not os.path.exists(self.marker):
            if self.once:
                Path(self.marker).touch()
            os._exit(70)
        return self.fn(task)


class FailAt:
    """``fn``, raising ``RuntimeError`` on the tasks in ``bad`` while ``unless`` does not exist
    (an interrupted sweep: create ``unless`` to let it finish)."""

    def __init__(self, fn: Callable[[Any], Any], bad: tuple[Any, ...], unless: str | Path) -> None:
        self.fn, self.bad, self.unless = fn, tuple(bad), str(unless)

    def __call__(self, task: Any) -> Any:
        if task in self.bad and not os.path.exists(self.unless):
            raise RuntimeError(f"FailAt: task {task!r}")
        return self.fn(task)


class Recorded:
    """``fn``, appending ``repr(task)`` and a newline to ``log`` for every task it runs."""

    def __init__(self, fn: Callable[[Any], Any], log: str | Path) -> None:
        self.fn, self.log = fn, str(log)

    def __call__(self, task: Any) -> Any:
        with open(self.log, "a", encoding="utf-8") as handle:
            handle.write(f"{task!r}\n")
        return self.fn(task)
