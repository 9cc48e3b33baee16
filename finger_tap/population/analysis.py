"""What a population's table says: sensitivity indices, rank correlations, the distribution of f_max.

The outcome is each sample subject's f_max (Hz). A subject censored above the search range counts
at its upper end, one censored below at its lower end (both are counted in the summary); a subject
the model refused has none. Indices are SALib's on the design's own sample: Morris mu* (mean
absolute elementary effect, Hz of f_max per whole range of the parameter), mu and sigma, with the
bootstrap confidence interval of mu* (trajectories with a refused subject are left out); Sobol
first and total indices with their confidence intervals (only when every subject has a result);
none for a Latin hypercube. Spearman's rank correlation of f_max with each parameter, for every
method. The distribution is over the sample subjects: for Morris it is a screening design on a
4-level grid, not a random draw, so its spread is wider than the population's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from scipy import stats

from finger_tap.population.sampling import MORRIS_LEVELS, Design
from finger_tap.population.space import ParameterSpace

#: Experimental maximum tapping frequencies, Hz: Aoki and Fukuoka 2010 (160 ms inter-tap interval, 6.25 Hz) to
#: Kuboyama et al. 2005 (6.6 +- 0.9 Hz); Kuboyama et al. 2004 (6.46 +- 0.72 Hz) lies between (the paper's refs 41-43).
EXPERIMENTAL_BAND = (6.25, 6.6)
CONFIDENCE = 0.95
RESAMPLES = 1000


def outcome(table: pa.Table, lowest: float, highest: float) -> np.ndarray:
    """f_max of each row (Hz): censored rows at the search range's end, refused subjects NaN."""
    f_max = np.array([np.nan if v is None else v for v in table.column("f_max").to_pylist()], dtype=float)
    censored = table.column("censored").to_pylist()
    errors = table.column("error").to_pylist()
    for i, (c, e) in enumerate(zip(censored, errors, strict=True)):
        if e is None and c == "below":
            f_max[i] = lowest
        elif e is None and c == "above":
            f_max[i] = highest
    return f_max


def _plain(d: dict[str, Any], names: tuple[str, ...], keys: tuple[str, ...]) -> dict[str, dict[str, float]]:
    return {name: {k: float(d[k][i]) for k in keys} for i, name in enumerate(names)}


