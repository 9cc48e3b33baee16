"""The Fourier-against-free comparison: its records in study.json, its plan, projection, criteria and a resumed run."""

import dataclasses
import json
import math

import numpy as np
import pytest
from test_optim_criteria import sweep
from test_study_resume import TINY, Interrupt

from finger_tap.model import Excitation, default_plant
from finger_tap.model.excitation import fourier_basis
from finger_tap.optim import default_task, optimize
from finger_tap.optim.case_metrics import case_record
from finger_tap.optim.free_control import MeshSettings
from finger_tap.optim.parametrization_records import FreeRecord, ParametrizationResults, WarmStart, order_of
from finger_tap.optim.parametrization_report import equal_cost_frequency, limits, section
from finger_tap.optim.parametrization_study import (
    ORDERS,
    Comparison,
    ParametrizationPlan,
    fourier_projection,
    open_part,
    order_start,
    solve_free,
    with_order,
)
from finger_tap.optim.records import StudyFileError, StudyResults
from finger_tap.optim.schedule import run_parts
from finger_tap.optim.study import StudyPlan
from finger_tap.optim.study_outputs import finish

TASK = default_task()


def free(frequency=6.0, J=1e-2, t=(0.0, 0.1, 0.2), u_flexor=(0.1, 0.2, 0.1), u_extensor=(0.3, 0.4, 0.3), **fields):
    """A free record with the given fields; the rest are neutral numbers."""
    values = {f.name: 0.0 for f in dataclasses.fields(FreeRecord)}
    values.update(frequency=frequency, amplitude=0.31, J=J, intervals=150, iterations=40, mesh_converged=True,
                  ipopt_status="Solve_Succeeded", t=tuple(t), u_flexor=tuple(u_flexor), u_extensor=tuple(u_extensor))
    values.update(fields)
    return FreeRecord(**values)


def series(frequency, linear):
    return Excitation.from_linear(frequency, np.asarray(linear), 0.31)


def test_with_order_adds_zero_harmonics_exactly_and_truncation_is_the_least_squares_series():
    rng = np.random.default_rng(3)
    linear = np.hstack([np.full((2, 1), 0.8), 0.02 * rng.standard_normal((2, 14))])
    e = series(5.0, linear)
    t = np.linspace(0.0, 0.2, 501)
    np.testing.assert_allclose(with_order(e, 9).evaluate(t), e.evaluate(t), atol=1e-14)
    assert with_order(e, 9).order == 9
    # the Fourier basis is orthogonal over a period: the order-5 truncation is the least-squares fit
    grid = np.arange(4096) / (4096 * 5.0)
    fit, *_ = np.linalg.lstsq(fourier_basis(5.0, grid, 5), e.evaluate(grid), rcond=None)
    np.testing.assert_allclose(with_order(e, 5).linear, fit.T, atol=1e-12)


def test_projection_of_a_free_optimum_is_the_series_of_its_cycles_mean():
    f, w = 6.0, 2 * np.pi * 6.0
    t = np.linspace(0.0, 3 / f, 601)  # nodes and midpoints of 300 intervals over 3 cycles
    gain = 1.0 + np.floor(t * f).clip(max=2)  # 1, 2, 3 in the three cycles: their mean is 2
    u_f = 0.3 + 0.05 * gain * np.sin(w * t)
    u_e = 0.5 + 0.1 * np.cos(3 * w * t) + 0.05 * np.sin(2 * w * t)
    projected = fourier_projection(free(f, t=t, u_flexor=u_f, u_extensor=u_e), TASK.replace(frequency=f))
    expected = np.zeros((2, 15))
    expected[0, 0], expected[0, 8] = 0.6, 0.1  # mean 0.3 (the form's 1/2 A0), sin: 0.05 x the mean gain 2
    expected[1, 0], expected[1, 3], expected[1, 9] = 1.0, 0.1, 0.05
    np.testing.assert_allclose(projected.linear, expected, atol=2e-3)
    assert projected.order == 7 and projected.frequency == f


def test_equal_cost_frequency_interpolates_log_cost_in_frequency():
    records = [free(f, J=math.exp(f)) for f in (2.0, 4.0, 6.0)]
    assert equal_cost_frequency(records, math.exp(5.0)) == pytest.approx(5.0)
    assert equal_cost_frequency(records, math.exp(7.0)) is None
    assert equal_cost_frequency(records, math.exp(1.0)) is None


