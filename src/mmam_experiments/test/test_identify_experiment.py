"""run_identification runs a simulated experiment again when its recorder fell behind."""

from __future__ import annotations

import dataclasses

import pytest

from mmam_experiments.studies import identify_experiment
from mmam_experiments.studies.identify_experiment import RECORDER_ATTEMPTS, IdentificationCase, StepFailed

_CASE = IdentificationCase(experiment="actuator", amplitude_v=1.0, bit_steps=4)


def _fake_runs(monkeypatch, outcomes):
    calls = []

    def once(case, out, *, domain_id, identify_args):
        calls.append(out)
        outcome = outcomes[len(calls) - 1]
        if isinstance(outcome, Exception):
            raise outcome
        return outcome

    monkeypatch.setattr(identify_experiment, "_run_identification_once", once)
    return calls


def test_a_recorder_that_fell_behind_is_run_again_until_it_keeps_up(monkeypatch, tmp_path):
    behind = identify_experiment._RecorderBehind("identify failed ... samples on the grid\nhint: the recorder fell behind")
    calls = _fake_runs(monkeypatch, [behind, behind, {"ok": True}])
    assert identify_experiment.run_identification(_CASE, tmp_path) == {"ok": True}
    assert len(calls) == 3 == RECORDER_ATTEMPTS


def test_it_gives_up_after_the_attempts_with_the_hint(monkeypatch, tmp_path):
    behind = identify_experiment._RecorderBehind("identify failed ... samples on the grid\nhint: the recorder fell behind")
    calls = _fake_runs(monkeypatch, [behind] * RECORDER_ATTEMPTS)
    with pytest.raises(StepFailed, match="hint: the recorder fell behind"):
        identify_experiment.run_identification(_CASE, tmp_path)
    assert len(calls) == RECORDER_ATTEMPTS


def test_other_failures_and_real_rigs_are_not_run_again(monkeypatch, tmp_path):
    calls = _fake_runs(monkeypatch, [StepFailed("the plant node failed")])
    with pytest.raises(StepFailed, match="the plant node failed"):
        identify_experiment.run_identification(_CASE, tmp_path)
    assert len(calls) == 1
    behind = identify_experiment._RecorderBehind("samples on the grid")
    calls = _fake_runs(monkeypatch, [behind, {"ok": True}])
    with pytest.raises(StepFailed, match="samples on the grid"):
        identify_experiment.run_identification(dataclasses.replace(_CASE, real_rig=True), tmp_path)
    assert len(calls) == 1
