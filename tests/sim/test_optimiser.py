"""The parameter search for real: the search space, the seeds, a small Optuna study on Dask that is
SIGKILLed and resumed, the PostgreSQL storage, and `simulate --strategy-params`."""

from __future__ import annotations

import json
import os
import secrets
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import closing
from dataclasses import replace
from functools import partial
from pathlib import Path

import optuna
import pandas as pd
import pytest
from click.testing import CliRunner
from optuna.trial import TrialState
from sqlalchemy import create_engine, make_url, text
from sqlalchemy.exc import OperationalError

from sim.control.strategies import strategy_params
from sim.experiments.optimiser import _rdb_storage
from sim.experiments.search import load_grid, params_of_table, search_space, seed_tables, table_from_params
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError

SPINESTUDY = [sys.executable, "-m", "spinestudy"]
SMALL = ["search", "--strategy", "time", "--gait", "walk", "--duration", "1", "--workers", "1"]


def test_the_search_space_spans_the_papers_grid_continuously() -> None:
    dims, fixed = search_space(load_grid("time"))
    ranges = {d.name: (d.low, d.high, d.log) for d in dims}
    assert ranges["pitch.amplitude_deg"] == (0.5, 4.0, True)  # grid {4, 2, 1, 0.5}°: a factor of 8, log scale
    assert ranges["pitch.phase_deg"] == (0.0, 360.0, False)  # {0, 90, 180, 270}: the whole circle
    assert ranges["yaw.phase_deg"] == (0.0, 360.0, False)  # {151.2, 241.2, 331.2, 61.2}
    assert ranges["yaw.kp"] == (2.0, 8.0, True) and ranges["pitch.kd"] == (0.25, 0.6, False)
    assert fixed == {}
    stiffness_dims, stiffness_fixed = search_space(load_grid("stiffness"))
    assert stiffness_fixed == {"pitch.kd": 0.6, "yaw.kp_phase_deg": 180.0}
    assert {d.name: (d.low, d.high) for d in stiffness_dims}["pitch.kp_phase_deg"] == (11.25, 33.75)


def test_a_point_becomes_a_mirrored_strategy_table() -> None:
    grid = load_grid("stiffness")
    dims, fixed = search_space(grid)
    point = {d.name: d.low for d in dims}
    table = table_from_params(grid, point, fixed)
    assert table["front_pitch"] == {"kp_amplitude": 2.0, "kp_phase_deg": 11.25, "kp_offset": 2.0, "kd": 0.6}
    assert table["rear_pitch"] == {"kp_amplitude": 4.0, "kp_phase_deg": 191.25, "kp_offset": 4.0, "kd": 0.6}
    assert table["rear_yaw"]["kp_phase_deg"] == 360.0
    assert params_of_table(grid, table, dims) == point


def test_the_seeds_are_the_originals_published_parameters_then_the_shipped_ones() -> None:
    seeds = seed_tables(load_grid("time"), "walk")
    assert next(label for label, _ in seeds) == "original"
    original = dict(seeds)["original"]
    # the original's published opt walk: FP (2°, π/2, 32, .6), FY (0.575°, 1.84π, 2, .8), RY 3.84π
    assert original["front_pitch"] == {"amplitude_deg": 2.0, "phase_deg": 90.0, "kp": 32.0, "kd": 0.6}
    assert original["front_yaw"]["phase_deg"] == pytest.approx(331.2) and original["rear_yaw"][
        "phase_deg"
    ] == pytest.approx(691.2)
    shipped = strategy_params("time-opt", "walk")
    assert seeds == [("original", original)] + ([("shipped", shipped)] if shipped != original else [])


