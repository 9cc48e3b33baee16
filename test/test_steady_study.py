"""The study's steady-state part without solving: its records through study.json, the continuation rule, the limits."""

import json

import pytest

from finger_tap.optim import default_task
from finger_tap.optim.records import StudyFileError, StudyResults
from finger_tap.optim.steady_records import SteadyRecord, SteadyResults
from finger_tap.optim.steady_report import limits, section
from finger_tap.optim.steady_study import HIGHEST, SteadyPlan
from finger_tap.optim.study import StudyPlan


def record(frequency: float, max_u: float = 0.5, multiplier: float = 0.9) -> SteadyRecord:
    return SteadyRecord(
        frequency=frequency, amplitude=0.31, J=0.01, J1=0.08, J2=0.001, transient_cost=0.011, transient_effort=0.09,
        transient_tracking=0.0012, settled_cost=0.05, settled_multiplier=0.97, largest_multiplier=multiplier,
        recovery_time=1.0, max_u_flexor=0.2, max_u_extensor=max_u, periodicity_error=1e-12, solve_seconds=9.0,
        moduli=(multiplier, 0.01, 0.001, 0.001, 1e-10, 1e-17), transient_rms_deg=(0.6,) * 60,
        periodic_rms_deg=(0.5,) * 60, flexor=(0.05,) + (0.01,) * 14, extensor=(0.3,) + (0.01,) * 14,
        start=(0.0, 10.0, 0.08, 0.09, 0.176, 0.175))


def test_records_round_trip_through_study_json(tmp_path):
    results = StudyResults({"quick": True})
    results.steady = SteadyResults({"frequencies": [6.0]}, [record(6.0)])
    path = tmp_path / "study.json"
    results.write(path)
    back = StudyResults.read(path)
    assert back.steady.records == [record(6.0)] and back.steady.plan == {"frequencies": [6.0]}
    assert back.steady.records[0].start_state().omega == 10.0
    doc = json.loads(path.read_text())
    doc["steady"]["records"][0]["start"] = [0.0, 1.0]
    path.write_text(json.dumps(doc))
    with pytest.raises(StudyFileError, match=r"steady\.records\[0\]\.start must hold the 6 states"):
        StudyResults.read(path)
    doc["steady"]["records"][0]["largest_multiplier"] = "NaN"
    path.write_text(json.dumps(doc))
    with pytest.raises(StudyFileError, match="largest_multiplier must be a finite number"):
        StudyResults.read(path)


def test_the_sweep_continues_upward_until_saturated_or_unstable():
    plan = SteadyPlan.make(StudyPlan.make(default_task()))
    assert plan.frequencies == tuple(2.0 + 0.5 * k for k in range(12)) and plan.step == 0.5
    done = [record(f) for f in plan.frequencies[:3]]
    assert plan.next_frequency(done) == 3.5  # the sweep first
    done = [record(f) for f in plan.frequencies]
    assert plan.next_frequency(done) == 8.0  # then upward
    assert plan.next_frequency([*done, record(8.0, max_u=0.999)]) is None  # saturated
    assert plan.next_frequency([*done, record(8.0, multiplier=1.02)]) is None  # lost stability
    assert plan.next_frequency([record(HIGHEST)]) is not None  # the sweep's own frequencies come first
    assert plan.next_frequency([*done, *(record(f) for f in (8.0, 8.5, 9.0, 9.5, 10.0, 10.5, 11.0, 11.5, 12.0))]) \
        is None  # HIGHEST reached
    quick = SteadyPlan.make(StudyPlan.make(default_task(), quick=True))
    assert quick.next_frequency([record(f) for f in quick.frequencies]) is None


def test_limits_say_up_to_which_frequency_the_rhythm_exists_and_stabilizes_itself():
    records = [record(6.0), record(6.5, multiplier=1.01), record(7.0), record(7.5, max_u=0.996), record(8.0)]
    assert limits(records) == (7.0, 6.0)
    assert limits([record(2.0, max_u=1.0)]) == (None, None)
    results = StudyResults({})
    results.steady = SteadyResults({}, records)
    text = "\n".join(section(results))
    assert "exists up to **7 Hz**" in text and "up to **6 Hz**" in text
    assert "the steady sweep reached its last frequency" in text  # 8 Hz: unsaturated and stable
    assert section(StudyResults({})) == []

