"""scripts/identify_actuator.sh end to end: recorder + PRBS + lockstep plant processes -> bag -> identify."""

import json
import os
import subprocess
from pathlib import Path

import pytest

from mmam_common.rig.params import load_rig_parameters

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

REPO = Path(__file__).resolve().parents[3]


@pytest.mark.slow
def test_actuator_script_recovers_table1(tmp_path):
    out = tmp_path / "identify_actuator"
    env = dict(os.environ, MMAM_IDENT_WAIT_S="240")
    # 3 s of excitation: 2 s estimation + 1 s validation keeps the run short.
    proc = subprocess.run(
        ["bash", str(REPO / "scripts" / "identify_actuator.sh"), "--out", str(out), "--duration", "3"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=280,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert report["n_samples"] == 1500 and report["late_output_s"] == 0.0
    refined = report["physical_rig_model"]["paper_units"]
    assert refined["Kt1"]["value"] == pytest.approx(0.54376, rel=0.01)
    assert refined["K1"]["value"] == pytest.approx(0.68771, rel=0.01)
    assert refined["B1"]["value"] == pytest.approx(1.8082e-2, rel=0.02)
    assert (out / "bag" / "metadata.yaml").is_file()
    assert len(list((out / "plots").glob("actuator_*.png"))) == 3
    rig = load_rig_parameters(out / "rig_identified.yaml")
    assert rig.K1 == pytest.approx(load_rig_parameters().K1, rel=0.01)
    assert "bag:" in proc.stderr and str(out / "bag") in proc.stderr


def test_script_refuses_bad_options():
    proc = subprocess.run(["bash", str(REPO / "scripts" / "identify_actuator.sh"), "--amplitude", "x"],
                          cwd=REPO, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: argument --amplitude") and proc.stderr.count("\n") == 1
