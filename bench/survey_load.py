"""Load benchmark: N simulated participants complete the survey at once, against gunicorn.

Runs on 127.0.0.1 only, first on SQLite, then on PostgreSQL (the server
`scripts/postgres.sh` starts). Each participant goes through the whole study
once (consent, screen check, practice, trials), so the load is bounded. By
default participants behave like people: they start within the first
`--ramp-s` seconds, watch each clip for `--watch-s` seconds (the study's
clip length) and take a moment to answer; `--no-pace` makes them fire requests back to back (a throughput test).
Every participant downloads every clip in full from its per-assignment URL
(the server believes an `ended` only for a clip it delivered whole), through the
gunicorn workers (`SPINESTUDY_MEDIA_SENDER=app`). Prints answers per second,
answer latency p50/p99 as the clients saw it and as gunicorn measured it, the
megabytes of clips downloaded, errors and lost answers (acknowledged by the
server but not in the database).

    .venv/bin/python bench/survey_load.py --participants 200
"""

from __future__ import annotations

import argparse
import os
import secrets
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
from sqlalchemy import create_engine, select, text
from sqlalchemy.engine import make_url

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from survey_app.config import SurveyConfig  # noqa: E402
from survey_app.db import make_engine, session_factory  # noqa: E402
from survey_app.models import Participant, Stimulus, TrialResponse  # noqa: E402
from survey_app.simulate import Outcome, Pace, take_part  # noqa: E402
from tests.survey.conftest import Server, build_stimuli  # noqa: E402

ANSWER_MEAN_S = 3.0  # time from a clip's end to the answer, exponential


def participants(url: str, ids: list[str], paced: bool, ramp_s: float, watch_s: float) -> list[Outcome]:
    """One client process: a thread per participant, all at once."""

    def one(pid: str) -> Outcome:
        rng = np.random.default_rng(int(pid.rsplit("x", 1)[1]))
        pace = (lambda _clip: Pace(0, watch_s, float(rng.exponential(ANSWER_MEAN_S)))) if paced else None
        time.sleep(rng.uniform(0, ramp_s) if paced else 0.0)

        def choose(_clip: str) -> tuple[str, str, str, str]:
            most, least, interact = rng.choice(["L", "M", "R"], size=3)
            return str(most), str(least), str(interact), ""

        limits = httpx.Limits(max_connections=2)
        with httpx.Client(base_url=url, timeout=30.0, limits=limits) as http:
            return take_part(http, pid, choose, rng, duplicate_share=0.1, retry_for_s=120, pace=pace)

    with ThreadPoolExecutor(max_workers=len(ids)) as pool:
        return list(pool.map(one, ids))


def run_load(url: str, args: argparse.Namespace) -> tuple[list[Outcome], float]:
    run = secrets.token_hex(3)
    ids = [f"bench{run}x{i}" for i in range(args.participants)]
    k = args.client_processes
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=k) as pool:
        chunks = pool.map(
            participants,
            [url] * k,
            [ids[i::k] for i in range(k)],
            [args.pace] * k,
            [args.ramp_s] * k,
            [args.watch_s] * k,
        )
        outcomes = [o for chunk in chunks for o in chunk]
    return outcomes, time.perf_counter() - started


def lost_answers(database_url: str, outcomes: list[Outcome]) -> int:
    engine = make_engine(database_url)
    with session_factory(engine)() as session:
        stored = {
            (key, clip)
            for key, clip in session.execute(
                select(Participant.participant_key, Stimulus.clip_id)
                .select_from(TrialResponse)
                .join(Participant, TrialResponse.participant_id == Participant.id)
                .join(Stimulus, TrialResponse.stimulus_id == Stimulus.id)
            )
        }
    engine.dispose()
    return sum((o.participant_id, clip) not in stored for o in outcomes for clip in o.acknowledged)


