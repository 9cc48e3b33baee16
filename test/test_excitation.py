"""Fourier excitations: paper and linear forms, evaluation, validation, files."""

import math

import numpy as np
import pytest
import yaml

from finger_tap.contract import STATE_NAMES
from finger_tap.model import CoefficientError, Excitation, State, linear_to_paper, load_coefficients, paper_to_linear
from finger_tap.model.excitation import fourier_basis, read_coefficient_file, save_coefficients
from finger_tap.model.state import STATE_RANGES

RNG = np.random.default_rng(7)


def _paper_series(c, f, t):
    k = (len(c) - 1) // 2
    return c[0] / 2 + sum(c[n] * np.cos(2 * math.pi * n * f * t + c[k + n]) for n in range(1, k + 1))


def test_paper_and_linear_forms_give_the_same_excitation():
    f = 5.5
    paper = np.concatenate([[0.8], RNG.uniform(0, 0.05, 7), RNG.uniform(-math.pi, math.pi, 7)])
    other = np.concatenate([[0.4], RNG.uniform(0, 0.05, 7), RNG.uniform(-math.pi, math.pi, 7)])
    exc = Excitation(f, paper, other)
    t = np.linspace(0, 2 / f, 777)
    np.testing.assert_allclose(exc.evaluate(t)[:, 0], _paper_series(paper, f, t), atol=1e-13)
    np.testing.assert_allclose(exc.evaluate(t)[:, 1], _paper_series(other, f, t), atol=1e-13)


def test_linear_to_paper_round_trip():
    paper = np.concatenate([[0.3], RNG.uniform(0.01, 1, 7), RNG.uniform(-3.1, 3.1, 7)])
    np.testing.assert_allclose(linear_to_paper(paper_to_linear(paper)), paper, atol=1e-14)
    linear = RNG.normal(size=(4, 15))
    np.testing.assert_allclose(paper_to_linear(linear_to_paper(linear)), linear, atol=1e-14)


def test_basis_is_the_trigonometric_design_matrix():
    t = RNG.uniform(0, 1, 50)
    b = fourier_basis(3.0, t, 7)
    n = np.arange(1, 8)
    np.testing.assert_allclose(b[:, 1:8], np.cos(2 * math.pi * 3.0 * np.outer(t, n)), atol=1e-13)
    np.testing.assert_allclose(b[:, 8:], np.sin(2 * math.pi * 3.0 * np.outer(t, n)), atol=1e-13)
    assert np.all(b[:, 0] == 0.5)


def test_bounds_find_the_extremes_of_the_period():
    paper = np.zeros(15)
    paper[0], paper[1], paper[8] = 1.0, 0.4, 0.3  # 0.5 + 0.4 cos(w t + 0.3): range [0.1, 0.9]
    exc = Excitation(2.0, paper, paper)
    np.testing.assert_allclose(exc.bounds(), [[0.1, 0.9], [0.1, 0.9]], atol=1e-6)
    assert exc.bound_violation() == 0.0


@pytest.mark.parametrize(
    ("flexor", "message"),
    [
        ([0.1] * 14, "'flexor' must have 15 coefficients, got 14"),
        ([float("nan")] + [0.0] * 14, "'flexor' coefficients must be finite"),
        ([2.4] + [0.0] * 14, "'flexor' excitation must stay in [0, 1] over the period, ranges over [1.2, 1.2]"),
        ([0.2, 0.3] + [0.0] * 13, "'flexor' excitation must stay in [0, 1] over the period, ranges over [-0.2"),
    ],
)
def test_validation_names_the_field(flexor, message):
    exc = Excitation(2.0, np.array(flexor), np.full(15, 0.0))
    with pytest.raises(CoefficientError, match=None) as info:
        exc.validated(7)
    assert message in str(info.value)


@pytest.mark.parametrize(("size", "accepted"), [(1, False), (2, False), (3, True), (14, False), (15, True)])
def test_any_order_needs_an_odd_number_of_at_least_3_coefficients(size, accepted):
    """Without a given order: 2K + 1 coefficients, K >= 1 (a constant alone is not a Fourier series here)."""
    c = np.zeros(size)
    c[0] = 1.0  # u = 0.5
    exc = Excitation(2.0, c, c.copy())
    if accepted:
        assert exc.validated().order == (size - 1) // 2
    else:
        with pytest.raises(CoefficientError, match=r"an odd number \(2K \+ 1, at least 3\) of coefficients"):
            exc.validated()


def _constant(u: float) -> np.ndarray:
    """Paper-form coefficients of the constant excitation u (u = A0 / 2)."""
    c = np.zeros(15)
    c[0] = 2 * u
    return c


