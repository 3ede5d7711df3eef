"""`spinestudy run`: the whole study in one command, on a reduced study.

The slow tests run the real thing as a user does, as a subprocess: DART runs,
OSMesa clips, the survey on a real port, simulated participants over HTTP,
the analysis and its report. One reduced study (time-real and time-opt
against the fixed baseline, one gait, 2.5 s clips at 320x240) keeps that under
about two minutes; the Ctrl-C and bad-input runs reuse its cached stimuli.
"""

from __future__ import annotations

import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import httpx
import pytest
from click.testing import CliRunner

from spinestudy.cli import cli
from spinestudy.run import announce, entry_links
from spinestudy.study import load_study
from tests.shared import install_wheel, spinestudy_wheel

REPO = Path(__file__).resolve().parents[1]
SPINESTUDY = [sys.executable, "-m", "spinestudy"]

REDUCED_STUDY = """
[study]
name = "run-demo-test"
seed = 7
baseline = "fixed"
strategies = ["time-real", "time-opt"]
duration_s = 2.5
variants = 2

[gaits.walk]
vx = 0.3

[render]
width = 320
height = 240
fps = 15
panel_width = 128

[exclusion]
position_lining_share = 0.0   # one trial per participant: everyone would 'line'
"""

# clearly separated utilities, so 30 participants with one trial each recover the order
PREFERENCES = """
[participants]
noise = 1.0
careless_share = 0.0
latency_mean_s = 0.5
replay_mean = 0.0

[utilities]
fixed = 0.0
time-real = 1.5
time-opt = 3.0
"""
PARTICIPANTS = 30
TRUE_ORDER = "time-opt > time-real > fixed"


@dataclass(frozen=True)
class Demo:
    root: Path
    study: Path
    stimuli: Path
    demo_dir: Path
    proc: subprocess.CompletedProcess[str]


def _write_inputs(root: Path) -> tuple[Path, Path]:
    study, prefs = root / "study.toml", root / "preferences.toml"
    study.write_text(REDUCED_STUDY, encoding="utf-8")
    prefs.write_text(PREFERENCES, encoding="utf-8")
    return study, prefs


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Demo:
    root = tmp_path_factory.mktemp("run-demo")
    study, prefs = _write_inputs(root)
    stimuli, demo_dir = root / "stimuli", root / "demo"
    proc = subprocess.run(
        [
            *SPINESTUDY,
            "run",
            "--demo",
            "--study",
            str(study),
            "--stimuli",
            str(stimuli),
            "--port",
            "0",
            "--participants",
            str(PARTICIPANTS),
            "--preferences",
            str(prefs),
            "--demo-dir",
            str(demo_dir),
        ],
        capture_output=True,
        text=True,
        cwd=root,
        timeout=900,
    )
    return Demo(root, study, stimuli, demo_dir, proc)


@pytest.mark.slow
def test_demo_serves_votes_analyses_and_reports_the_recovered_ranking(demo: Demo) -> None:
    out, err = demo.proc.stdout, demo.proc.stderr
    assert demo.proc.returncode == 0, err[-3000:]
    assert "Traceback" not in err
    answers = 4 * PARTICIPANTS  # the practice trial, the one triad and the default two attention checks
    assert f"{PARTICIPANTS}/{PARTICIPANTS} participants completed, {answers} answers acknowledged, 0 errors" in out
    assert f"analysed {PARTICIPANTS} of {PARTICIPANTS} participants (0 excluded)" in out
    assert f"recovered ranking, walk: {TRUE_ORDER}" in out
    report = demo.demo_dir / "report" / "report.html"
    assert f"report: {report.resolve()}" in out
    html = report.read_text(encoding="utf-8")
    assert "walk: " + TRUE_ORDER.replace(">", "&gt;") in html
    assert "?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}" in out
    assert (demo.stimuli / "manifest.json").is_file() and (demo.demo_dir / "survey.db").is_file()