def postgres_database() -> tuple[str, str]:
    server = (
        os.environ.get("SPINESTUDY_TEST_POSTGRES_URL")
        or subprocess.run(
            ["bash", str(REPO / "scripts" / "postgres.sh")], check=True, capture_output=True, text=True
        ).stdout.strip()
    )
    name = f"spinestudy_bench_{secrets.token_hex(3)}"
    with create_engine(server, isolation_level="AUTOCOMMIT").connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    return make_url(server).set(database=name).render_as_string(hide_password=False), server


def drop_postgres(server: str, url: str) -> None:
    engine = create_engine(server, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE "{make_url(url).database}" WITH (FORCE)'))
    engine.dispose()


def server_answer_ms(access_log: Path) -> np.ndarray:
    """Answer handling times as gunicorn measured them, without the client's queueing."""
    seconds = [
        float(line.split()[3]) for line in access_log.read_text().splitlines() if line.startswith("POST /api/answer ")
    ]
    return np.array(seconds) * 1000


def bench(backend: str, database_url: str, stimuli: Path, args: argparse.Namespace) -> None:
    access_log = stimuli.parent / f"access-{backend}.log"
    server = Server(
        SurveyConfig(database_url, stimuli, stimuli / "study.toml"),
        workers=args.workers,
        threads=args.threads,
        access_log=access_log,
        env={"SPINESTUDY_MEDIA_SENDER": args.media_sender},
    )
    server.start()
    try:
        outcomes, wall_s = run_load(server.url, args)
    finally:
        server.stop()
    latencies_ms = np.array([lat for o in outcomes for lat in o.latencies_s]) * 1000
    served_ms = server_answer_ms(access_log)
    answers = sum(len(o.acknowledged) for o in outcomes)
    errors = sum(o.errors for o in outcomes)
    downloaded_mb = sum(o.downloaded_bytes for o in outcomes) / 1e6
    print(
        f"{backend:10s} participants={args.participants} workers={args.workers}x{args.threads} "
        f"answers={answers} answers/s={answers / wall_s:.0f} "
        f"p50={np.percentile(latencies_ms, 50):.1f}ms p99={np.percentile(latencies_ms, 99):.1f}ms "
        f"(in server p50={np.percentile(served_ms, 50):.1f}ms p99={np.percentile(served_ms, 99):.1f}ms) "
        f"errors={errors} lost={lost_answers(database_url, outcomes)} completed={sum(o.completed for o in outcomes)} "
        f"clips-downloaded={downloaded_mb:.1f}MB "
        f"wall={wall_s:.1f}s paced={args.pace} media={args.media_sender} load-average={os.getloadavg()[0]:.1f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--workers", type=int, default=4, help="gunicorn worker processes")
    parser.add_argument("--threads", type=int, default=4, help="threads per gunicorn worker")
    parser.add_argument("--client-processes", type=int, default=2)
    parser.add_argument("--backends", default="sqlite,postgresql")
    parser.add_argument("--pace", action=argparse.BooleanOptionalAction, default=True, help="watch clips in real time")
    parser.add_argument("--ramp-s", type=float, default=10.0, help="participants arrive within this many seconds")
    parser.add_argument(
        "--watch-s", type=float, default=10.0, help="time spent watching each clip (the study's clips are 10 s)"
    )
    parser.add_argument(
        "--media-sender",
        choices=("app", "x-accel-redirect"),
        default="app",
        help="who sends the clips: app (every byte through the workers) or x-accel-redirect (no nginx here: the "
        "app credits the range and sends nothing, to see what streaming costs the answers)",
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        stimuli = build_stimuli(Path(tmp) / "stimuli")
        for backend in args.backends.split(","):
            if backend == "sqlite":
                bench(backend, f"sqlite:///{tmp}/bench.db", stimuli, args)
            else:
                url, server = postgres_database()
                try:
                    bench(backend, url, stimuli, args)
                finally:
                    drop_postgres(server, url)


if __name__ == "__main__":
    main()
