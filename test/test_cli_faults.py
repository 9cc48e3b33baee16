"""Every ordinary fault of every subcommand is one line on stderr and status 2, found before any work is done.

The command is run in process through ``finger_tap.cli.main`` (the console script's own
entry point), so a hundred bad inputs cost seconds; the subprocess tests elsewhere
(test_cli_simulate.py, test_optim_cli.py) check the installed script itself.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from finger_tap.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIX = str(ROOT / "config" / "coefficients_6hz.yaml")
PARAMS = "/**:\n  ros__parameters:\n"


@pytest.fixture
def files(tmp_path):
    """Bad inputs on disk: a binary file, a directory, a file to write under, a read-only place, bad params."""
    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "corrupt").mkdir()
    (tmp_path / "corrupt" / "study.json").write_text('{"plan": {')
    readonly = tmp_path / "readonly"
    readonly.mkdir()
    readonly.chmod(0o555)
    bodies = {"light.yaml": "finger:\n  inertia: 1.0e-12", "huge.yaml": "flexor:\n  max_isometric_force: 1.0e12",
              "slack.yaml": "extensor:\n  tendon_slack_length: 1.0e-9", "typo.yaml": "fingr:\n  mass: 1.0",
              "range.yaml": "task:\n  cycles: 0"}
    for name, body in bodies.items():
        (tmp_path / name).write_text(PARAMS + "".join(f"    {line}\n" for line in body.splitlines()))
    yield tmp_path
    readonly.chmod(0o755)


def _readonly(files: Path) -> str:
    """A folder this process cannot write in: chmod 555 stops a user; root is stopped only by a read-only mount."""
    return str(files / "readonly") if os.getuid() != 0 else "/proc/sys"


CASES = [
    # simulate: files
    (["simulate", "--coefficients", "{files}/missing.yaml", "--out", "{files}/o.csv"], "coefficient file not found"),
    (["simulate", "--coefficients", "{files}/a_dir", "--out", "{files}/o.csv"], "a directory"),
    (["simulate", "--coefficients", "{files}/binary.yaml", "--out", "{files}/o.csv"], "not a text file"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/binary.yaml", "--out", "{files}/o.csv"],
     "not a text file"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/missing.yaml", "--out", "{files}/o.csv"],
     "parameter file not found"),
    (["simulate", "--coefficients", SIX, "--out", "{files}/a_dir"], "--out {files}/a_dir: is a directory"),
    (["simulate", "--coefficients", SIX, "--out", "{files}/a_file/o.csv"], "is a file, not a folder"),
    (["simulate", "--coefficients", SIX, "--out", "{readonly}/o.csv"], "not writable"),
    (["simulate", "--coefficients", SIX, "--out", "{files}/o.csv", "--rrd", "{readonly}/o.rrd"], "not writable"),
    # simulate: numbers
    (["simulate", "--coefficients", SIX, "--t-end", "-1", "--out", "{files}/o.csv"], "--t-end must be a positive"),
    (["simulate", "--coefficients", SIX, "--t-end", "nan", "--out", "{files}/o.csv"], "--t-end must be a positive"),
    (["simulate", "--coefficients", SIX, "--t-end", "inf", "--out", "{files}/o.csv"], "--t-end must be a positive"),
    (["simulate", "--coefficients", SIX, "--dt-out", "0", "--out", "{files}/o.csv"], "--dt-out must be a positive"),
    (["simulate", "--coefficients", SIX, "--dt-out", "10", "--out", "{files}/o.csv"], "must not exceed"),
    (["simulate", "--coefficients", SIX, "--theta0", "1e6", "--out", "{files}/o.csv"], "--theta0 must be in"),
    (["simulate", "--coefficients", SIX, "--omega0", "1e9", "--out", "{files}/o.csv"], "--omega0 must be in"),
    (["simulate", "--coefficients", SIX, "--omega0", "nan", "--out", "{files}/o.csv"], "--omega0 must be a finite"),
    (["simulate", "--coefficients", SIX, "--t-end", "1e9", "--out", "{files}/o.csv"], "GB free"),
    (["simulate", "--coefficients", SIX, "--t-end", "2000", "--out", "{files}/o.csv", "--rrd", "{files}/o.rrd"],
     "too many for a Rerun view"),
    # simulate: plants the integrator cannot resolve, or a typo
    (["simulate", "--coefficients", SIX, "--params", "{files}/light.yaml", "--out", "{files}/o.csv"],
     "'finger.inertia' 1e-12 kg m^2"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/huge.yaml", "--out", "{files}/o.csv"],
     "cannot resolve"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/slack.yaml", "--out", "{files}/o.csv"],
     "cannot resolve"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/typo.yaml", "--out", "{files}/o.csv"],
     "unknown parameter 'fingr.mass'"),
    (["simulate", "--coefficients", SIX, "--params", "{files}/range.yaml", "--out", "{files}/o.csv"],
     "'task.cycles' must be an integer in [1, 1000]"),
    # optimize
    (["optimize", "--frequency", "0", "--out", "{files}/c.yaml"], "'task.frequency' must be"),
    (["optimize", "--frequency", "nan", "--out", "{files}/c.yaml"], "'task.frequency' must be"),
    (["optimize", "--frequency", "1000", "--out", "{files}/c.yaml"], "'task.frequency' must be"),
    (["optimize", "--frequency", "6", "--amplitude", "5", "--out", "{files}/c.yaml"], "'task.amplitude' must be"),
    (["optimize", "--frequency", "6", "--mass-scale", "1e-9", "--out", "{files}/c.yaml"], "'finger.inertia'"),
    (["optimize", "--frequency", "6", "--mass-scale", "0", "--out", "{files}/c.yaml"], "--mass-scale must be"),
    (["optimize", "--frequency", "6", "--seed", "-1", "--out", "{files}/c.yaml"], "--seed must be"),
    (["optimize", "--frequency", "6", "--out", "{readonly}/c.yaml"], "not writable"),
    (["optimize", "--frequency", "6", "--out", "{files}/a_dir"], "is a directory"),
    # study
    (["study", "--max-frequency", "1", "--out", "{files}/s"], "--max-frequency must be in [2, 20] Hz"),
    (["study", "--seed", "-3", "--out", "{files}/s"], "--seed must be"),
    (["study", "--out", "{files}/a_file/s"], "is a file, not a folder"),
    (["study", "--report-only", "--out", "{files}/empty"], "no such file"),
    (["study", "--report-only", "--out", "{files}/corrupt"], "not valid JSON"),
    (["study", "--out", "{files}/corrupt", "--quick"], "not valid JSON"),  # before any worker starts
    (["study", "--workers", "0", "--out", "{files}/s"], "--workers must be at least 1"),
    # population (checked before any worker starts)
    (["population", "--out", "{files}/a_file/p"], "is a file, not a folder"),
    (["population", "--workers", "0", "--out", "{files}/p"], "--workers must be at least 1"),
    (["population", "--space", "{files}/binary.yaml", "--out", "{files}/p"], "not a text file"),
    (["population", "--method", "sobol", "--samples", "6", "--out", "{files}/p"], "power of 2"),
    # bringup (checked before any process starts)
    (["bringup", "--publish-rate", "300"], "--publish-rate must divide --rate (1000 Hz)"),
    (["bringup", "--real-time-factor", "1e6"], "--real-time-factor must be in [0, 1000]"),
    (["bringup", "--real-time-factor", "-1"], "--real-time-factor must be in [0, 1000]"),
    (["bringup", "--duration", "0"], "--duration must be a positive"),
    (["bringup", "--timeout", "nan"], "--timeout must be a positive"),
    (["bringup", "--coefficients", "{files}/binary.yaml"], "not a text file"),
    (["bringup", "--coefficients", SIX, "--frequency", "5"], "--frequency 5 Hz disagrees"),
    (["bringup", "--record", "{files}/a_dir"], "is a directory"),
    (["bringup", "--run-dir", "{files}/a_file/run"], "is a file, not a folder"),
]


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(c[0][:4]) for c in CASES])
def test_a_bad_input_is_one_line_and_status_2(files, capsys, argv, message):
    argv = [a.format(files=files, readonly=_readonly(files)) for a in argv]
    status = main(argv)
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1 and err.startswith(f"finger-tap {argv[0]}: error: "), err
    assert message.format(files=files) in err, err
    assert not (files / "o.csv").exists() and not (files / "c.yaml").exists()  # refused before any work
    assert (files / "corrupt" / "study.json").read_text() == '{"plan": {'  # a user's results, untouched


def test_a_full_disk_met_on_the_way_is_one_line_and_status_1(tmp_path, capsys, monkeypatch):
    """/dev/full fails every write with ENOSPC: what a disk that fills up during the run does."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    status = main(["simulate", "--coefficients", SIX, "--out", "/dev/full"])
    err = capsys.readouterr().err
    assert status == 1 and err.count("\n") == 1 and "No space left on device" in err, err