@pytest.mark.slow
def test_an_installed_wheel_inits_and_runs_the_demo_outside_the_checkout(
    demo: Demo, tmp_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """The wheel holds everything a study needs: `spinestudy init`, then `spinestudy run --demo` in that folder.

    The wheel goes into a fresh virtualenv that reaches the heavy dependencies
    through a .pth line to this one's site-packages (tests/shared.py, install_wheel).
    The demo's cached stimuli are copied in (the installed code finds every
    run and clip cached), and a handful of quick participants keeps it short.
    """
    venv = tmp_path / "venv"
    purelib = str(install_wheel(spinestudy_wheel(tmp_path_factory), venv))
    python = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    spinestudy = str(venv / "bin" / "spinestudy")
    where = tmp_path / "elsewhere"
    where.mkdir()

    init = subprocess.run(
        [spinestudy, "init", "my-study"], cwd=where, env=env, capture_output=True, text=True, timeout=120
    )
    assert init.returncode == 0, init.stderr
    assert "spinestudy docs study-config" in init.stdout  # a pointer to documentation the wheel holds
    manual = subprocess.run([spinestudy, "docs", "deploy"], cwd=where, env=env, capture_output=True, text=True)
    assert manual.returncode == 0 and manual.stdout == (REPO / "docs" / "deploy.md").read_text(encoding="utf-8")
    folder = where / "my-study"
    assert (folder / "study.toml").read_text(encoding="utf-8") == (REPO / "data" / "study.toml").read_text(
        encoding="utf-8"
    )
    (folder / "study.toml").write_text(REDUCED_STUDY, encoding="utf-8")  # the shipped study takes an hour to film
    (folder / "preferences.toml").write_text(PREFERENCES, encoding="utf-8")  # quick answers, no replays
    shutil.copytree(demo.stimuli, folder / "data" / "stimuli")
    proc = subprocess.run(
        [spinestudy, "run", "--demo", "--port", "0", "--participants", "4"],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "4/4 participants completed" in proc.stdout
    assert f"report: {folder.resolve() / 'data' / 'demo' / 'report' / 'report.html'}" in proc.stdout
    installed = subprocess.run(
        [python, "-c", "import sim, survey_app, spinestudy; print(sim.__file__, survey_app.__file__)"],
        cwd=where,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert str(REPO) not in installed and installed.count(purelib) == 2


class Server:
    """`spinestudy run` as a background process; both output streams are drained by threads.

    Reading stderr all along keeps a chatty process from blocking on a full
    pipe; joining the readers after exit makes sure no last line is missed.
    """

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [*SPINESTUDY, "run", *args], cwd=cwd, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.out: list[str] = []
        self.err: list[str] = []
        self.readers = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self.lines.put), daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, self.err.append), daemon=True),
        ]
        for reader in self.readers:
            reader.start()

    @staticmethod
    def _read(stream: IO[str] | None, sink: Callable[[str], None]) -> None:
        assert stream is not None
        for line in stream:
            sink(line)

    def wait_for(self, text: str, timeout_s: float = 300.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=1.0)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.out.append(line)
            if text in line:
                return line
        raise AssertionError(f"no {text!r} in the output; got {''.join(self.out)}")

    def stop(self, sig: int) -> tuple[int, str, str]:
        self.proc.send_signal(sig)
        code = self.proc.wait(timeout=60)
        for reader in self.readers:
            reader.join(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            assert stream is not None
            stream.close()
        while not self.lines.empty():
            self.out.append(self.lines.get())
        return code, "".join(self.out), "".join(self.err)


def serve_args(demo: Demo, tmp_path: Path) -> list[str]:
    """Serve the demo's cached stimuli from a fresh database; relative paths from demo.root, as `make run` has."""
    return [
        "--study",
        demo.study.name,
        "--stimuli",
        demo.stimuli.name,
        "--port",
        "0",
        "--db",
        f"sqlite:///{tmp_path / 'survey.db'}",
    ]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_signal_stops_the_serving_survey_cleanly(demo: Demo, tmp_path: Path, sig: int) -> None:
    server = Server(serve_args(demo, tmp_path), demo.root)
    try:
        base = server.wait_for("survey:").split()[1].rstrip("/")
        server.wait_for("serving until Ctrl-C")
        entry = httpx.get(
            f"{base}/", params={"PROLIFIC_PID": "p1", "STUDY_ID": "s", "SESSION_ID": "x"}, follow_redirects=True
        )
        assert entry.status_code == 200 and "screen" in entry.url.path  # the screen check comes before consent
    finally:
        code, out, err = server.stop(sig)
    assert code == 0, err[-3000:]
    assert "Traceback" not in err and "Aborted" not in err
    assert "survey stopped" in out
    with pytest.raises(httpx.ConnectError):
        httpx.get(f"{base}/")


def test_a_taken_port_is_one_clear_error_before_any_work(tmp_path: Path) -> None:
    study, _ = _write_inputs(tmp_path)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = CliRunner().invoke(
            cli,
            [
                "run",
                "--study",
                str(study),
                "--stimuli",
                str(tmp_path / "stimuli"),
                "--port",
                str(port),
                "--db",
                f"sqlite:///{tmp_path / 'survey.db'}",
            ],
        )
    assert result.exit_code == 1
    assert f"Error: cannot serve on 127.0.0.1:{port}: Address already in use" in result.output
    assert not (tmp_path / "stimuli").exists() and not (tmp_path / "survey.db").exists()


@pytest.mark.slow
def test_the_demo_refuses_a_database_with_participants(demo: Demo, tmp_path: Path) -> None:
    used = f"sqlite:///{demo.demo_dir / 'survey.db'}"
    proc = subprocess.run(
        [
            *SPINESTUDY,
            "run",
            "--demo",
            "--study",
            str(demo.study),
            "--stimuli",
            str(demo.stimuli),
            "--port",
            "0",
            "--db",
            used,
            "--preferences",
            str(demo.root / "preferences.toml"),
            "--demo-dir",
            str(tmp_path / "demo"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 1
    assert f"Error: the demo needs an empty database, but {used} already has participants" in proc.stderr
    assert not (tmp_path / "demo" / "report").exists()


def test_a_demo_without_the_real_dog_strategy_fails_before_any_work(tmp_path: Path) -> None:
    study, prefs = _write_inputs(tmp_path)
    study.write_text(REDUCED_STUDY.replace('"time-real", "time-opt"', '"foot", "time-opt"'), encoding="utf-8")
    result = CliRunner().invoke(
        cli,
        [
            "run",
            "--demo",
            "--study",
            str(study),
            "--preferences",
            str(prefs),
            "--stimuli",
            str(tmp_path / "stimuli"),
            "--demo-dir",
            str(tmp_path / "demo"),
        ],
    )
    assert result.exit_code == 1
    assert "the demo's analysis tests H3 on 'time-real'; add it to study.strategies" in result.output
    assert not (tmp_path / "stimuli").exists() and not (tmp_path / "demo").exists()


def test_a_missing_preferences_file_fails_before_any_work(tmp_path: Path) -> None:
    study, _ = _write_inputs(tmp_path)
    result = CliRunner().invoke(
        cli,
        [
            "run",
            "--demo",
            "--study",
            str(study),
            "--preferences",
            str(tmp_path / "nope.toml"),
            "--stimuli",
            str(tmp_path / "stimuli"),
            "--demo-dir",
            str(tmp_path / "demo"),
        ],
    )
    assert result.exit_code == 1
    assert "nope.toml" in result.output
    assert not (tmp_path / "stimuli").exists() and not (tmp_path / "demo").exists()


def test_entry_links_carry_each_platforms_placeholders() -> None:
    links = entry_links("https://survey.example.org")
    assert links["Prolific"] == (
        "https://survey.example.org/?PROLIFIC_PID={{%PROLIFIC_PID%}}"
        "&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
    )
    assert links["MTurk"] == "https://survey.example.org/?workerId=WORKER_ID&assignmentId=ASSIGNMENT_ID&hitId=HIT_ID"


def test_the_announcement_says_how_to_set_a_missing_admin_password() -> None:
    study = load_study(REPO / "data" / "study.toml")
    unset = "\n".join(announce("http://h:1", study, "sqlite:///x.db", password_set=False))
    assert "spinestudy survey set-password --db sqlite:///x.db" in unset
    assert "SPINESTUDY_ADMIN_PASSWORD_HASH" in unset
    assert "not set" not in "\n".join(announce("http://h:1", study, "sqlite:///x.db", password_set=True))
