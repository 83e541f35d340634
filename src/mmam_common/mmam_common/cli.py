"""Command-line plumbing shared by every mmam tool: usage errors as one line, exit code 2;
argument types with stated ranges; strict JSON output (never ``NaN``/``Infinity``)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from mmam_common.rig.validation import ParameterError

__all__ = [
    "MAX_SEED",
    "MAX_JOBS",
    "ArgumentParser",
    "fail",
    "int_in_range",
    "number_in",
    "name_list",
    "range_text",
    "spec_type",
    "spec_help",
    "JsonOutputError",
    "json_text",
    "print_json",
    "positive_float",
    "positive_seconds",
    "probability",
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_CONFIG",
    "EXIT_INTERRUPTED",
    "StandardOption",
    "STANDARD_OPTIONS",
    "add_standard_options",
    "split_passthrough",
    "run_tool",
    "finite_or_null",
]

MAX_SEED = 2**32 - 1
"""Largest ``--seed`` a tool takes: numpy's legacy seed range (every seed also fits a SeedSequence)."""
MAX_JOBS = 64
"""Most worker processes a tool starts (``--jobs``)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one ``error: ...`` line and exits 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse hook
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def fail(message: str) -> int:
    """Print ``error: message`` on stderr; return the exit code 2."""
    sys.stderr.write(f"error: {message}\n")
    return 2


# Argument types: each raises argparse.ArgumentTypeError, which ArgumentParser reports as one
# ``error: argument --x: ...`` line.
def int_in_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argument type: an integer in ``[low, high]`` (``high`` None: no upper bound); see :func:`number_in`."""
    parse = number_in(low, high, integer=True)
    return lambda text: int(parse(text))


def number_in(
    low: float | None,
    high: float | None,
    unit: str = "",
    *,
    integer: bool = False,
    low_open: bool = False,
    high_open: bool = False,
) -> Callable[[str], float]:
    """An argument type: a finite number (or integer) in ``[low, high]`` (open ends with ``low_open``, ``high_open``).

    The range is meant to be chosen from physics and written into the option's help (use
    :func:`range_text`); out of it argparse reports ``error: argument --x: must be in ...``.

    Parameters
    ----------
    low, high : float or None
        Inclusive bounds (``None``: unbounded on that side).
    unit : str
        Unit shown in the message.
    integer : bool
        Whole numbers only (returned as ``int``).
    low_open, high_open : bool
        Exclude ``low`` / ``high`` itself.
    """
    text_range = range_text(low, high, unit, low_open=low_open, high_open=high_open)

    def parse(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind} in {text_range}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, in {text_range}, got {text!r}")
        below = low is not None and (value <= low if low_open else value < low)
        above = high is not None and (value >= high if high_open else value > high)
        if below or above:
            raise argparse.ArgumentTypeError(f"must be in {text_range}, got {text}")
        return value

    return parse


def name_list(choices: Sequence[str], *, none: str | None = None) -> Callable[[str], tuple[str, ...]]:
    """An argparse type: ``"a,b"`` -> ``("a", "b")``, each one of ``choices``, none repeated;
    ``none`` (if given) is the word for the empty list."""

    def parse(text: str) -> tuple[str, ...]:
        if none is not None and text.strip() == none:
            return ()
        names = tuple(n.strip() for n in text.split(",") if n.strip())
        if not names or any(n not in choices for n in names) or len(set(names)) != len(names):
            alternatives = f", or {none}" if none is not None else ""
            raise argparse.ArgumentTypeError(f"expected distinct names of {','.join(choices)}{alternatives}; "
                                             f"got {text!r}")
        return names

    return parse


def range_text(
    low: float | None, high: float | None, unit: str = "", *, low_open: bool = False, high_open: bool = False
) -> str:
    """``[low, high] unit`` as printed by :func:`number_in` (and meant for the option's help)."""
    left = "(-inf" if low is None else f"{'(' if low_open else '['}{_number(low)}"
    right = "inf)" if high is None else f"{_number(high)}{')' if high_open else ']'}"
    return f"{left}, {right}" + (f" {unit}" if unit else "")


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:g}"


def spec_type(spec: Any) -> Callable[[str], Any]:
    """An argument type from a :class:`mmam_common.rig.validation.ParamSpec` (its range and type, one place)."""
    integer = type(spec.default) is int
    return number_in(spec.low, spec.high, spec.unit, integer=integer)