def test_free_records_meet_the_criteria_as_case_records_do():
    knee = [1e-4 * 10 ** (0.25 * (f - 2) + 0.5 * max(0.0, f - 3.5)) for f in np.arange(2.0, 4.6, 0.5)]  # at 3.5 Hz
    cases = sweep([0.2, 0.5, 0.9, 1.0, 1.0, 1.0], [0.1, 0.5, 1.0, 2.5, 6.0, 9.0], knee)
    twins = [free(r.frequency, max_u_flexor=r.max_u_flexor, max_u_extensor=r.max_u_extensor,
                  rms_error_deg=r.rms_error_deg, J2=r.J2) for r in cases]
    assert limits(twins) == limits(cases) == {"unsaturated_excitation": "3", "tracking_error": "3", "j2_knee": "3.5"}
    assert limits(twins[:2])["unsaturated_excitation"] == ">= 2.5"


def test_plan_follows_the_study_and_orders_continue_from_their_neighbours():
    plan = ParametrizationPlan.make(StudyPlan.make(TASK), TASK)
    assert plan.frequencies == tuple(np.arange(2.0, 7.6, 0.5)) and plan.orders == (3, 5, 9, 11)
    steps = [(s.kind, s.frequency, s.order) for s in plan.steps()]
    assert steps[:12] == [("free", f, None) for f in plan.frequencies]
    assert steps[12:16] == [("order", 4.0, k) for k in (9, 11, 5, 3)]  # up from 7, then down from 7
    assert steps[-3:] == [("warm start", f, None) for f in (4.0, 6.0, 7.0)]
    short = ParametrizationPlan.make(StudyPlan.make(TASK, max_frequency=5.0), TASK)
    assert short.order_frequencies == short.warm_start_frequencies == (4.0,)
    quick = ParametrizationPlan.make(StudyPlan.make(TASK, quick=True), TASK)
    assert quick.orders == (5, 9) and quick.order_frequencies == (6.0,) and quick.mesh == MeshSettings.quick()
    assert set(ORDERS) == {3, 5, 7, 9, 11}

    cases = sweep([0.5], [0.5], [1e-3])
    results = StudyResults(StudyPlan.make(TASK).describe())
    results.add("sweep", dataclasses.replace(cases[0], frequency=6.0))
    part = ParametrizationResults(plan.describe())
    nine = dataclasses.replace(cases[0], frequency=6.0, flexor=(0.0,) * 19, extensor=(0.0,) * 19)
    part.add_order(nine)
    assert order_of(order_start(results, part, 6.0, 11, 7)) == 9
    assert order_start(results, part, 6.0, 9, 7) is results.at("sweep", 6.0)
    assert order_start(results, part, 6.0, 5, 7) is results.at("sweep", 6.0)


def test_parametrization_entry_round_trips_and_bad_fields_are_named(tmp_path):
    cases = sweep([0.5], [0.5], [1e-3])
    results = StudyResults({"quick": True})
    part = results.parametrization = ParametrizationResults({"frequencies": [2.0], "quick": True})
    part.add_free(free(2.0))
    part.add_order(cases[0])
    part.add_warm_start(WarmStart(2.0, 0.7, 0.3, cases[0]))
    results.write(tmp_path / "study.json")
    assert StudyResults.read(tmp_path / "study.json") == results
    doc = json.loads((tmp_path / "study.json").read_text())
    del doc["parametrization"]
    assert StudyResults.from_json(doc, "old").parametrization is None  # a study of before the comparison
    for change, field in (({"J": "low"}, r"parametrization.free\[0\].J must be"),
                          ({"mesh_converged": 1}, "mesh_converged"),
                          ({"u_flexor": [0.1]}, "lists of one length")):
        bad = json.loads((tmp_path / "study.json").read_text())
        bad["parametrization"]["free"][0].update(change)
        with pytest.raises(StudyFileError, match=field):
            StudyResults.from_json(bad, "study.json")


def test_a_comparison_of_another_plan_is_never_dropped_silently(tmp_path):
    path = tmp_path / "study.json"
    plan = ParametrizationPlan.make(StudyPlan.make(TASK, quick=True), TASK)
    results = StudyResults({"quick": True})
    results.parametrization = ParametrizationResults({**plan.describe(), "orders": [3]}, [free()])
    results.write(path)
    with pytest.raises(StudyFileError, match=r"another plan \(differs in: orders\)"):
        open_part(results, plan, path, overwrite=False, say=print)
    lines = []
    fresh = open_part(results, plan, path, overwrite=True, say=lines.append)
    assert fresh.free == [] and fresh.plan == plan.describe() and "moved to" in lines[0]
    assert len(list(tmp_path.glob("study.json.*.bak"))) == 1


