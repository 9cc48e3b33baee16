"""`finger-tap population --quick` on a 2-worker LocalCluster, as a user runs it: the table read back by pyarrow,
a worker killed mid-run, Ctrl-C and --resume, and the same seed giving the same table each time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest
from SALib.sample import latin

import finger_tap
from finger_tap.population.space import space_from_mapping
from finger_tap.population.subject import SubjectRecord

pytestmark = pytest.mark.slow

SPACE = """\
parameters:
  specific_tension:
    unit: N/cm^2
    range: [45, 60]
    reference: 50
    scales: [flexor.max_isometric_force, extensor.max_isometric_force]
    source: test
  finger_mass_and_inertia:
    range: [0.9, 1.1]
    scales: [finger.mass, finger.inertia]
    source: test
"""
SAMPLES = 2  # LHS subjects, plus the paper's: 3 tasks (after the first, both workers are mid-task)
TASKS = SAMPLES + 1
TIMEOUT = 600


def _command(space: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "finger_tap.cli", "population", "--quick", "--method", "lhs", "--samples",
            str(SAMPLES), "--seed", "0", "--workers", "2", "--space", str(space), "--out", str(out), *extra]


def _start(space: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(_command(space, out, *extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_parts(proc: subprocess.Popen, out: Path, count: int) -> None:
    deadline = time.monotonic() + TIMEOUT
    while len(list((out / "subjects").glob("*.parquet"))) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no subject finished in time"
        time.sleep(0.2)


def _comparable(path: Path) -> list[dict]:
    """The table without the columns that vary with the machine (wall times, worker names)."""
    return pq.read_table(path).drop_columns(list(SubjectRecord.TIMING)).to_pylist()


@pytest.fixture(scope="module")
def space(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("space") / "space.yaml"
    path.write_text(SPACE)
    return path


@pytest.fixture(scope="module")
def baseline(space, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("baseline")
    res = subprocess.run(_command(space, out), capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, res.stderr
    assert "left" in res.stderr and f"{TASKS}/{TASKS} subjects" in res.stderr
    return out


def test_two_workers_write_the_whole_table_and_summary(baseline):
    table = pq.read_table(baseline / "subjects.parquet")
    assert table.column("subject").to_pylist() == [-1, *range(SAMPLES)]
    assert table.column("role").to_pylist() == ["paper"] + ["sample"] * SAMPLES
    problem = space_from_mapping(__import__("yaml").safe_load(SPACE), "t").salib_problem()
    expected = latin.sample(problem, SAMPLES, seed=0)
    for i, name in enumerate(problem["names"]):
        assert table.column(name).to_pylist()[1:] == expected[:, i].tolist()
    for row in table.to_pylist():
        assert row["error"] is None and row["censored"] is None
        assert row["f_max"] < row["f_saturated"] <= row["f_max"] + 0.25 + 1e-9
        assert row["solves"] == len(row["probe_frequencies"]) == len(row["probe_max_u"]) >= 2
        assert row["f_max"] in row["probe_frequencies"] and row["max_u_extensor"] < 0.995
    summary = json.loads((baseline / "summary.json").read_text())
    assert summary["distribution"]["n"] == SAMPLES and summary["subjects"] == SAMPLES
    assert summary["paper_subject"]["f_max"] == table.column("f_max")[0].as_py()
    assert set(summary["spearman"]) == set(problem["names"])
    [session] = summary["sessions"]
    assert session["workers"] == 2 and session["subjects"] == TASKS and len(session["worker_states"]) == 2
    for worker in session["worker_states"]:  # the warm-up loaded every kernel; the tasks loaded none
        assert Path(worker["package"]) == Path(finger_tap.__file__).resolve()  # the workers run this checkout
        assert worker["numba_threads"] == 1 and worker["warm_up_seconds"] > 0
        assert worker["malloc_trim_threshold"] == ""  # Dask's 65536 cost the subjects 7.5-13 % CPU
        assert worker["kernels_now"] == worker["kernels_after_warm_up"] > 0
    for name in ("population_fmax_histogram.png", "population_fmax_vs_parameters.png", "population_sensitivity.png"):
        assert (baseline / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (baseline / "POPULATION.md").read_text()
    assert "## Which properties set the limit" in report and "## Where the paper's subject sits" in report


def test_a_worker_killed_mid_run_loses_and_duplicates_no_subject(space, baseline, tmp_path):
    proc = _start(space, tmp_path)
    try:
        _wait_for_parts(proc, tmp_path, 1)  # both workers are now mid-task (4 tasks, 2 workers)
        # the workers are forked from the command's forkserver (population/forkserver.py): its children
        [forkserver] = [c for c in psutil.Process(proc.pid).children() if "forkserver" in " ".join(c.cmdline())]
        workers = forkserver.children()
        assert len(workers) == 2
        victim = workers[0]
        victim.send_signal(signal.SIGKILL)
        victim.wait(10)
        assert not victim.is_running()
        _, stderr = proc.communicate(timeout=TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    table = pq.read_table(tmp_path / "subjects.parquet")
    assert sorted(table.column("subject").to_pylist()) == [-1, *range(SAMPLES)]
    assert len(list((tmp_path / "subjects").glob("*.parquet"))) == TASKS
    states = json.loads((tmp_path / "summary.json").read_text())["sessions"][-1]["worker_states"]
    assert victim.pid not in [w["pid"] for w in states]  # its nanny started another process, warmed up again
    assert _comparable(tmp_path / "subjects.parquet") == _comparable(baseline / "subjects.parquet")


def test_interrupt_keeps_finished_subjects_and_resume_skips_them(space, baseline, tmp_path):
    proc = _start(space, tmp_path)
    try:
        _wait_for_parts(proc, tmp_path, 1)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    # 130, or death by SIGINT (seen once in the study's test under CI load): a shell shows 130 either way
    assert proc.returncode in (130, -signal.SIGINT), stderr
    assert "--resume" in stderr and "Traceback" not in stderr
    parts = sorted((tmp_path / "subjects").glob("*.parquet"))
    assert 1 <= len(parts) < TASKS
    written = {p.name: p.stat().st_mtime_ns for p in parts}

    again = subprocess.run(_command(space, tmp_path), capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "--resume" in again.stderr and len(again.stderr.strip().splitlines()) == 1

    resumed = subprocess.run(_command(space, tmp_path, "--resume"), capture_output=True, text=True, timeout=TIMEOUT)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(parts)} of {TASKS} already done" in resumed.stdout
    assert {p.name: p.stat().st_mtime_ns for p in parts} == written  # finished subjects were not run again
    assert _comparable(tmp_path / "subjects.parquet") == _comparable(baseline / "subjects.parquet")

    other = tmp_path / "other.yaml"
    other.write_text(SPACE.replace("[45, 60]", "[45, 61]"))
    changed = subprocess.run(_command(other, tmp_path, "--resume"), capture_output=True, text=True, timeout=60)
    assert changed.returncode == 2 and "another plan" in changed.stderr and "space" in changed.stderr


def test_a_local_clusters_workers_run_one_numba_thread_from_a_script_that_loaded_numba(tmp_path):
    """A script that imports finger_tap's numerics at its top: its spawned workers import it (and numba) again
    before any plugin runs, so only the environment they start with can make them single-threaded (two workers
    on two cores ran four threads: 1.58x the throughput of one)."""
    script = tmp_path / "study.py"
    script.write_text("import json\n"
                      "from finger_tap.model import default_plant\n"
                      "from finger_tap.population.runner import dask_client\n"
                      "from finger_tap.population.worker import state\n"
                      "if __name__ == '__main__':\n"
                      "    with dask_client(2) as client:\n"
                      "        print(json.dumps(sorted(s['numba_threads'] for s in client.run(state).values())))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0 and json.loads(out.stdout.splitlines()[-1]) == [1, 1], out.stdout + out.stderr


def test_the_process_that_starts_a_local_cluster_keeps_its_environment_and_its_numba_threads(tmp_path):
    """A LocalCluster's nannies write their workers' variables (``NUMBA_NUM_THREADS=1`` among them) into the process
    that starts them: numba there, its threads launched with two, then refused every new parallel kernel (63 tests
    of one CI run failed so after a test had started the study's cluster in the test process)."""
    script = tmp_path / "caller.py"
    script.write_text("import json, os\n"
                      "import numba\n"
                      "import numpy as np\n"
                      "from finger_tap.population.runner import dask_client\n"
                      "def parallel_sum(n):\n"
                      "    @numba.njit(parallel=True)\n"
                      "    def total(x):\n"
                      "        s = 0.0\n"
                      "        for i in numba.prange(x.size):\n"
                      "            s += x[i]\n"
                      "        return s\n"
                      "    return total(np.ones(n))\n"
                      "if __name__ == '__main__':\n"
                      "    before = parallel_sum(10)  # launches this process's threads, with numba's default\n"
                      "    with dask_client(1) as client:\n"
                      "        inside = (os.environ.get('NUMBA_NUM_THREADS'), parallel_sum(20))\n"
                      "    after = (os.environ.get('NUMBA_NUM_THREADS'), parallel_sum(30))\n"
                      "    print(json.dumps([before, inside, after]))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert json.loads(out.stdout.splitlines()[-1]) == [10.0, [None, 20.0], [None, 30.0]], out.stdout


def test_a_scheduler_whose_workers_run_several_threads_is_refused_and_one_of_single_threaded_workers_taken():
    """Two solves in one worker process would share numpy's global random state (CMA-ES seeds and draws from it):
    results depending on the schedule. A real scheduler, its workers threads of this process."""
    from distributed import LocalCluster

    from finger_tap.errors import InputError
    from finger_tap.population.runner import dask_client

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        with pytest.raises(InputError, match=rf"--scheduler {address}: 1 of its 1 workers run more than one thread "
                                             r"\(.*: 2\); .*--nthreads 1"):
            with dask_client(scheduler=address):
                pass
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with dask_client(scheduler=cluster.scheduler_address) as client:
            assert client.submit(sum, [1, 2]).result() == 3
