"""The ``identify`` tool on bags written with mmam_bag.writer from simulated experiments."""

import json

import numpy as np
import pytest
import yaml

from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriter
from mmam_common.rig.params import load_rig_parameters
from mmam_ident.identify import main
from mmam_ident.models import IdentificationError
from mmam_ident.records import align_on_grid, parse_topic_spec

T_NS = 2_000_000
START_NS = 1_000_000_000


def _header(store, t_ns):
    time_cls = store.types["builtin_interfaces/msg/Time"]
    header_cls = store.types["std_msgs/msg/Header"]
    return header_cls(time_cls(t_ns // 1_000_000_000, t_ns % 1_000_000_000), "")


def write_experiment_bag(path, u, y, experiment="actuator", skip_output=(), jitter_ns=None):
    """Commands stamped t_k with u[k] on the experiment's channel; the sensor stamped t_k with y[k]."""
    store = get_typestore()
    command = store.types["mmam_msgs/msg/ActuatorCommand"]
    lvdt = store.types["mmam_msgs/msg/LvdtStroke"]
    encoder = store.types["mmam_msgs/msg/BaseEncoder"]
    with BagWriter(path, fsync=False) as writer:
        writer.add_topic("/mmam/command", "mmam_msgs/msg/ActuatorCommand")
        sensor = "/mmam/lvdt" if experiment == "actuator" else "/mmam/encoder"
        writer.add_topic(sensor, "mmam_msgs/msg/LvdtStroke" if experiment == "actuator" else "mmam_msgs/msg/BaseEncoder")
        for k in range(u.size):
            t = START_NS + k * T_NS + (0 if jitter_ns is None else int(jitter_ns[k]))
            if k not in skip_output:
                msg = lvdt(_header(store, t), float(y[k])) if experiment == "actuator" else \
                    encoder(_header(store, t), 0, 0.0, float(y[k]))
                writer.write_message(sensor, t + 1000, msg)
            coil, base = (u[k], 0.0) if experiment == "actuator" else (0.0, u[k])
            writer.write_message("/mmam/command", t + 2000, command(_header(store, t), float(coil), float(base)))


@pytest.fixture(scope="module")
def eq20_bag(tmp_path_factory, actuator_experiment):
    u, y0, _, _ = actuator_experiment
    y = y0 + np.random.default_rng(11).normal(0.0, 0.01 * y0.std(), u.size)
    path = tmp_path_factory.mktemp("bags") / "eq20"
    write_experiment_bag(path, u, y)
    return path


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_json_report_on_eq20_data(eq20_bag, capsys, tmp_path, rig):
    params = tmp_path / "rig_identified.yaml"
    code, out, err = _run(capsys, ["--bag", eq20_bag, "--physical", "tf", "--plot", tmp_path / "plots",
                                   "--write-params", params, "--json"])
    assert code == 0, err
    report = json.loads(out)  # exactly one JSON object
    assert set(report["models"]) == {"arx", "armax", "oe"}
    assert report["n_samples"] == 4000 and report["estimation_samples"] == 1000
    fits = {k: m["fit_percent"]["validation_simulation"] for k, m in report["models"].items()}
    assert report["chosen_model"] == max(fits, key=fits.get)
    assert fits["oe"] > 99.0
    paper = report["physical"]["paper_units"]
    assert paper["Kt1"]["value"] == pytest.approx(0.54376, rel=0.01)
    assert paper["K1"]["value"] == pytest.approx(0.68771, rel=0.01)
    assert paper["B1"]["value"] == pytest.approx(1.8082e-2, rel=0.02)
    assert len(report["plots"]) == 3 and all((tmp_path / "plots").glob("actuator_*.png"))
    assert load_rig_parameters(params).Kt1 == pytest.approx(rig.Kt1, rel=0.01)
    assert report["physical_rig_model"] is None


def test_single_model_and_orders_text_output(eq20_bag, capsys):
    code, out, err = _run(capsys, ["--bag", eq20_bag, "--model", "arx", "--na", "3", "--nb", "3", "--physical", "tf"])
    assert code == 0, err
    assert "ARX" in out and "a3=" in out and "OE " not in out
    assert "not matched" in out and "second-order" in out  # na = 3 has no Eq. 20 match


def test_rig_model_refinement_on_the_held_slide_plant(tmp_path, capsys, rig, plant_stroke_run):
    u, y = plant_stroke_run(rig, hold_base=True)
    y += np.random.default_rng(2).normal(0.0, 2e-6, u.size)
    bag = tmp_path / "plant"
    write_experiment_bag(bag, u, y)
    params = tmp_path / "out.yaml"
    code, out, err = _run(capsys, ["--bag", bag, "--model", "oe", "--write-params", params, "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["params_written_from"] == "auto"
    assert report["chosen_structure"] == "slide_held"  # a slide-held bag still picks the rig model
    fits = {k: v["validation_simulation_fit"] for k, v in report["structures"].items()}
    assert fits["fixed_mount"] < fits["slide_held"] - 10
    refined = report["physical_rig_model"]["paper_units"]
    assert refined["Kt1"]["value"] == pytest.approx(0.54376, rel=0.005)
    assert refined["K1"]["value"] == pytest.approx(0.68771, rel=0.005)
    assert report["physical_rig_model"]["validation_simulation_fit"] > 98.0
    assert yaml.safe_load(params.read_text())["table1"]["K1"]["unit"] == "lbf/in"


def test_base_experiment_defaults_to_the_encoder(tmp_path, capsys, base_experiment, rig):
    u, y0, _, _ = base_experiment
    bag = tmp_path / "base"
    write_experiment_bag(bag, u, y0 + np.random.default_rng(1).normal(0, 1e-6, u.size), experiment="base")
    code, out, err = _run(capsys, ["--bag", bag, "--experiment", "base", "--physical", "tf", "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["input"] == "mmam/command:base_voltage" and report["output"] == "mmam/encoder:position"
    assert report["physical"]["si"]["J"]["value"] == pytest.approx(rig.J, rel=0.02)


def test_the_issue_command_line_infers_the_base_from_the_encoder(tmp_path, capsys, base_experiment, rig):
    # identify --bag DIR --input TOPIC --output TOPIC --model arx|armax|oe|all [--plot DIR] --json
    u, y0, _, _ = base_experiment
    bag = tmp_path / "base"
    write_experiment_bag(bag, u, y0 + np.random.default_rng(1).normal(0, 1e-6, u.size), experiment="base")
    code, out, err = _run(capsys, ["--bag", bag, "--input", "mmam/command", "--output", "mmam/encoder",
                                   "--model", "oe", "--plot", tmp_path / "plots", "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["experiment"] == "base" and report["input"] == "mmam/command:base_voltage"
    assert set(report["models"]) == {"oe"} and report["plots"] == [str(tmp_path / "plots" / "base_oe.png")]
    assert report["physical"]["si"]["J"]["value"] == pytest.approx(rig.J, rel=0.02)


def test_topic_without_a_default_field_needs_one():
    with pytest.raises(IdentificationError, match="'mmam/estimate': no default field for this topic; name one"):
        parse_topic_spec("mmam/estimate", "actuator")


@pytest.mark.parametrize(
    ("input_spec", "output_spec", "experiment"),
    [
        (None, None, "actuator"),
        ("mmam/command", "mmam/lvdt", "actuator"),
        ("mmam/command", "/mmam/encoder", "base"),
        ("mmam/command:base_voltage", "mmam/truth", "base"),
        ("mmam/command", "mmam/truth:base_position", "base"),
        ("mmam/command", "mmam/truth:stroke", "actuator"),
    ],
)
def test_infer_experiment(input_spec, output_spec, experiment):
    from mmam_ident.records import infer_experiment

    assert infer_experiment(input_spec, output_spec) == experiment


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--output", "mmam/accel:acceleration"], "has no topic 'mmam/accel'; it has: /mmam/command, /mmam/lvdt"),
        (["--output", "mmam/accel"], "has no topic 'mmam/accel'; it has: /mmam/command, /mmam/lvdt"),
        (["--output", "mmam/lvdt:position"], "no field 'position'"),
        (["--output", "mmam/lvdt:"], "empty field"),
        (["--input", "mmam/estimate"], "has no topic 'mmam/estimate'; it has: /mmam/command, /mmam/lvdt"),
        (["--duration", "1.5"], "no validation data"),
        (["--na", "x"], "expected an integer"),
        (["--model", "bj"], "invalid choice"),
        (["--sample-time", "0.003"], "not on the 3 ms grid"),
        (["--rig", "/nonexistent/rig.yaml"], "cannot read"),
    ],
)
def test_bad_arguments_give_one_error_line(eq20_bag, capsys, argv, match):
    try:
        code, out, err = _run(capsys, ["--bag", eq20_bag, *argv])
    except SystemExit as exc:  # argparse errors
        code, captured = exc.code, capsys.readouterr()
        out, err = captured.out, captured.err
    assert code == 2
    assert out == ""
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert match in err


def test_missing_bag(tmp_path, capsys):
    code, out, err = _run(capsys, ["--bag", tmp_path / "nope"])
    assert code == 2 and "no such bag directory" in err and "Traceback" not in err


def test_gap_and_constant_input_are_refused(tmp_path, capsys, actuator_experiment):
    u, y0, _, _ = actuator_experiment
    write_experiment_bag(tmp_path / "gap", u, y0, skip_output={1500})
    code, _, err = _run(capsys, ["--bag", tmp_path / "gap"])
    assert code == 2 and "misses 1 of 4000 samples" in err and "3.000 s" in err
    write_experiment_bag(tmp_path / "flat", np.ones_like(u), y0)
    code, _, err = _run(capsys, ["--bag", tmp_path / "flat"])
    assert code == 2 and "input is constant" in err
    bad = y0.copy()
    bad[100] = np.nan
    write_experiment_bag(tmp_path / "nan", u, bad)
    code, _, err = _run(capsys, ["--bag", tmp_path / "nan"])
    assert code == 2 and "non-finite" in err


def test_alignment_tolerates_jitter_and_a_late_output_start():
    rng = np.random.default_rng(0)
    k = np.arange(100)
    jitter = rng.integers(-T_NS // 5, T_NS // 5, k.size)
    ts = START_NS + k * T_NS + jitter
    record = align_on_grid(ts, k * 1.0, ts[3:], k[3:] * 10.0, 0.002)
    assert abs(record.t0_ns - (START_NS + 3 * T_NS)) < T_NS // 5
    np.testing.assert_array_equal(record.u, k[3:] * 1.0)
    np.testing.assert_array_equal(record.y, k[3:] * 10.0)
    # A re-published step (same stamp twice) keeps its first sample.
    ts_dup = np.concatenate([ts[:10], ts[9:10], ts[10:]])
    y_dup = np.concatenate([k[:10] * 10.0, [-1.0], k[10:] * 10.0])
    record = align_on_grid(ts, k * 1.0, ts_dup, y_dup, 0.002, duration_s=0.1)
    assert record.y.size == 50 and record.y[9] == 90.0


def test_topic_spec_syntax():
    assert str(parse_topic_spec("mmam/lvdt", "actuator")) == "mmam/lvdt:stroke"
    assert str(parse_topic_spec("/mmam/truth", "base")) == "/mmam/truth:base_position"
    assert str(parse_topic_spec("mmam/truth:tip_position", "base")) == "mmam/truth:tip_position"


def _bench_bag(path, rig, plant_stroke_run, seed=5, noise=0.02):
    """The Eq. 20 bench through the plant (housing on a fixed mount): +/-1 V PRBS, 2 ms, 8 s."""
    u, y = plant_stroke_run(rig, hold_housing=True)
    y += np.random.default_rng(seed).normal(0.0, noise * y.std(), u.size)
    write_experiment_bag(path, u, y)
    return path


@pytest.mark.parametrize("variant", ["table1", "other"])
def test_the_eq20_bench_is_identified_right_with_the_default_options(tmp_path, capsys, rig, plant_stroke_run, variant):
    # Issue 11: the bench's bag, identified as a user would, gives Table 1 (or the other rig's
    # truth) within 1 % (Kt1, K1) and 5 % (total damping c); the structure is chosen from the data.
    import yaml as yaml_module

    from mmam_common.rig.params import default_rig_file

    truth = rig
    rig_file = default_rig_file()
    if variant == "other":
        document = yaml_module.safe_load(default_rig_file().read_text())
        document["table1"]["K1"]["value"] *= 1.12
        document["table1"]["B1"]["value"] *= 0.80
        document["table1"]["Kt1"]["value"] *= 1.08
        document["table1"]["Ke1"]["value"] *= 1.08
        rig_file = tmp_path / "other.yaml"
        rig_file.write_text(yaml_module.safe_dump(document))
        truth = load_rig_parameters(rig_file)
    bag = _bench_bag(tmp_path / "bench", truth, plant_stroke_run)
    params = tmp_path / "written.yaml"
    # identify knows only R1 and m_c of the truth: it is given the nominal rig file
    code, out, err = _run(capsys, ["--bag", bag, "--write-params", params, "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["chosen_structure"] == "fixed_mount"
    si = report["physical_rig_model"]["si"]
    assert si["Kt1"]["value"] == pytest.approx(truth.Kt1, rel=0.01)
    assert si["K1"]["value"] == pytest.approx(truth.K1, rel=0.01)
    c_true = truth.Kt1 * truth.Ke1 / truth.R1 + truth.B1
    assert si["c"]["value"] == pytest.approx(c_true, rel=0.05)
    assert load_rig_parameters(params).K1 == pytest.approx(truth.K1, rel=0.01)


def test_a_bag_no_structure_explains_is_refused(tmp_path, capsys):
    # A third-order system with nothing of the actuator in it: no parameters are written.
    from scipy import signal

    from mmam_ident.prbs import PrbsSignal

    u = PrbsSignal(1.0, 4000).samples()
    bd, ad, _ = signal.cont2discrete(([5e3], [1.0, 30.0, 900.0, 5000.0]), 0.002, method="zoh")
    y = signal.lfilter(np.ravel(bd), ad, u) * 1e-3
    y += np.random.default_rng(3).normal(0.0, 0.01 * y.std(), u.size)
    bag = tmp_path / "other"
    write_experiment_bag(bag, u, y)
    params = tmp_path / "never.yaml"
    code, out, err = _run(capsys, ["--bag", bag, "--write-params", params, "--json"])
    assert code == 1
    assert "no physical structure explains the data" in err and "fixed_mount" in err and "slide_held" in err
    assert not params.exists()
    report = json.loads(out)  # the fits are still reported
    assert report["chosen_structure"] is None and set(report["structures"]) == {"fixed_mount", "slide_held"}
