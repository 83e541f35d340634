"""The benchmark harness (mmam_common.bench): interleaved passes, the best of each, the command line."""

import json

import pytest

from mmam_common.bench import bench_parser, best_interleaved, print_figures


def test_best_interleaved_runs_the_variants_in_turn_and_keeps_each_ones_least_time():
    calls = []
    times = {"a": iter([3e-6, 1e-6, 2e-6]), "b": iter([5e-6, 6e-6, 4e-6])}

    def timed(name):
        def run(count):
            calls.append((name, count))
            return next(times[name])
        return run

    best = best_interleaved({"a": timed("a"), "b": timed("b")}, 250, 3)
    assert calls == [("a", 250), ("b", 250)] * 3
    assert list(best) == ["a", "b"]
    assert best["a"] == pytest.approx(1.0) and best["b"] == pytest.approx(4.0)


def test_bench_parser_takes_the_count_repeats_and_json_and_refuses_a_count_out_of_range(usage_error):
    parser = bench_parser("bench_x", "a benchmark", "--calls", 10**6, 2000, "calls per pass")
    args = parser.parse_args([])
    assert (args.calls, args.repeats, args.json) == (2000, 5, False)
    args = parser.parse_args(["--calls", "500", "--repeats", "2", "--json"])
    assert (args.calls, args.repeats, args.json) == (500, 2, True)
    assert "argument --calls: must be in [100, 1000000], got 99" in usage_error(parser.parse_args, ["--calls", "99"])
    assert "argument --repeats: must be in [1, 100], got 0" in usage_error(parser.parse_args, ["--repeats", "0"])


def test_print_figures_prints_the_json_object_or_the_line(capsys):
    print_figures({"a_us": 1.5, "ratio": 2.0}, True, "unused")
    assert json.loads(capsys.readouterr().out) == {"a_us": 1.5, "ratio": 2.0}
    print_figures({"a_us": 1.5}, False, "a: 1.5 us")
    assert capsys.readouterr().out == "a: 1.5 us\n"