def sensitivity(space: ParameterSpace, design: Design, y: np.ndarray) -> dict[str, Any]:
    """SALib's indices of the design's method ({"method", "indices" by parameter} or why there are none)."""
    from SALib.analyze import morris, sobol

    problem = space.salib_problem()
    names = space.names
    if design.method == "morris":
        size = len(names) + 1
        complete = [t for t in range(len(y) // size) if np.isfinite(y[t * size:(t + 1) * size]).all()]
        if len(complete) < 2:
            return {"method": "morris", "indices": None, "why": f"{len(complete)} complete trajectories (needs 2)"}
        rows = np.concatenate([np.arange(t * size, (t + 1) * size) for t in complete])
        result = morris.analyze(problem, design.matrix[rows], y[rows], num_resamples=RESAMPLES,
                                conf_level=CONFIDENCE, num_levels=MORRIS_LEVELS, seed=design.seed)
        return {"method": "morris", "trajectories": len(complete),
                "indices": _plain(result, names, ("mu_star", "mu_star_conf", "mu", "sigma"))}
    if design.method == "sobol":
        if not np.isfinite(y).all():
            return {"method": "sobol", "indices": None,
                    "why": f"{int((~np.isfinite(y)).sum())} subjects without a result (Sobol needs every one)"}
        result = sobol.analyze(problem, y, calc_second_order=False, num_resamples=RESAMPLES, conf_level=CONFIDENCE,
                               seed=design.seed)
        return {"method": "sobol", "indices": _plain(result, names, ("S1", "S1_conf", "ST", "ST_conf"))}
    return {"method": design.method, "indices": None, "why": "a Latin hypercube gives rank correlations only"}


def rank_correlations(space: ParameterSpace, matrix: np.ndarray, y: np.ndarray) -> dict[str, dict[str, float | None]]:
    """Spearman's rho of f_max with each parameter and its two-sided p-value (None where undefined)."""
    keep = np.isfinite(y)
    table = {}
    for i, name in enumerate(space.names):
        x = matrix[keep, i]
        if keep.sum() < 3 or np.ptp(x) == 0 or np.ptp(y[keep]) == 0:
            table[name] = {"rho": None, "p": None}
            continue
        rho, p = stats.spearmanr(x, y[keep])
        table[name] = {"rho": float(rho), "p": float(p)}
    return table


def distribution(y: np.ndarray) -> dict[str, Any]:
    """Summary statistics of f_max over the subjects with a result (Hz), and the share in the experimental band."""
    y = y[np.isfinite(y)]
    if not len(y):
        return {"n": 0}
    q = np.percentile(y, [5, 25, 50, 75, 95])
    low, high = EXPERIMENTAL_BAND
    return {"n": len(y), "mean": float(y.mean()), "sd": float(y.std(ddof=1)) if len(y) > 1 else 0.0,
            "min": float(y.min()), "p5": float(q[0]), "p25": float(q[1]), "median": float(q[2]), "p75": float(q[3]),
            "p95": float(q[4]), "max": float(y.max()),
            "in_experimental_band": float(np.mean((y >= low) & (y <= high))),
            "below_experimental_band": float(np.mean(y < low)), "above_experimental_band": float(np.mean(y > high))}


def percentile_of(value: float, y: np.ndarray) -> float:
    """Where ``value`` sits among ``y``: the share below it plus half the share equal to it (mid-rank)."""
    y = y[np.isfinite(y)]
    return float(np.mean(y < value) + 0.5 * np.mean(y == value)) if len(y) else float("nan")


def ranking(sens: dict[str, Any], correlations: dict[str, dict[str, float | None]]) -> list[str]:
    """Parameters from most to least influential: by mu* (Morris), ST (Sobol), else |rho|."""
    indices = sens.get("indices")
    if indices and sens["method"] == "morris":
        return sorted(indices, key=lambda n: -indices[n]["mu_star"])
    if indices and sens["method"] == "sobol":
        return sorted(indices, key=lambda n: -indices[n]["ST"])
    return sorted(correlations, key=lambda n: -abs(correlations[n]["rho"] or 0.0))


def summarize(space: ParameterSpace, design: Design, table: pa.Table, lowest: float, highest: float
              ) -> dict[str, Any]:
    """The summary of summary.json (everything but the run's own description)."""
    roles = table.column("role").to_pylist()
    samples = table.filter(pc.equal(table.column("role"), "sample")).sort_by("subject")
    if samples.num_rows != design.subjects:
        raise ValueError(f"{samples.num_rows} sample subjects in the table, the design has {design.subjects}")
    y = outcome(samples, lowest, highest)
    sens = sensitivity(space, design, y)
    correlations = rank_correlations(space, design.matrix, y)
    censored = samples.column("censored").to_pylist()
    muscles = [m for m, e in zip(samples.column("saturating_muscle").to_pylist(), samples.column("error").to_pylist(),
                                 strict=True) if e is None and m]
    summary: dict[str, Any] = {
        "outcome": "f_max: highest frequency before the first muscle saturates (max u < 0.995), Hz",
        "subjects": design.subjects, "refused": int(np.sum(~np.isfinite(y))),
        "censored_below": censored.count("below"), "censored_above": censored.count("above"),
        "saturating_muscle": {m: muscles.count(m) for m in sorted(set(muscles))},
        "distribution": distribution(y), "experimental_band_hz": list(EXPERIMENTAL_BAND),
        "sensitivity": sens, "spearman": correlations, "ranking": ranking(sens, correlations),
        "solves_per_subject": {"median": float(np.median(samples.column("solves").to_numpy())),
                               "max": int(np.max(samples.column("solves").to_numpy()))},
        "wall_seconds_per_subject": {"median": float(np.median(samples.column("wall_seconds").to_numpy())),
                                     "total": float(np.sum(samples.column("wall_seconds").to_numpy()))},
    }
    if "paper" in roles:
        paper = table.filter(pc.equal(table.column("role"), "paper"))
        f_paper = float(outcome(paper, lowest, highest)[0])
        summary["paper_subject"] = {"f_max": f_paper, "f_saturated": paper.column("f_saturated")[0].as_py(),
                                    "percentile": percentile_of(f_paper, y)}
    return summary
