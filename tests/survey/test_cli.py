"""`spinestudy survey ...` commands: one clear line on bad input, real files and rows otherwise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pandas as pd
import pytest
from click.testing import CliRunner, Result

from contracts.responses import EXPORT_COLUMNS
from spinestudy.cli import cli
from spinestudy.study import ExclusionRules
from survey_app import credentials, store
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.db import make_engine, session_factory
from survey_app.export import participant_exclusions
from tests.survey.conftest import Server, Visitor

PREFERENCES = """
[utilities]
fixed = 0.0
stiffness = 1.0
foot = 0.5
time-real = 2.0

[participants]
noise = 0.5
careless_share = 0.0
"""


def run(*args: str, **env: str) -> Result:
    return CliRunner().invoke(cli, list(args), env=env or None, catch_exceptions=False)


@pytest.fixture(scope="module")
def preferences(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("prefs") / "preferences.toml"
    path.write_text(PREFERENCES)
    return path


def test_simulate_db_then_export_csv_and_parquet(db_url: str, stimuli: Path, preferences: Path, tmp_path: Path) -> None:
    study = str(stimuli / "study.toml")
    done = run(
        "survey",
        "simulate",
        "--n",
        "6",
        "--preferences",
        str(preferences),
        "--db",
        db_url,
        "--stimuli",
        str(stimuli),
        "--study",
        study,
    )
    assert done.exit_code == 0, done.output
    assert "6 participants written, 18 answers" in done.output
    for suffix in ("csv", "parquet"):
        out = tmp_path / f"responses.{suffix}"
        exported = run("survey", "export", "--db", db_url, "--study", study, "--out", str(out))
        assert exported.exit_code == 0, exported.output
        frame = pd.read_csv(out) if suffix == "csv" else pd.read_parquet(out)
        assert list(frame.columns) == list(EXPORT_COLUMNS)
        sims = frame[frame.participant_id.str.startswith("sim0x")]
        assert len(sims) == 18 and sims.groupby("participant_id").size().eq(3).all()
        # strong preferences, little noise: time-real (utility 2) wins most of its trials
        shown = sims[sims.panels.str.contains("time-real")]
        assert (shown.most_natural_strategy == "time-real").mean() > 0.6
    assert sorted(p.name for p in tmp_path.iterdir()) == [  # no temp files left
        "responses.csv",
        "responses.csv.meta.json",  # the CSV's withdrawal count
        "responses.parquet",
    ]
    # the simulated clock: page load 1.5 s + a 2 s clip at least, before each answer
    spent = pd.to_datetime(sims.answered_at) - pd.to_datetime(sims.started_at)
    assert (spent.dt.total_seconds() >= 3.5).all() and (sims.answer_latency_s >= 0).all()
    engine = make_engine(db_url)
    with session_factory(engine)() as session:
        reasons = participant_exclusions(session, ExclusionRules())  # default rules, speeders included
        simulated = [p.id for p in store.participants(session) if p.participant_key.startswith("sim0x")]
    engine.dispose()
    assert not any("speeder" in reasons[pid] for pid in simulated)
    again = run(
        "survey",
        "simulate",
        "--n",
        "1",
        "--preferences",
        str(preferences),
        "--db",
        db_url,
        "--stimuli",
        str(stimuli),
        "--study",
        study,
    )
    assert again.exit_code == 1 and "already exists; use another --seed" in again.output


def admin_login_lands_on(db_url: str, stimuli: Path, password: str, remote_addr: str) -> str:
    """Log in to a freshly started app; returns the path the login ends on."""
    app = create_app(SurveyConfig(db_url, stimuli, stimuli / "study.toml"))
    with httpx.Client(transport=httpx.WSGITransport(app=app, remote_addr=remote_addr), base_url="http://t") as http:
        me = Visitor(http, retry_for_s=0)
        me.request("GET", "/admin/login")
        path = me.post_form("/admin/login", {"password": password}).url.path
    services(app).engine.dispose()
    return path


def test_set_password_then_log_in(db_url: str, stimuli: Path) -> None:
    short = run("survey", "set-password", "--db", db_url, "--password", "short")
    assert short.exit_code == 1 and "at least 12 characters" in short.output
    weak = run("survey", "set-password", "--db", db_url, "--password", "password1234")
    assert weak.exit_code == 1 and "too easy to guess: this is a very common password" in weak.output
    repeated = run("survey", "set-password", "--print-hash", "--password", "aaaaaaaaaaaaaaaa")
    assert repeated.exit_code == 1 and "too easy to guess" in repeated.output
    assert run("survey", "set-password", "--db", db_url, "--password", "a long admin secret").exit_code == 0
    assert admin_login_lands_on(db_url, stimuli, "a long admin secret", "10.1.1.1") == "/admin"
    assert admin_login_lands_on(db_url, stimuli, "a wrong admin secret", "10.1.1.1") == "/admin/login"


def test_admin_hash_from_the_environment(db_url: str, stimuli: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    printed = run("survey", "set-password", "--print-hash", "--password", "from the environment")
    assert printed.exit_code == 0
    monkeypatch.setenv(credentials.ADMIN_HASH_ENV, printed.output.strip())
    assert admin_login_lands_on(db_url, stimuli, "from the environment", "10.1.1.2") == "/admin"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["export", "--db", "nonsense", "--out", "x.csv"], "not a database URL: 'nonsense'"),
        (["export", "--db", "mysql://u@h/d", "--out", "x.csv"], "unsupported database 'mysql'"),
        (["export", "--db", "sqlite://", "--out", "x.csv"], "needs a SQLite file"),
        (
            ["serve", "--stimuli", "/nonexistent", "--study", "data/study.toml"],
            "no stimulus manifest at /nonexistent/manifest.json",
        ),
        (["simulate", "--n", "2", "--preferences", "data/study.toml"], "give exactly one of --url"),
    ],
)
def test_bad_input_is_one_line(args: list[str], message: str) -> None:
    result = run("survey", *args)
    assert result.exit_code != 0
    assert message in result.output and "Traceback" not in result.output


def test_export_refuses_a_bad_file_name_and_an_empty_database(stimuli: Path, tmp_path: Path) -> None:
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    study = str(stimuli / "study.toml")
    wrong = run("survey", "export", "--db", empty, "--study", study, "--out", str(tmp_path / "out.xlsx"))
    assert wrong.exit_code == 1 and "must end in .csv or .parquet, not 'out.xlsx'" in wrong.output
    nowhere = run("survey", "export", "--db", empty, "--study", study, "--out", str(tmp_path / "no" / "out.csv"))
    assert nowhere.exit_code == 1 and "does not exist" in nowhere.output
    empty_db = run("survey", "export", "--db", empty, "--study", study, "--out", str(tmp_path / "out.csv"))
    assert empty_db.exit_code == 1 and "study 'survey-test' is not in the database" in empty_db.output
    assert not (tmp_path / "out.csv").exists()
    assert run("survey", "init-db", "--db", empty).exit_code == 0


def test_mismatched_study_and_stimuli_are_refused(stimuli: Path, tmp_path: Path) -> None:
    result = run(
        "survey",
        "serve",
        "--stimuli",
        str(stimuli),
        "--study",
        "data/study.toml",
        "--db",
        f"sqlite:///{tmp_path / 'x.db'}",
    )
    assert result.exit_code == 1 and "are for study 'survey-test'" in result.output


@pytest.mark.slow
def test_simulate_drives_the_real_survey_over_http(stimuli: Path, preferences: Path, tmp_path: Path) -> None:
    server = Server(SurveyConfig(f"sqlite:///{tmp_path / 'sim.db'}", stimuli, stimuli / "study.toml"), workers=2)
    server.start()
    try:
        result = run(
            "survey",
            "simulate",
            "--n",
            "5",
            "--preferences",
            str(preferences),
            "--url",
            server.url,
            "--stimuli",
            str(stimuli),
            "--seed",
            "3",
        )
    finally:
        server.stop()
    assert result.exit_code == 0, result.output
    assert "5/5 participants completed, 20 answers acknowledged, 0 errors" in result.output
    out = tmp_path / "r.csv"
    assert (
        run(
            "survey",
            "export",
            "--db",
            server.config.database_url,
            "--study",
            str(stimuli / "study.toml"),
            "--out",
            str(out),
        ).exit_code
        == 0
    )
    assert len(pd.read_csv(out)) == 15


@pytest.mark.parametrize(("flags", "logged"), [([], False), (["--verbose"], True)])
def test_migrations_are_logged_only_with_verbose(tmp_path: Path, flags: list[str], logged: bool) -> None:
    """alembic's INFO lines (like httpx's, one per request) are noise unless asked for."""
    command = [
        sys.executable,
        "-m",
        "spinestudy",
        *flags,
        "survey",
        "init-db",
        "--db",
        f"sqlite:///{tmp_path / 'new.db'}",
    ]
    proc = subprocess.run(command, capture_output=True, text=True, check=True)
    assert ("INFO alembic.runtime.migration: Running upgrade" in proc.stderr) == logged


def test_every_command_reads_the_servers_environment_when_its_options_are_not_given(
    db_url: str, stimuli: Path, preferences: Path, tmp_path: Path
) -> None:
    """With the deployment's environment file sourced, the commands need no --db, --study or --stimuli."""
    env = {"DATABASE_URL": db_url, "SPINESTUDY_STUDY": str(stimuli / "study.toml"), "SPINESTUDY_STIMULI": str(stimuli)}
    done = run("survey", "simulate", "--n", "2", "--preferences", str(preferences), "--seed", "41", **env)
    assert done.exit_code == 0, done.output
    out = tmp_path / "env.csv"
    exported = run("survey", "export", "--out", str(out), **env)
    assert exported.exit_code == 0, exported.output
    assert set(pd.read_csv(out)["participant_id"]) >= {"sim41x000000", "sim41x000001"}
    migrated = run("survey", "migrate-manifest", **env)
    assert migrated.exit_code == 0 and "0 change(s) adopted" in migrated.output, migrated.output
    elsewhere = run("survey", "export", "--out", str(out), **{**env, "SPINESTUDY_STUDY": str(tmp_path / "no.toml")})
    assert elsewhere.exit_code == 1 and f"{tmp_path / 'no.toml'}" in elsewhere.output  # the variable was read