def spec_help(spec: Any, text: str | None = None) -> str:
    """The help of an option mirroring a ParamSpec: its description (or ``text``), range and default."""
    return f"{text or spec.description}; {range_text(spec.low, spec.high, spec.unit)} (default {spec.default})"


class JsonOutputError(ValueError):
    """A document that is not valid JSON (a non-finite number, or a type JSON has not)."""


def _non_finite_path(document: Any, path: str = "") -> str | None:
    if isinstance(document, float) and not math.isfinite(document):
        return f"{path or '(top level)'} = {document!r}"
    if isinstance(document, dict):
        for key, value in document.items():
            found = _non_finite_path(value, f"{path}.{key}" if path else str(key))
            if found:
                return found
    if isinstance(document, (list, tuple)):
        for i, value in enumerate(document):
            found = _non_finite_path(value, f"{path}[{i}]")
            if found:
                return found
    return None


def json_text(document: Any, **kwargs: Any) -> str:
    """``json.dumps(document, allow_nan=False)``; raises :class:`JsonOutputError` naming a non-finite value.

    Raises
    ------
    JsonOutputError
        ``... holds a non-finite number at metrics.rms_m = inf`` (NaN and infinities are not
        JSON: Python's ``Infinity``/``NaN`` tokens break strict parsers), or a value JSON cannot hold.
    """
    try:
        return json.dumps(document, allow_nan=False, **kwargs)
    except ValueError:
        where = _non_finite_path(document) or "an unknown place"
        raise JsonOutputError(f"the result holds a non-finite number at {where}: not representable in JSON") from None
    except TypeError as exc:
        raise JsonOutputError(f"the result is not representable in JSON ({exc})") from None


def print_json(document: Any, prog: str = "", **kwargs: Any) -> int:
    """Print ``document`` as one line of strict JSON; return 0, or print ``error: ...`` on stderr and return 1.

    Nothing is printed on stdout when the document cannot be written, so ``--json`` never
    emits non-JSON. ``prog`` prefixes the error message.
    """
    try:
        text = json_text(document, **kwargs)
    except JsonOutputError as exc:
        sys.stderr.write(f"error: {prog + ': ' if prog else ''}{exc}\n")
        return 1
    print(text)
    return 0


positive_float = number_in(0.0, None, low_open=True)
"""An argument type: a finite number > 0 (where no physical range applies, e.g. a pace factor)."""

positive_seconds = number_in(0.0, None, "s", low_open=True)
"""An argument type: a finite time > 0 [s]."""


probability = number_in(0.0, 1.0, high_open=True)
"""An argument type: a probability in [0, 1)."""


# --- The tool layer: exit codes, the standard options, the `--` pass-through, one error mapping.

EXIT_OK = 0
"""The tool did its work (a check: found nothing wrong)."""
EXIT_FAILED = 1
"""The work ran and failed: an experiment step, a check that found a problem, a result that cannot be written."""
EXIT_CONFIG = 2
"""A configuration error: a usage error, a :class:`~mmam_common.rig.validation.ParameterError`, a package's own error
on the given input (docs/architecture.md, "Errors")."""
EXIT_INTERRUPTED = 130
"""SIGINT (128 + 2), as a shell reports it."""


@dataclasses.dataclass(frozen=True)
class StandardOption:
    """One standard option: its flag, its help (one text for every tool) and its argparse settings."""

    flag: str
    help: str
    kwargs: Callable[[Any], dict[str, Any]]
    """argparse settings from the tool's default (``None``: the option's own)."""