@pytest.mark.parametrize("level", [0.0, 1.0])
@pytest.mark.parametrize("muscle", ["flexor", "extensor"])
def test_the_bound_check_allows_1e_5_and_no_more(level, muscle):
    """Optimizers meet 0 <= u <= 1 to about 1e-5 (excitation.py): just inside that slack passes, just outside fails."""
    outward = 1.0 if level == 1.0 else -1.0
    for excess, accepted in ((0.9e-5, True), (1e-5, True), (1.1e-5, False)):  # the slack itself is inside
        u = level + outward * excess
        exc = Excitation(2.0, *(_constant(u if m == muscle else 0.5) for m in ("flexor", "extensor")))
        if accepted:
            assert exc.validated(7) is exc
        else:
            with pytest.raises(CoefficientError, match=f"'{muscle}' excitation must stay in"):
                exc.validated(7)


def test_file_round_trip(tmp_path):
    paper = np.concatenate([[0.5], RNG.uniform(0, 0.03, 7), RNG.uniform(-3, 3, 7)])
    exc = Excitation(4.5, paper, np.concatenate([[0.6], RNG.uniform(0, 0.03, 7), RNG.uniform(-3, 3, 7)]), 0.31)
    path = tmp_path / "c.yaml"
    save_coefficients(path, exc, {"J": 0.01, "starts": 4})
    back = load_coefficients(path, 7)
    assert back.frequency == 4.5 and back.amplitude == 0.31
    np.testing.assert_array_equal(back.flexor, exc.flexor)
    np.testing.assert_array_equal(back.extensor, exc.extensor)
    assert yaml.safe_load(path.read_text())["metrics"] == {"J": 0.01, "starts": 4}
    save_coefficients(path, exc)
    assert "metrics" not in yaml.safe_load(path.read_text())


