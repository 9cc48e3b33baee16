"""study.json: the schema of issue 3, atomic incremental writes, and resuming after an interruption."""

import dataclasses
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from finger_tap.model import Excitation, default_plant
from finger_tap.model.excitation import BOUND_TOLERANCE
from finger_tap.optim import SolveSettings, default_task
from finger_tap.optim.records import GROUPS, StudyFileError, StudyResults, write_json
from finger_tap.optim.schedule import run_parts
from finger_tap.optim.study import FourierCases, StudyPlan, open_results
from finger_tap.optim.study_outputs import finish

RECORD_KEYS = {"frequency", "amplitude", "mass_scale", "specific_tension", "J", "J1", "J2", "tracking_share",
               "max_u_flexor", "max_u_extensor", "mean_a_flexor", "mean_a_extensor", "max_fiber_speed",
               "rms_error_deg", "amplitude_ratio", "constraint_violation", "solve_seconds", "starts", "J_spread",
               "coefficients", "starts_found"}
TINY = SolveSettings(starts=1, global_evaluations=14, sqp_iterations=3, sqp_rounds=1)


def tiny_plan():
    return StudyPlan(frequencies=(3.0, 5.0), small_amplitude_frequencies=(5.0,), tension_frequencies=(5.0,),
                     tensions=(50.0, 70.0), amplitude=0.31, small_amplitude_fraction=0.25, quick=True,
                     settings=TINY)


class Interrupt:
    """A progress sink that raises KeyboardInterrupt when the n-th solve is said to be done (the resume logic, in
    process; a real Ctrl-C to a real study is :func:`test_ctrl_c_to_a_running_study_keeps_its_finished_cases`)."""

    def __init__(self, at_case: int):
        self.at_case = at_case
        self.lines: list[str] = []

    def __call__(self, line: str) -> None:
        self.lines.append(line)
        if line.startswith(f"[{self.at_case}/"):
            raise KeyboardInterrupt


def _cases(path, client, say):
    """The tiny plan's Fourier cases, resumed from ``path``, run on ``client``."""
    problem = default_plant(), default_task()
    results = open_results(path, tiny_plan(), overwrite=False, say=say)
    run_parts(client, [FourierCases(*problem, tiny_plan(), results)], results, path, say)
    return results


def _unclocked(doc: dict) -> dict:
    return {g: [{k: v for k, v in r.items() if k != "solve_seconds"} for r in doc[g]] for g in GROUPS}


@pytest.mark.slow
def test_interrupted_study_keeps_finished_cases_and_resumes(tmp_path, study_client):
    path = tmp_path / "study.json"
    problem = default_plant(), default_task()
    sink = Interrupt(at_case=3)
    with pytest.raises(KeyboardInterrupt):
        _cases(path, study_client, sink)
    partial = json.loads(path.read_text())
    kept = [(g, r["frequency"]) for g in GROUPS for r in partial[g]]
    # the three said to be done are in the file (the third raised as it was said), the rest cancelled
    assert len(kept) == 3 and (partial["sweep"] == [] or partial["sweep"][0]["frequency"] == 3.0), kept
    assert sum(line.startswith("[") for line in sink.lines) == 3 and not (tmp_path / "study.json.tmp").exists()

    sink = Interrupt(at_case=99)
    results = _cases(path, study_client, sink)
    assert sink.lines[0] == f"resuming {path}: 3 of 6 solves already done"
    assert sink.lines[1].startswith("[4/6] ") and "left" in sink.lines[1]  # a time estimate once a solve is done
    final = {g: [r.to_json() for r in results.cases[g]] for g in GROUPS}
    for group in GROUPS:  # the finished ones are not solved again
        assert all(r in final[group] for r in partial[group]), group
    # and the study is the one run without the interruption, bit for bit
    assert _unclocked(final) == _unclocked(json.loads(path.read_text()))
    uninterrupted = _cases(tmp_path / "again.json", study_client, print)
    assert _unclocked(final) == _unclocked({g: [r.to_json() for r in uninterrupted.cases[g]] for g in GROUPS})

    finish(*problem, results, tmp_path, sink)
    final = json.loads(path.read_text())
    assert set(GROUPS) <= set(final)
    for group in GROUPS:
        assert final[group], group
        for record in final[group]:
            assert set(record) == RECORD_KEYS
            assert len(record["coefficients"]["flexor"]) == 15 == len(record["coefficients"]["extensor"])
            exc = Excitation(record["frequency"], np.array(record["coefficients"]["flexor"]),
                             np.array(record["coefficients"]["extensor"]))
            # the bound on 20000 samples, not the repair's own 1500, within the slack validation allows
            assert exc.bound_violation(samples=20000) <= BOUND_TOLERANCE
            # every start's optimum, the best one the case's (before its repair onto the bound and re-simulation)
            found = record["starts_found"]
            assert len(found) == record["starts"] and all(len(s["linear"]) == 30 for s in found)
            assert min(s["J"] for s in found) == pytest.approx(record["J"], rel=1e-6)
    assert final["mass_50"][0]["mass_scale"] == 0.5
    assert final["small_amplitude"][0]["amplitude"] == pytest.approx(0.0775)
    assert sorted(r["specific_tension"] for r in final["specific_tension"]) == [50.0, 70.0]
    points = final["frequency_response"]["operating_points"]
    assert len(points) >= 3 and {"c": 0.5, "A": 0.5} in [{"c": p["c"], "A": p["A"]} for p in points]
    for p in points:
        assert {"c", "A", "frequencies", "gain", "phase_deg", "bandwidth_3db_hz", "attenuation_6hz_db"} <= set(p)
    criteria = final["max_tapping_frequency"]
    assert {"unsaturated_excitation", "tracking_error", "j2_knee"} <= set(criteria)
    assert all({"definition", "value"} <= set(v) for v in criteria.values())
    report = (tmp_path / "REPORT.md").read_text()
    assert "| claim | paper | finger_tap | rule | verdict |" in report
    for png in ("fig2_3Hz.png", "fig4_costs.png", "fig5_frequency_response.png", "fig6_force_length_velocity.png"):
        assert (tmp_path / png).stat().st_size > 10_000 and f"({png})" in report


