"""The deployment of docs/deploy.md for real: Debian's nginx with deploy/nginx.conf (TLS with a throwaway
certificate, on loopback ports other than 80 and 443), gunicorn with the documented environment and
PostgreSQL; a participant in Chromium completes the study with every clip sent by nginx (X-Accel-Redirect).

Only what a deployment changes in deploy/nginx.conf is replaced (host name, ports, certificate, stimuli
folder, gunicorn's address); each replaced text must be in the file, so the test follows the file as shipped.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, expect

from survey_app.config import SurveyConfig
from tests.survey.conftest import REPO, Server, free_port, postgres_server_url
from tests.survey.test_browser import browser, finish

__all__ = ["browser"]  # the module's Chromium, shared with test_browser

pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.postgres]

NGINX = shutil.which("nginx") or "/usr/sbin/nginx"
SITE = REPO / "deploy" / "nginx.conf"
MAIN = """user root;
daemon off;
worker_processes 1;
pid {root}/nginx.pid;
error_log {root}/error.log;
events {{ worker_connections 64; }}
http {{
    include /etc/nginx/mime.types;
    access_log {root}/access.log;
    client_body_temp_path {root}/body;
    proxy_temp_path {root}/proxy;
    fastcgi_temp_path {root}/fastcgi;
    uwsgi_temp_path {root}/uwsgi;
    scgi_temp_path {root}/scgi;
    include {root}/site.conf;
}}
"""


def site(root: Path, stimuli: Path, https: int, http: int, upstream: int) -> str:
    """deploy/nginx.conf with this machine's values where a deployment puts its own."""
    text = SITE.read_text()
    for shipped, here in (
        ("listen 443 ssl", f"listen 127.0.0.1:{https} ssl"),
        ("listen 80;", f"listen 127.0.0.1:{http};"),
        ("/etc/letsencrypt/live/survey.example.org/fullchain.pem", str(root / "cert.pem")),
        ("/etc/letsencrypt/live/survey.example.org/privkey.pem", str(root / "key.pem")),
        ("/srv/spinestudy/data/stimuli/", f"{stimuli}/"),
        ("http://127.0.0.1:8000", f"http://127.0.0.1:{upstream}"),
    ):
        assert shipped in text, f"deploy/nginx.conf no longer has {shipped!r}"
        text = text.replace(shipped, here)
    return text


@pytest.fixture(scope="module")
def deployment(stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    if not Path(NGINX).exists():
        pytest.fail("nginx is not installed: `make setup` installs Debian's nginx (SYSTEM_PACKAGES)")
    root = tmp_path_factory.mktemp("nginx")
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1"]
        + ["-keyout", str(root / "key.pem"), "-out", str(root / "cert.pem")],
        check=True,
        capture_output=True,
    )
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    server_url = make_url(postgres_server_url())
    name = f"spinestudy_nginx_{root.name.replace('-', '_')}"[:60]
    admin = create_engine(server_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    config = SurveyConfig(
        server_url.set(database=name).render_as_string(hide_password=False), stimuli, stimuli / "study.toml", proxies=1
    )
    environment = {"SPINESTUDY_SECURE_COOKIES": "1", "SPINESTUDY_MEDIA_SENDER": "x-accel-redirect"}
    gunicorn = Server(config, workers=2, threads=2, env=environment)
    gunicorn.start()
    https, http = free_port(), free_port()
    (root / "site.conf").write_text(site(root, stimuli, https, http, gunicorn.port))
    (root / "nginx.conf").write_text(MAIN.format(root=root))
    nginx = subprocess.Popen([NGINX, "-p", str(root), "-c", str(root / "nginx.conf")], stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):  # bounded: up to about 20 s
            try:
                httpx.get(f"https://127.0.0.1:{https}/admin/login", verify=False, timeout=1)
                break
            except httpx.TransportError:
                if nginx.poll() is not None:
                    raise RuntimeError(f"nginx exited: {(root / 'error.log').read_text()[-2000:]}") from None
                time.sleep(0.1)
        yield f"https://127.0.0.1:{https}"
    finally:
        nginx.terminate()
        nginx.wait(timeout=10)
        gunicorn.stop()
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def test_a_participant_completes_the_study_through_nginx_with_clips_sent_by_nginx(
    deployment: str, browser: Browser
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 800}, ignore_https_errors=True)
    page = context.new_page()
    clips: list[tuple[int, str]] = []
    page.on("response", lambda r: clips.append((r.status, r.url)) if "/media/" in r.url else None)
    page.goto(f"{deployment}/?PROLIFIC_PID=nginx1&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")  # a form post over HTTPS on a port other than 443: the Host keeps its port
    page.click("#start-practice")
    finish(page, 4)  # the practice and three trials
    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    assert clips and all(status in (200, 206) for status, _ in clips)
    context.close()


def test_the_clips_folder_is_not_served_directly(deployment: str) -> None:
    direct = httpx.get(f"{deployment}/protected-stimuli/clips/practice.webm", verify=False)
    assert direct.status_code == 404
    assert httpx.get(f"{deployment}/protected-stimuli/manifest.json", verify=False).status_code == 404