def test_a_coefficient_file_is_laid_out_for_a_reader(tmp_path):
    """The keys in the order a person reads them: what the set is, its coefficients, then where and how it came."""
    path = tmp_path / "c.yaml"
    exc = Excitation(4.5, _constant(0.5), _constant(0.6), 0.31)
    save_coefficients(path, exc, {"J": 0.01}, State.of(0.0, 0.0, (0.5, 0.5), (0.17, 0.17)))
    assert list(yaml.safe_load(path.read_text())) == ["frequency", "amplitude", "flexor", "extensor", "start",
                                                      "metrics"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("frequency: 2\nflexor: [1, 2\n", "malformed YAML"),
        ("flexor: []\nextensor: []\n", "missing key 'frequency'"),
        ("frequency: 2\nflexor: [0.1]\nextensor: [0.1]\nphase: 3\n", "unknown key 'phase'"),
        ("frequency: -2\nflexor: [0.1, 0, 0]\nextensor: [0.1, 0, 0]\n",
         "'frequency' must be a finite number in (0, 100] Hz"),
        ("frequency: 2\nflexor: 0.1\nextensor: [0.1]\n", "'flexor' must be a list of numbers"),
        ("[1, 2]\n", "expected a mapping"),
    ],
)
def test_bad_files_are_rejected_with_the_field(tmp_path, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(CoefficientError) as info:
        load_coefficients(path, 7)
    assert message in str(info.value)


@pytest.mark.parametrize(("frequency", "accepted"), [(0.0, False), (1e-3, True), (100.0, True),
                                                     (float(np.nextafter(100.0, 200.0)), False)])
def test_the_frequency_is_in_0_to_100_hz_open_at_0(frequency, accepted):
    exc = Excitation(frequency, _constant(0.5), _constant(0.5))
    if accepted:
        assert exc.validated(7) is exc
    else:
        with pytest.raises(CoefficientError, match=r"'frequency' must be a finite number in \(0, 100\] Hz"):
            exc.validated(7)


def test_an_excitation_whose_period_cannot_be_sampled_is_refused():
    """5e-324 Hz: the samples' times overflow to inf and u to NaN, which must fail the bound check, not pass it."""
    unsampleable = Excitation(5e-324, _constant(0.5), _constant(0.5))
    assert unsampleable.bounds().shape == (2, 2) and np.isnan(unsampleable.bounds()).all()
    with pytest.raises(CoefficientError, match=r"'flexor' excitation must stay in \[0, 1\].*\[nan, nan\]"):
        unsampleable.validated(7)


@pytest.mark.parametrize("f", [0.7, 2.0, 6.0])
def test_the_bound_violation_is_the_largest_excursion_either_way(f):
    """0.3 + 0.4 sin dips to -0.1; 0.9 + 0.2 sin peaks at 1.1 and 0.95 + 0.3 sin at 1.25 (4096 samples a period
    hit both, at a quarter and three quarters of it, at any frequency)."""
    def sine(mean, amplitude):  # paper form: A1 cos(w t + phi1) with phi1 = -pi / 2
        c = _constant(mean)
        c[1], c[8] = amplitude, -math.pi / 2
        return c
    assert Excitation(f, sine(0.3, 0.4), sine(0.5, 0.1)).bound_violation() == pytest.approx(0.1, abs=1e-12)
    assert Excitation(f, sine(0.5, 0.1), sine(0.3, 0.4)).bound_violation() == pytest.approx(0.1, abs=1e-12)
    assert Excitation(f, sine(0.9, 0.2), sine(0.3, 0.4)).bound_violation() == pytest.approx(0.1, abs=1e-12)
    assert Excitation(f, sine(0.95, 0.3), sine(0.3, 0.4)).bound_violation() == pytest.approx(0.25, abs=1e-12)


@pytest.mark.parametrize("end", ["low", "high"])
def test_a_start_state_is_accepted_at_the_ends_of_its_ranges_and_not_beyond(tmp_path, end):
    """Every state at the end of its STATE_RANGES reads back; the next float beyond any one is refused."""
    values = [low if end == "low" else high for low, high in STATE_RANGES]
    exc = Excitation(2.0, _constant(0.5), _constant(0.5), 0.31)
    path = tmp_path / "c.yaml"
    save_coefficients(path, exc, start=State(np.array(values)))
    assert read_coefficient_file(path, 7)[1].array.tolist() == values
    for k, name in enumerate(STATE_NAMES):
        beyond = list(values)
        beyond[k] = float(np.nextafter(values[k], -np.inf if end == "low" else np.inf))
        save_coefficients(path, exc, start=State(np.array(beyond)))
        with pytest.raises(CoefficientError, match=f"'start.{name}' must be in"):
            read_coefficient_file(path, 7)


@pytest.mark.parametrize(("flexor", "extensor", "order", "message"), [
    (np.eye(1, 15), None, None, "'flexor' must have an odd number"),  # u = 0.5 as one row of 15: not a series
    (_constant(0.5)[:13], None, 7, "'flexor' must have 15 coefficients, got 13"),  # order 6 given for 7
    (np.append(_constant(0.5), [0.0, 0.0]), None, 7, "'flexor' must have 15 coefficients, got 17"),
    (_constant(0.5)[:13], _constant(0.5), None, "'flexor' and 'extensor' must have the same number"),
    (_constant(0.5), _constant(0.5)[:13], None, "'flexor' and 'extensor' must have the same number"),
])
def test_coefficient_counts_that_do_not_match_are_refused(flexor, extensor, order, message):
    exc = Excitation(2.0, flexor, _constant(0.5) if extensor is None else extensor)
    with pytest.raises(CoefficientError) as info:
        exc.validated(order)
    assert message in str(info.value)


def test_the_order_is_a_whole_number():
    assert type(Excitation(2.0, _constant(0.5), _constant(0.5)).order) is int


@pytest.mark.parametrize(("start", "got"), [
    ("{theta: 0.0, omega: 0.0, a_flexor: 0.5, a_extensor: 0.5, lce_flexor: 0.17}",
     "got ['a_extensor', 'a_flexor', 'lce_flexor', 'omega', 'theta']"),  # one missing
    ("{theta: 0.0, omega: 0.0, a_flexor: 0.5, a_extensor: 0.5, lce_flexor: 0.17, lce_extensor: 0.17, phase: 1}",
     "got ['a_extensor', 'a_flexor', 'lce_extensor', 'lce_flexor', 'omega', 'phase', 'theta']"),  # one too many
    ("[theta, omega, a_flexor, a_extensor, lce_flexor, lce_extensor]",
     "got ['theta', 'omega', 'a_flexor', 'a_extensor', 'lce_flexor', 'lce_extensor']"),  # the names, no values
])
def test_a_start_state_names_each_state_once(tmp_path, start, got):
    path = tmp_path / "c.yaml"
    path.write_text(f"frequency: 2\nflexor: [1, 0, 0]\nextensor: [1, 0, 0]\nstart: {start}\n")
    with pytest.raises(CoefficientError, match="'start' must map each of theta, omega") as info:
        load_coefficients(path)
    assert str(info.value).endswith(got)


def test_the_first_unknown_key_is_named(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("frequency: 2\nflexor: [1, 0, 0]\nextensor: [1, 0, 0]\nzeta: 1\nphase: 3\n")
    with pytest.raises(CoefficientError, match="unknown key 'phase'"):
        load_coefficients(path)