STANDARD_OPTIONS: dict[str, StandardOption] = {
    "json": StandardOption("--json", "print one strict JSON object on stdout instead of the text",
                           lambda _default: {"action": "store_true"}),
    "jobs": StandardOption("--jobs", f"worker processes; [1, {MAX_JOBS}] (default: every core)",
                           lambda default: {"type": number_in(1, MAX_JOBS, integer=True), "default": default,
                                            "metavar": "J"}),
    "seed": StandardOption("--seed", f"random seed; [0, {MAX_SEED}]",
                           lambda default: {"type": number_in(0, MAX_SEED, integer=True),
                                            "default": 0 if default is None else default, "metavar": "SEED"}),
    "out": StandardOption("--out", "output directory",
                          lambda default: {"default": default, "metavar": "DIR"}),
    "quiet": StandardOption("--quiet", "no progress output on stderr", lambda _default: {"action": "store_true"}),
    "reference_loop": StandardOption(
        "--reference-loop", "run every case on the reference closed loop (closed_loop.run_case, Python, tens of "
        "times slower) instead of the compiled fast loop: for checking (docs/benchmarks.md, \"The sweeps\")",
        lambda _default: {"action": "store_true"}),
    "cluster": StandardOption(
        "--cluster", "run the sweep's cases on the Dask scheduler at ADDRESS (HOST:PORT or tcp://HOST:PORT; "
        "default: $MMAM_CLUSTER, else the local pool of --jobs): docs/scaling.md",
        lambda _default: {"default": None, "metavar": "ADDRESS"}),
    "resume": StandardOption(
        "--resume", "take the cases an interrupted run of the same sweep finished (kept in ~/.cache/mmam/sweeps "
        "or $MMAM_SWEEP_JOURNAL) instead of running them again", lambda _default: {"action": "store_true"}),
}
"""The options every tool spells the same way (one flag, one help text, one type)."""


def add_standard_options(parser: argparse.ArgumentParser, *names: str, jobs: int | None = None,
                         seed: int | None = None, out: str | None = None, out_holds: str = "",
                         out_required: bool = False) -> None:
    """Declare the standard options ``names`` (keys of :data:`STANDARD_OPTIONS`) on ``parser``.

    Parameters
    ----------
    jobs, seed, out : optional
        The tool's default of ``--jobs`` (None: every core), ``--seed`` (None: 0), ``--out``.
    out_holds : str
        What the tool writes into ``--out`` (shown after the common help, e.g. ``"results.json, step.png"``).
    out_required : bool
        ``--out`` must be given (no default).
    """
    defaults = {"jobs": jobs, "seed": seed, "out": out}
    for name in names:
        option = STANDARD_OPTIONS[name]
        text = option.help
        if name == "out" and out_holds:
            text += f": {out_holds}"
        if name in ("seed", "out") and defaults[name] not in (None, ""):
            text += f" ({defaults[name]})"
        settings = option.kwargs(defaults.get(name))
        if name == "out" and out_required:
            settings = {"required": True, "metavar": "DIR"}
        parser.add_argument(option.flag, help=text, **settings)


def split_passthrough(argv: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """``argv`` (None: ``sys.argv[1:]``) split at the first ``--``: the tool's own arguments, and
    the ones it passes on unread (e.g. a node's ``--ros-args``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--" in args:
        index = args.index("--")
        return args[:index], args[index + 1:]
    return args, []


def run_tool(prog: str, body: Callable[[], int], *, config_errors: tuple[type[BaseException], ...] = (),
             failures: tuple[type[BaseException], ...] = (), interrupted: Callable[[], str] | None = None) -> int:
    """Run a tool's ``body`` with the one error-to-exit-code mapping of docs/architecture.md ("Errors").

    * ``ParameterError`` and ``config_errors`` (each package's error class): one ``error: ...``
      line, :data:`EXIT_CONFIG`;
    * ``JsonOutputError`` (a result JSON cannot hold) and ``failures`` (an experiment step that
      ran and failed): one ``error: ...`` line, :data:`EXIT_FAILED`;
    * ``KeyboardInterrupt``: ``prog: interrupted`` (or ``prog: `` and what ``interrupted()``
      says), :data:`EXIT_INTERRUPTED`.

    Anything else escapes: a traceback is a bug.
    """
    failed: tuple[type[BaseException], ...] = (JsonOutputError, *failures)
    config: tuple[type[BaseException], ...] = (ParameterError, *config_errors)
    try:
        return body()
    except failed as exc:
        sys.stderr.write(f"error: {prog}: {exc}\n" if isinstance(exc, JsonOutputError) else f"error: {exc}\n")
        return EXIT_FAILED
    except config as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: {interrupted() if interrupted else 'interrupted'}\n")
        return EXIT_INTERRUPTED


def finite_or_null(document: Any) -> Any:
    """``document`` with every non-finite float as ``None``: the one way a tool writes a value
    that may be undefined (not simulated, no margin) into JSON. :func:`json_text` refuses any
    other non-finite number."""
    if isinstance(document, float):
        return float(document) if math.isfinite(document) else None
    if isinstance(document, dict):
        return {key: finite_or_null(value) for key, value in document.items()}
    if isinstance(document, (list, tuple)):
        return [finite_or_null(value) for value in document]
    return document