def test_another_plan_or_a_damaged_file_is_never_overwritten_silently(tmp_path):
    path = tmp_path / "study.json"
    for text, problem in ((json.dumps({"plan": {"quick": False}, "sweep": []}), "another plan"),
                          ('{"plan": {"quick": tru', "not valid JSON"),
                          (json.dumps({"plan": tiny_plan().describe(), "sweep": [{"frequency": 2.0}]}), "missing")):
        path.write_text(text)
        with pytest.raises(StudyFileError, match=problem):
            open_results(path, tiny_plan(), overwrite=False, say=print)
        assert path.read_text() == text  # untouched
        lines: list[str] = []
        results = open_results(path, tiny_plan(), overwrite=True, say=lines.append)
        assert results.cases["sweep"] == [] and results.plan == tiny_plan().describe()
        backups = list(tmp_path.glob("study.json.*.bak"))
        assert any(b.read_text() == text for b in backups) and "moved to" in lines[0]
        assert not path.exists()


def test_study_file_round_trip(tmp_path):
    from test_optim_criteria import sweep

    from finger_tap.optim.criteria import max_tapping_frequency

    records = sweep([0.2, 0.5, 1.0], [0.1, 0.5, 2.0], [1e-4, 3e-4, 1e-3])
    results = StudyResults(tiny_plan().describe())
    for r in records:
        results.add("sweep", r)
    results.max_tapping_frequency = max_tapping_frequency(records, [])
    results.write(tmp_path / "study.json")
    again = StudyResults.read(tmp_path / "study.json")
    assert again == results


def test_the_file_reads_back_as_written_one_record_per_line(tmp_path):
    """Floats exact (shortest repr), nesting kept; the top-level entries, a part's entries and each record of a
    list of records on their own lines, a record in one line."""
    records = [{"frequency": 2.0, "J": 0.1 + 0.2, "starts_found": [{"J": 1e-300, "linear": [[1.0, -0.0]]}]},
               {"frequency": 2.5, "J": math.pi, "starts_found": []}]
    document = {"plan": {"frequencies": [2.0, 2.5], "quick": False}, "sweep": records, "mass_50": [],
                "steady": {"plan": {"highest": 9.0}, "records": records}, "frequency_response": None}
    path = tmp_path / "study.json"
    write_json(path, document)
    text = path.read_text()
    assert json.loads(text) == document
    lines = text.splitlines()
    for record in records:
        assert lines.count(" " * 2 + json.dumps(record) + ",") + lines.count(" " * 2 + json.dumps(record)) == 1
        assert lines.count(" " * 3 + json.dumps(record) + ",") + lines.count(" " * 3 + json.dumps(record)) == 1
    assert '  "frequencies": [2.0, 2.5],' in lines and ' "mass_50": [],' in lines