def _trials(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    """The study's trials as the search stored them; [] until the search has made its study.

    Only a read-only look decides that the study exists: opening an RDBStorage on a new file
    creates Optuna's tables, and would race the search doing the same."""
    path = Path(url.removeprefix("sqlite:///"))
    try:
        with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
            if not db.execute("select 1 from studies where study_name = ?", (name,)).fetchone():
                return []
    except sqlite3.Error:  # no file yet, or no tables yet
        return []
    try:
        storage = optuna.storages.RDBStorage(url)
    except OperationalError:  # busy
        return []
    try:
        return optuna.load_study(study_name=name, storage=storage).get_trials()
    except (KeyError, OperationalError):  # not created yet, or being created
        return []
    finally:
        storage.engine.dispose()


def test_processes_opening_a_new_storage_at_once_all_get_it(tmp_path: Path) -> None:
    """Opening a new RDB storage creates Optuna's tables; several openers at once race to do it
    ("table already exists", a duplicate version row) and every one must still get the storage."""
    for attempt in range(5):
        url = f"sqlite:///{tmp_path / f'study-{attempt}.db'}"
        with ThreadPoolExecutor(6) as pool:
            list(pool.map(partial(_open_storage_together, threading.Barrier(6), url), range(6)))


def _open_storage_together(start: threading.Barrier, url: str, _: int) -> None:
    start.wait()
    _rdb_storage(url).engine.dispose()


@pytest.mark.slow
def test_a_search_killed_mid_way_resumes_where_it_stopped(tmp_path: Path) -> None:
    out = tmp_path / "search"
    storage = f"sqlite:///{out / 'study.db'}"
    command = [*SPINESTUDY, *SMALL, "--trials", "5", "--out", str(out)]
    log = tmp_path / "search.err"
    with log.open("w") as stderr:
        search = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and search.poll() is None:
            done = [t for t in _trials(storage, "time-walk-optuna-none") if t.state == TrialState.COMPLETE]
            if len(done) >= 2:
                break
            time.sleep(0.5)
        assert len(done) >= 2, f"the search finished {len(done)} trials in time: {log.read_text()[-2000:]}"
    finally:
        os.killpg(search.pid, signal.SIGKILL)  # the search and its Dask workers, as a crash would
        search.wait()
    before = {t.number: t.value for t in _trials(storage, "time-walk-optuna-none") if t.state == TrialState.COMPLETE}
    assert not (out / "candidates.csv").exists()  # it never got to its outputs

    result = subprocess.run(command, capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-2000:]
    trials = _trials(storage, "time-walk-optuna-none")
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == 5
    assert {t.number: t.value for t in complete if t.number in before} == before  # nothing redone or lost
    # the seeds ran first: the original's published parameters, then the shipped ones
    by_number = sorted(complete, key=lambda t: t.number)
    assert [t.user_attrs.get("seed") for t in by_number[:2]] == ["original", "shipped"]
    assert by_number[0].user_attrs["table"] == strategy_params(
        "time-opt", "walk", Path("sim/config/original-strategies.toml")
    )
    # a trial killed while running was failed and run again with the parameters it had drawn
    for failed in (t for t in trials if t.state == TrialState.FAIL):
        assert any(failed.params.items() <= t.params.items() for t in complete)
    table = pd.read_csv(out / "candidates.csv")
    assert len(table) == 5 and table.cost.is_monotonic_increasing
    for name in ("convergence.png", "importance.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    best = (out / "candidate-01.toml").read_text()
    assert "produced by: spinestudy search --strategy time --gait walk --method optuna --trials 5" in best


@pytest.mark.slow
@pytest.mark.postgres
def test_a_search_keeps_its_study_in_postgresql(tmp_path: Path) -> None:
    server = os.environ.get("SPINESTUDY_TEST_POSTGRES_URL")
    if not server:
        pytest.fail("SPINESTUDY_TEST_POSTGRES_URL is not set: run the suite with `make test`")
    admin = create_engine(make_url(server), isolation_level="AUTOCOMMIT")
    name = f"spinestudy_test_{secrets.token_hex(4)}"
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(server).set(database=name).render_as_string(hide_password=False)
    try:
        result = CliRunner().invoke(cli, [*SMALL, "--trials", "2", "--storage", url, "--out", str(tmp_path / "out")])
        assert result.exit_code == 0, result.output
        storage = optuna.storages.RDBStorage(url)
        trials = optuna.load_study(study_name="time-walk-optuna-none", storage=storage).get_trials()
        storage.engine.dispose()  # the storage pools its connections
        assert [t.user_attrs["seed"] for t in trials] == ["original", "shipped"]
        assert all(t.state == TrialState.COMPLETE and t.value > 0 for t in trials)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trials", "0"], "--trials must be at least 1"),
        (["--timeout", "-1"], "--timeout must be positive"),
        (["--arm", "paper"], "unknown arm 'paper'"),
        (["--storage", "nosuchdb://x"], "cannot open the Optuna storage nosuchdb://x"),
    ],
)
def test_search_options_are_checked_before_anything_runs(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, [*SMALL, *args, "--out", str(out)])
    assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output
    assert not (out / "runs").exists()