def _comparison(plant, plan, results, path, client, say):
    """``plan``'s comparison, resumed from ``results``, run on ``client``."""
    run_parts(client, [Comparison(plant, TASK, plan, results, path, say)], results, path, say)
    return results


@pytest.mark.slow
def test_interrupted_comparison_resumes_and_reports(tmp_path, study_client):
    path = tmp_path / "study.json"
    plant, task = default_plant(), TASK.replace(frequency=3.0)
    results = StudyResults({**StudyPlan.make(TASK, quick=True).describe(), "frequencies": [3.0]})
    results.add("sweep", case_record(plant, task, optimize(plant, task, settings=TINY), mass_scale=1.0,
                                     specific_tension=50.0))
    plan = ParametrizationPlan(frequencies=(3.0,), amplitude=0.31, base_order=7, orders=(5,),
                               order_frequencies=(3.0,), warm_start_frequencies=(3.0,), mesh=MeshSettings.quick(),
                               fourier_settings=TINY, quick=True)
    with pytest.raises(KeyboardInterrupt):
        _comparison(plant, plan, results, path, study_client, Interrupt(at_case=1))
    first = json.loads(path.read_text())["parametrization"]
    # the free solve and the order 5 one are ready at once, the warm start waits for the free optimum
    assert len(first["free"]) + len(first["orders"]) == 1 and first["warm_starts"] == []

    sink = Interrupt(at_case=99)
    again = _comparison(plant, plan, StudyResults.read(path), path, study_client, sink)
    assert sink.lines[0] == f"resuming {path}: 1 of 3 solves already done"
    part = again.parametrization
    kept = first["free"] + first["orders"]
    assert kept[0] in [r.to_json() for r in part.free + part.orders]  # not solved again
    sweep_J = again.cases["sweep"][0].J
    assert part.free[0].J < sweep_J  # the free problem contains the Fourier one (and this one had a tiny budget)
    assert part.free[0].ipopt_status == "Solve_Succeeded"
    assert order_of(part.orders[0]) == 5
    warm = part.warm_starts[0]
    assert order_of(warm.case) == 7 and warm.case.J <= warm.J_projection  # a solve never ends above its one start

    finish(plant, TASK, again, tmp_path, sink)
    report = (tmp_path / "REPORT.md").read_text()
    assert "## Parametrization: Fourier series against free excitations" in report
    assert (tmp_path / "parametrization.png").stat().st_size > 10_000
    assert section(StudyResults({"quick": True})) == []


def _unclocked(records: list[FreeRecord]) -> list[FreeRecord]:
    return [dataclasses.replace(r, solve_seconds=0.0) for r in records]


@pytest.mark.slow
def test_free_solves_side_by_side_are_the_ones_run_alone(tmp_path, study_client):
    plant = default_plant()
    plan = ParametrizationPlan(frequencies=(3.0, 5.0, 7.0), amplitude=0.31, base_order=7, orders=(),
                               order_frequencies=(), warm_start_frequencies=(), mesh=MeshSettings.quick(),
                               fourier_settings=TINY, quick=True)
    alone = _unclocked([solve_free(plant, TASK, plan, f) for f in plan.frequencies])
    path = tmp_path / "study.json"
    lines: list[str] = []
    results = _comparison(plant, plan, StudyResults({"quick": True}), path, study_client, lines.append)
    # bit for bit the solves one after another (two run at a time on the client's two threads), in study.json too
    assert _unclocked(results.parametrization.free) == alone
    assert _unclocked(StudyResults.read(path).parametrization.free) == alone
    said = [line.split("] ", 1)[1].split(",")[0] for line in lines if line.startswith("[")]
    assert sorted(said) == [f"parametrization: free {f:g} Hz" for f in plan.frequencies]
    assert lines[-2].startswith("parametrization comparison: 3 solves, the last ")


def test_a_solve_without_the_feedforward_guess_needs_a_start():
    with pytest.raises(ValueError, match="initial excitation"):
        optimize(default_plant(), TASK, feedforward=False)
