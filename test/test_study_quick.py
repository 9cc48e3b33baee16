"""`finger-tap study --quick`: the whole pipeline end to end, as CI runs it (under 5 minutes)."""

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import Excitation, default_plant
from finger_tap.model.excitation import BOUND_TOLERANCE
from finger_tap.optim import default_task
from finger_tap.optim.figures import figure_case, png
from finger_tap.optim.records import CaseRecord

pytestmark = pytest.mark.slow


def test_quick_study_end_to_end(tmp_path):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    start = time.perf_counter()
    res = subprocess.run([exe, "study", "--quick", "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert time.perf_counter() - start < 300
    lines = res.stdout.splitlines()
    # one line per solve as it is done, with the time left; each part says when its last was done, the study how
    # long its solves took (its wall time is a target: docs/OPTIMIZATION.md)
    done = [line for line in lines if line.startswith("[")]
    assert done[0].startswith("[1/") and "left" in done[0]
    assert any("] sweep 2 Hz, A = 0.31 rad" in line for line in done)
    for part in ("Fourier cases: 10 solves, the last ", "parametrization comparison: ", "steady state: "):
        assert any(line.startswith(part) and line.endswith(" s into the study") for line in lines), part
    assert any(line.startswith("study: ") and line.endswith(" s") for line in lines)
    doc = json.loads((tmp_path / "study.json").read_text())
    assert [r["frequency"] for r in doc["sweep"]] == [2.0, 4.0, 6.0, 7.0]
    two = doc["sweep"][0]
    assert two["rms_error_deg"] < 0.5 and two["mean_a_extensor"] > 3 * two["mean_a_flexor"]
    for r in (r for g in ("sweep", "small_amplitude") for r in doc[g]):
        exc = Excitation(r["frequency"], np.array(r["coefficients"]["flexor"]), np.array(r["coefficients"]["extensor"]))
        # not the repair's own 1500 samples, which report 0 where the 6 Hz optimum passes the bound by 2.1e-6
        assert exc.bound_violation(samples=20000) <= BOUND_TOLERANCE, r["frequency"]
    # the Fourier-against-free comparison: free optima at the sweep's frequencies, orders 5 and 9 at 6 Hz
    part = doc["parametrization"]
    assert [r["frequency"] for r in part["free"]] == [2.0, 4.0, 6.0, 7.0]
    for fourier, free in zip(doc["sweep"], part["free"], strict=True):
        assert free["ipopt_status"] == "Solve_Succeeded"
        assert free["J"] <= 1.01 * fourier["J"]  # the free problem contains the Fourier one (coarse quick meshes)
    orders = {len(r["coefficients"]["flexor"]): r["J"] for r in part["orders"]}
    assert sorted(orders) == [11, 19] and orders[19] <= 1.001 * doc["sweep"][2]["J"]  # continued from order 7
    assert [w["frequency"] for w in part["warm_starts"]] == [6.0]
    report = (tmp_path / "REPORT.md").read_text()
    assert "Maximum tapping frequency" in report and "mass_sensitivity.png" in report
    # the case figures are drawn on the workers: each the PNG this process draws from the same record
    record = CaseRecord.from_json(doc["sweep"][2], "sweep[2]")
    assert (tmp_path / "fig2_6Hz.png").read_bytes() == png(figure_case, default_plant(), default_task(), record)
    assert "## Parametrization: Fourier series against free excitations" in report
    # the steady-state part: a periodic optimum per sweep frequency (the quick plan is not continued upward)
    steady = doc["steady"]["records"]
    assert [r["frequency"] for r in steady] == [2.0, 4.0, 6.0, 7.0]
    for r, fourier in zip(steady, doc["sweep"], strict=True):
        assert r["transient_cost"] == fourier["J"]  # its starts are the sweep case's: not solved again
        assert r["periodicity_error"] <= 1e-9 and len(r["moduli"]) == 6 and len(r["periodic_rms_deg"]) == 60
        # started from the transient optimum's own steady cycle, never worse
        assert r["J"] <= r["settled_cost"]
        if r["largest_multiplier"] < 1.0:  # played from its start, a stable cycle repeats: 60 steady windows
            rms = r["periodic_rms_deg"]
            assert max(rms) <= 1.05 * min(rms)
    assert "## Steady-state tapping: periodic optima and their stability" in report
    # Fig. 2 per frequency, Figs. 4-6, mass, parametrization, steady state
    assert len(list(tmp_path.glob("*.png"))) == 4 + 4 + 1 + 1