@pytest.mark.slow
def test_strategy_params_replaces_only_the_named_table(tmp_path: Path) -> None:
    params = tmp_path / "params.toml"
    params.write_text(
        "[time-opt.walk]\n"
        "front_pitch = { amplitude_deg = 1.0, phase_deg = 90.0, kp = 32.0, kd = 0.6 }\n"
        "front_yaw = { amplitude_deg = 0.5, phase_deg = 0.0, kp = 2.0, kd = 0.8 }\n"
        "rear_pitch = { amplitude_deg = 1.0, phase_deg = 270.0, kp = 32.0, kd = 0.6 }\n"
        "rear_yaw = { amplitude_deg = 0.5, phase_deg = 180.0, kp = 2.0, kd = 0.8 }\n"
    )
    out = tmp_path / "run"
    args = [
        "simulate",
        "--gait",
        "walk",
        "--strategy",
        "time-opt",
        "--duration",
        "1.5",
        "--strategy-params",
        str(params),
    ]
    result = CliRunner().invoke(cli, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    meta = json.loads((out / "meta.json").read_text())
    assert meta["params"]["strategy_params"]["front_yaw"] == {
        "amplitude_deg": 0.5,
        "phase_deg": 0.0,
        "kp": 2.0,
        "kd": 0.8,
    }
    assert isinstance(meta["search_cost"], float) and meta["search_cost"] > 0
    # the file has no trot table: asking for one names what it has, and writes nothing
    trot = CliRunner().invoke(cli, [*args[:2], "trot", *args[3:], "--out", str(tmp_path / "trot")])
    assert trot.exit_code != 0 and "has no parameters for gait 'trot'; valid gaits: walk" in trot.output
    assert not (tmp_path / "trot").exists()
    # the packaged file is untouched: a run without the option uses the shipped table
    assert strategy_params("time-opt", "walk")["front_yaw"] != meta["params"]["strategy_params"]["front_yaw"]


@pytest.mark.slow  # a real search: Dask, DART runs
def test_a_search_stops_at_the_stop_cost_and_a_resumed_one_starts_nothing(tmp_path: Path) -> None:
    """bench/search.py counts trials to a target cost: the search stops at its first trial at or below it,
    and rerunning the finished study (its cached runs, its storage) must not add trials past the hit."""
    from sim.experiments.optimiser import SearchSettings, run_search

    settings = SearchSettings(
        family="time", gait="walk", method="optuna", trials=5, timeout_s=None, out=tmp_path / "out", storage=None,
        study_name=None, duration_s=1.0, enqueue_seeds=False, stop_at_cost=1e9,
    )  # fmt: skip
    for _ in range(2):
        run_search(settings, workers=1)
        assert len(pd.read_csv(tmp_path / "out" / "candidates.csv")) == 1


def test_an_unknown_method_is_refused_with_the_valid_ones(tmp_path: Path) -> None:
    from sim.experiments.optimiser import SearchSettings, run_search

    result = CliRunner().invoke(cli, [*SMALL, "--method", "cma", "--out", str(tmp_path / "cli")])
    assert result.exit_code != 0 and "Traceback" not in result.output
    assert "'cma' is not one of 'optuna', 'tpe-multivariate', 'cmaes', 'grid'" in result.output
    settings = SearchSettings(
        family="time", gait="walk", method="cma", trials=2, timeout_s=None, out=tmp_path / "lib", storage=None,
        study_name=None,
    )  # fmt: skip
    with pytest.raises(SpineStudyError, match="unknown search method 'cma'; valid methods: optuna, tpe-multivariate"):
        run_search(settings, workers=1)
    assert not (tmp_path / "cli").exists() and not (tmp_path / "lib").exists()


@pytest.mark.slow
@pytest.mark.parametrize("method", ["tpe-multivariate", "cmaes"])
def test_each_sampler_searches_and_resumes(tmp_path: Path, method: str) -> None:
    """Three trials, then the same search asked for five: the first three are kept, two more are drawn by
    the method's own sampler (CMA-ES records its generation on each trial it draws) inside the ranges."""
    from sim.experiments.optimiser import SearchSettings, run_search

    settings = SearchSettings(
        family="time", gait="walk", method=method, trials=3, timeout_s=None, out=tmp_path / "out", storage=None,
        study_name=None, duration_s=1.0, enqueue_seeds=False,
    )  # fmt: skip
    run_search(settings, workers=1)
    url = settings.storage_url()
    first = {t.number: t.params for t in _trials(url, f"time-walk-{method}-none")}
    assert len(first) == 3
    result = run_search(replace(settings, trials=5), workers=1)
    assert (result.finished, result.evaluated) == (5, 2)
    trials = sorted(_trials(url, f"time-walk-{method}-none"), key=lambda t: t.number)
    assert all(t.state == TrialState.COMPLETE for t in trials)
    assert {t.number: t.params for t in trials[:3]} == first
    dims, _ = search_space(load_grid("time"))
    for trial in trials:
        assert all(d.low <= trial.params[d.name] <= d.high for d in dims)
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 5
    if method == "cmaes":
        assert all(any(key.startswith("cma:") for key in t.system_attrs) for t in trials[3:])
