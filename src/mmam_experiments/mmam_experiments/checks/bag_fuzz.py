"""Seeded bag mutations through every bag-reading tool (test/faults/test_bag_fuzz.py).

A mutation (bit flips, a byte set, a truncation, inserted or deleted bytes, an edit of
``metadata.yaml``) is applied to a copy of a base bag, MCAP or sqlite3, and every tool that
reads bags runs on the copy, in this process, exactly as its command line would:

* ``bag_check`` (``--json``), ``estimate_bag`` (``--json``, and ``--recover``),
  ``impulse_experiment --from-bag`` (``--json``) and the ``player`` (its node's constructor,
  which reads the bag and builds the steps) on a recorded lockstep graph run;
* ``identify`` (``--json``) on a PRBS identification bag (the same mutation, re-scaled to it).

Each run is classified against the tool's result on the unmutated bag:

``correct``
    exit 0 and exactly the original result (report, output bag, player steps);
``refused``
    exit != 0 with an ``error: ...`` line on stderr (or bag_check's problems) naming the bag,
    no traceback;
``recovered``
    ``--recover`` only: exit 0, a result that differs, and the problems read past reported
    (``recovered_from``);
``value_change``
    sqlite3 only: exit 0 with a different result, where the bag's messages differ from the
    original only inside row payloads that still decode as valid, canonical messages: the
    documented limit of a format without checksums (docs/bags.md);
``silent``, ``crash``, ``hang``, ``unclear``
    a different result without a reported problem; an exception escaping the tool; no
    answer within ``timeout_s``; a non-zero exit without an error naming the bag. These
    are the failures: none is allowed.

Run it with ``python -m mmam_experiments.checks.bag_fuzz --mutations 1000 --seed 13 [--json]``
(``scripts/fault_bags.sh``).
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json
from mmam_experiments.checks.bag_mutations import Mutation, make_base_bags, make_mutations
from mmam_experiments.checks.bag_tool_runs import CATEGORIES, FAILURES, PlayerTool, ToolRun, bag_messages, classify, tools

__all__ = ["CATEGORIES", "FAILURES", "FuzzResult", "Mutation", "ToolRun", "classify", "make_base_bags",
           "make_mutations", "run_fuzz"]


@dataclasses.dataclass
class FuzzResult:
    """Counts per tool and category, and the failing cases."""
    mutations: int
    seed: int
    counts: dict[str, dict[str, int]]
    by_storage: dict[str, dict[str, dict[str, int]]]
    failures: list[str]
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def markdown(self) -> str:
        """The table of docs/reliability.md ("Bags and tools")."""
        columns = ("correct", "refused", "recovered", "value_change", "silent", "crash", "hang", "unclear")
        lines = ["| tool | storage | " + " | ".join(columns) + " |", "|---|---|" + "---:|" * len(columns)]
        for tool, per_storage in self.by_storage.items():
            for storage, counts in per_storage.items():
                lines.append(f"| {tool} | {storage} | " + " | ".join(str(counts.get(c, 0)) for c in columns) + " |")
        return "\n".join(lines) + "\n"


def run_fuzz(mutations: list[Mutation], base: dict[str, dict[str, Path]], work: Path,
             timeout_s: float = 120.0, progress: bool = False) -> FuzzResult:
    """Every mutation through every tool; counts and failures (with the mutation that caused them)."""
    started = time.monotonic()
    player = PlayerTool()
    runners = tools(player)
    counts: dict[str, dict[str, int]] = {name: dict.fromkeys(CATEGORIES, 0) for name, _b, _r in runners}
    by_storage = {name: {s: dict.fromkeys(CATEGORIES, 0) for s in ("mcap", "sqlite3")} for name, _b, _r in runners}
    failures: list[str] = []
    try:
        references = {(storage, name): run(base[storage][which], work, timeout_s)
                      for storage in base for name, which, run in runners}
        for (storage, name), reference in references.items():
            if reference.crash or reference.hang or reference.result is None:
                raise RuntimeError(f"{name} fails on the unmutated {storage} bag: {reference.crash or reference.err}")
        originals = {(s, w): bag_messages(base[s][w]) or [] for s in base for w in ("graph", "ident")}
        for count, mutation in enumerate(mutations, start=1):
            copies = {}
            for which in ("graph", "ident"):
                copy = work / f"m{mutation.index:05d}_{which}"
                shutil.rmtree(copy, ignore_errors=True)
                shutil.copytree(base[mutation.storage][which], copy)
                mutation.apply(copy)
                copies[which] = copy
            for name, which, run in runners:
                outcome = run(copies[which], work, timeout_s)
                category = classify(outcome, references[(mutation.storage, name)], copies[which], mutation.storage,
                                    originals[(mutation.storage, which)])
                counts[name][category] += 1
                by_storage[name][mutation.storage][category] += 1
                if category in FAILURES:
                    detail = (outcome.crash or outcome.err or outcome.out).strip().splitlines()[-3:]
                    failures.append(f"{name}: {category}: {mutation.describe()}: {' | '.join(detail)}")
            for copy in copies.values():
                shutil.rmtree(copy, ignore_errors=True)
            if progress:
                print(f"bag_fuzz: {count}/{len(mutations)} mutations, {len(failures)} failures", file=sys.stderr,
                      flush=True)
    finally:
        player.close()
    return FuzzResult(len(mutations), -1, counts, by_storage, failures, time.monotonic() - started)


def main(argv: list[str] | None = None) -> int:
    """``python -m mmam_experiments.checks.bag_fuzz``: the fuzz, its table (or JSON), exit 1 on any failure."""
    parser = ArgumentParser(prog="bag_fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--mutations", type=number_in(1, 100_000, integer=True), default=1000,
                        help="mutations, half MCAP, half sqlite3; [1, 100000] (1000)")
    add_standard_options(parser, "seed", "json", "quiet", seed=13)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="mmam_bag_fuzz_") as scratch:
        work = Path(scratch)
        base = make_base_bags(work / "base")
        result = run_fuzz(make_mutations(args.mutations, args.seed), base, work, progress=not args.quiet)
    result.seed = args.seed
    if args.json:
        code = print_json(result.to_dict(), "bag_fuzz")
        if code:
            return code
    else:
        print(f"{result.mutations} mutations (seed {result.seed}), {result.wall_s:.0f} s")
        print(result.markdown(), end="")
        for line in result.failures:
            print(f"FAILURE: {line}")
    return 1 if result.failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