def test_the_options_say_which_variable_they_fall_back_to() -> None:
    for command in (["survey", "serve"], ["survey", "export"], ["survey", "migrate-manifest"], ["analyse"], ["power"]):
        shown = " ".join(run(*command, "--help").output.split())
        assert "env var: SPINESTUDY_STUDY" in shown, command
    for command in (["survey", "serve"], ["survey", "migrate-manifest"], ["analyse"], ["power"], ["run"]):
        shown = " ".join(run(*command, "--help").output.split())
        assert "env var: SPINESTUDY_STIMULI" in shown and "--stimuli DIRECTORY" in shown, command


def test_init_db_says_whether_it_created_upgraded_or_found_the_schema_current(tmp_path: Path) -> None:
    from alembic import command
    from alembic.config import Config

    from survey_app.db import MIGRATIONS_DIR

    url = f"sqlite:///{tmp_path / 'new.db'}"
    created = run("survey", "init-db", "--db", url)
    assert created.output == f"created the survey's tables in {url} (schema 0006)\n"
    assert (
        run("survey", "init-db", "--db", url).output == f"the survey's tables in {url} are up to date (schema 0006)\n"
    )
    old = f"sqlite:///{tmp_path / 'old.db'}"
    engine = make_engine(old)
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, "0002")
    engine.dispose()
    assert run("survey", "init-db", "--db", old).output == (
        f"upgraded the survey's tables in {old} from schema 0002 to 0006\n"
    )