def test_a_write_cut_short_leaves_the_file_as_it_was_and_no_temporary_file(tmp_path):
    path = tmp_path / "study.json"
    write_json(path, {"plan": {"quick": True}})
    with pytest.raises(TypeError):  # fails half-way through the document, as Ctrl-C would
        write_json(path, {"plan": {"quick": True}, "sweep": [1.0, object()]})
    assert json.loads(path.read_text()) == {"plan": {"quick": True}}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.json"]


def test_the_starts_optima_round_trip_and_are_checked(tmp_path):
    from test_optim_criteria import record

    from finger_tap.optim.case_metrics import recorded_solution

    optima = (tuple(np.linspace(0.1, 0.3, 30)), tuple(np.linspace(1 / 3, 0.05, 30)))
    case = dataclasses.replace(record(frequency=4.0, J=0.0021), start_costs=(0.0021, 1 / 300), start_optima=optima)
    results = StudyResults(tiny_plan().describe())
    results.add("sweep", case)
    path = tmp_path / "study.json"
    results.write(path)
    again = StudyResults.read(path).cases["sweep"][0]
    assert again == case  # bit for bit: a resumed study starts its steady part from the same points
    solution = recorded_solution(again)
    assert solution.start_costs == (0.0021, 1 / 300) and solution.J == 0.0021
    np.testing.assert_array_equal(np.array(solution.start_optima), np.array(optima))
    np.testing.assert_array_equal(solution.excitation.linear, case.excitation().linear)
    doc = json.loads(path.read_text())
    del doc["sweep"][0]["starts_found"]  # a file written before the starts were kept: read, with none
    path.write_text(json.dumps(doc))
    old = StudyResults.read(path).cases["sweep"][0]
    assert old.start_optima == () and recorded_solution(old) is None
    doc["sweep"][0]["starts_found"] = [{"J": 0.0021, "linear": [0.1] * 29}]
    path.write_text(json.dumps(doc))
    with pytest.raises(StudyFileError, match=r"sweep\[0\]\.starts_found\[0\]\.linear must be a list of 30 numbers"):
        StudyResults.read(path)
    doc["sweep"][0]["starts_found"] = [{"J": "NaN", "linear": [0.1] * 30}]
    path.write_text(json.dumps(doc))
    with pytest.raises(StudyFileError, match=r"starts_found\[0\]\.J must be a finite number"):
        StudyResults.read(path)


def _study(out, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "finger_tap.cli", "study", "--quick", "--max-frequency", "2",
                             "--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(proc: subprocess.Popen, done, timeout: float = 600) -> None:
    deadline = time.monotonic() + timeout
    while not done():  # polls a file, no fixed sleep
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)


@pytest.mark.slow
def test_ctrl_c_to_a_running_study_keeps_its_finished_cases(tmp_path):
    """SIGINT to a real ``finger-tap study`` (its solves on two worker processes) once a case is done, then a rerun
    that resumes."""
    path = tmp_path / "study.json"

    def cases() -> list[dict]:
        try:
            doc = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):  # not written yet (writes are atomic: never half)
            return []
        return [r for g in GROUPS for r in doc.get(g, [])]

    proc = _study(tmp_path, "--workers", "2")
    try:
        _wait_for(proc, lambda: len(cases()) >= 1)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    # 130, or death by SIGINT (CI saw -2 once, after the handled interrupt had been reported): a shell shows 130
    assert proc.returncode in (130, -signal.SIGINT), (out, err)
    assert f"interrupted: finished cases are in {path}; rerun to resume" in err and "Traceback" not in err, err
    finished = cases()
    assert finished and len(finished) < 7 and not (tmp_path / "study.json.tmp").exists(), out
    # the rerun resumes: the finished cases are kept as they were, the others solved
    proc = _study(tmp_path, "--workers", "2")
    try:
        _wait_for(proc, lambda: len(cases()) > len(finished))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert out.splitlines()[0].startswith(f"resuming {path}: "), out
    assert all(record in cases() for record in finished)


@pytest.mark.slow
def test_the_reference_tension_case_is_solved_when_the_sweep_stops_below_its_frequency():
    """`finger-tap study --max-frequency 2` crashed at the 6 Hz reference-tension case: it took the sweep's 6 Hz
    record, which such a sweep does not have."""
    from finger_tap.model import default_plant
    from finger_tap.optim import SolveSettings, default_task
    from finger_tap.optim.study import REFERENCE_TENSION, Case, continued_from, solve_case

    case = Case("specific_tension", 6.0, 0.31)
    assert continued_from(case, StudyPlan.make(default_task(), max_frequency=2.0).cases()) == []
    record = solve_case(default_plant(), default_task(), case, [], SolveSettings.quick())
    assert case.matches(record) and record.specific_tension == REFERENCE_TENSION and record.J > 0
