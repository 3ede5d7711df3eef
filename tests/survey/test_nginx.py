"""The deployment of docs/deploy.md, followed as the doc says, for real: the wheel in its own virtualenv, the
`spinestudy` account, the PostgreSQL role and database made as the postgres user, the environment file,
`init-db` and `set-password` with it sourced, gunicorn started by the doc's script for a machine without
systemd, and Debian's nginx with deploy/nginx.conf (TLS with a throwaway certificate, on loopback ports other
than 80 and 443); a participant in Chromium completes the study with every clip sent by nginx
(X-Accel-Redirect).

Each shell block is read from docs/deploy.md and run as written, with only what a deployment puts its own
replaced (the folder for /srv/spinestudy and /etc/spinestudy.env, ports, passwords, certificate, the wheel's
path); each replaced text must be in the block, so the test follows the doc as shipped. Where this machine
cannot do what the doc says, the test does the nearest thing and says so: `apt-get install` is checked
against the installed packages (certbot is not needed for a throwaway certificate), the wheel's heavy
dependencies come from this virtualenv (tests/shared.py, install_wheel) instead of PyPI, and the
`/usr/local/bin` link is left out.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, expect
from sqlalchemy.engine import make_url

from tests.shared import install_wheel, spinestudy_wheel
from tests.survey.conftest import REPO, free_port, postgres_server_url
from tests.survey.test_browser import browser, finish

__all__ = ["browser"]  # the module's Chromium, shared with test_browser

pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.postgres]

NGINX = shutil.which("nginx") or "/usr/sbin/nginx"
DOC = REPO / "docs" / "deploy.md"
SITE = REPO / "deploy" / "nginx.conf"
ACCOUNT = "spinestudy"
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


def doc_block(after: str) -> str:
    """The first fenced block of docs/deploy.md after the line that holds `after`."""
    text = DOC.read_text(encoding="utf-8")
    at = text.find(after)
    assert at >= 0, f"docs/deploy.md no longer says {after!r}"
    found = re.compile(r"^ *```[a-z]*\n(.*?)^ *```", re.S | re.M).search(text, at)
    assert found, f"docs/deploy.md has no code block after {after!r}"
    return "\n".join(line.strip() for line in found.group(1).splitlines())


def replaced(text: str, *pairs: tuple[str, str]) -> str:
    for shipped, here in pairs:
        assert shipped in text, f"docs/deploy.md no longer has {shipped!r} where the test expects it"
        text = text.replace(shipped, here)
    return text


def shell(script: str, stdin: str = "", env: dict[str, str] | None = None) -> None:
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script],
        input=stdin,
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=180,
        start_new_session=True,  # no terminal: password prompts read the piped answers
    )
    assert done.returncode == 0, f"{script}\n{done.stdout}{done.stderr}"


def site(root: Path, stimuli: Path, https: int, http: int, upstream: int) -> str:
    """deploy/nginx.conf with this machine's values where a deployment puts its own."""
    return replaced(
        SITE.read_text(),
        ("listen 443 ssl", f"listen 127.0.0.1:{https} ssl"),
        ("listen 80;", f"listen 127.0.0.1:{http};"),
        ("/etc/letsencrypt/live/survey.example.org/fullchain.pem", str(root / "cert.pem")),
        ("/etc/letsencrypt/live/survey.example.org/privkey.pem", str(root / "key.pem")),
        ("/srv/spinestudy/data/stimuli/", f"{stimuli}/"),
        ("http://127.0.0.1:8000", f"http://127.0.0.1:{upstream}"),
    )


def installed(block: str) -> str:
    """The block without its `apt-get install` lines, whose packages must be installed already (make setup
    installs them; certbot is not needed for a throwaway certificate)."""
    kept = []
    for line in block.splitlines():
        if not line.startswith("apt-get install"):
            kept.append(line)
            continue
        for name in (n for n in line.split()[2:] if "certbot" not in n):
            state = subprocess.run(["dpkg-query", "-W", "-f=${Status}", name], capture_output=True, text=True).stdout
            assert state.endswith(" installed"), f"{name} (docs/deploy.md) is not installed: add it to make setup"
    return "\n".join(kept)


def debian_python() -> str:
    """Debian's python3, the `python3` of the doc's `python3 -m venv` (python3-venv): the service account can
    run it, unlike an interpreter under root's home. It must be this interpreter's minor version, whose
    site-packages the wheel's virtualenv borrows."""
    python = "/usr/bin/python3"
    version = subprocess.run(
        [python, "-c", "import sys; print(sys.version_info[:2])"], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert version == str(sys.version_info[:2]), (
        f"Debian's python3 is {version}, this interpreter {sys.version_info[:2]}"
    )
    return python


def install_as_documented(srv: Path, tmp_path_factory: pytest.TempPathFactory) -> bool:
    """Step 1: the packages, the account, the virtualenv and the wheel. True if the account was made here."""
    step = doc_block("1. Install the wheel, no development extras")
    installed(step)
    made = subprocess.run(["id", "-u", ACCOUNT], capture_output=True).returncode != 0
    for line in step.splitlines():
        if line.startswith("useradd") and made:
            shell(replaced(line, ("/srv/spinestudy", str(srv))))
        elif line.startswith("/srv/spinestudy/venv/bin/pip install"):
            install_wheel(spinestudy_wheel(tmp_path_factory), srv / "venv", debian_python())
    srv.mkdir(exist_ok=True)  # an account from an earlier run has its home elsewhere
    shell(f"chown {ACCOUNT}: {srv}")  # as useradd --create-home leaves it: the service writes its logs there
    return made


@pytest.fixture(scope="module")
def deployment(stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    if not Path(NGINX).exists():
        pytest.fail("nginx is not installed: `make setup` installs Debian's nginx (SYSTEM_PACKAGES)")
    top = Path(tempfile.mkdtemp(prefix="spinestudy-deploy-"))  # the service account must reach it: not under
    top.chmod(0o755)  # pytest's private temporary folder
    srv, root = top / "srv", top / "nginx"
    root.mkdir()
    made_account = install_as_documented(srv, tmp_path_factory)
    server = make_url(postgres_server_url())
    psql = {"PGPORT": str(server.port or 5432)}
    password = secrets.token_hex(8)
    drop = (
        "runuser -u postgres -- dropdb --if-exists --force survey; runuser -u postgres -- dropuser --if-exists survey"
    )
    shell(drop, env=psql)
    gunicorn = free_port()
    try:
        shell(
            installed(doc_block("create a role and a database owned by it")),
            stdin=f"{password}\n{password}\n",
            env=psql,
        )
        data = srv / "data"
        shutil.copytree(stimuli, data / "stimuli")  # step 2: a stimuli folder built elsewhere, copied over
        shutil.copy(stimuli / "study.toml", data / "study.toml")
        shell(f"chown -R {ACCOUNT}: {data}")
        environment = top / "spinestudy.env"
        environment.write_text(
            replaced(
                doc_block("`/etc/spinestudy.env` (mode 0600, owned by root):"),
                ("survey:secret@127.0.0.1/survey", f"survey:{password}@127.0.0.1:{psql['PGPORT']}/survey"),
                ("/srv/spinestudy", str(srv)),
                ("<output of: python3 -c 'import secrets; print(secrets.token_hex(32))'>", secrets.token_hex(32)),
            )
            + "\n"
        )
        environment.chmod(0o600)
        bin_ = srv / "venv" / "bin"
        sourced = f"set -a; . {environment}; set +a; cd {srv}; "
        shell(sourced + f"{bin_}/spinestudy survey init-db")  # step 3, with the file sourced
        admin = secrets.token_urlsafe(12)
        shell(sourced + f"{bin_}/spinestudy survey set-password", stdin=f"{admin}\n{admin}\n")
        serve = srv / "serve.sh"
        serve.write_text(
            replaced(
                doc_block("from a script, e.g. `/srv/spinestudy/serve.sh`:"),
                ("/etc/spinestudy.env", str(environment)),
                ("/srv/spinestudy", str(srv)),
                ("127.0.0.1:8000", f"127.0.0.1:{gunicorn}"),
            )
            + "\n"
        )
        shell(f"sh {serve}")
        https, http = free_port(), free_port()
        subprocess.run(
            ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1"]
            + ["-keyout", str(root / "key.pem"), "-out", str(root / "cert.pem")],
            check=True,
            capture_output=True,
        )
        (root / "site.conf").write_text(site(root, data / "stimuli", https, http, gunicorn))
        (root / "nginx.conf").write_text(MAIN.format(root=root))
        nginx = subprocess.Popen([NGINX, "-p", str(root), "-c", str(root / "nginx.conf")], stderr=subprocess.DEVNULL)
        try:
            for _ in range(900):  # bounded: up to about 90 s for gunicorn's workers on a loaded machine
                try:
                    if httpx.get(f"https://127.0.0.1:{https}/admin/login", verify=False, timeout=1).status_code == 200:
                        break
                except httpx.TransportError:
                    if nginx.poll() is not None:
                        raise RuntimeError(f"nginx exited: {(root / 'error.log').read_text()[-2000:]}") from None
                time.sleep(0.1)
            else:
                raise RuntimeError(f"gunicorn did not answer: {(srv / 'error.log').read_text()[-2000:]}")
            yield f"https://127.0.0.1:{https}"
        finally:
            nginx.terminate()
            nginx.wait(timeout=10)
    finally:
        pid = srv / "gunicorn.pid"
        if pid.is_file():
            shell(f"kill -TERM $(cat {pid})")  # the doc's stop; in-flight requests finish
            for _ in range(200):
                if not pid.exists():
                    break
                time.sleep(0.05)
        shell(drop, env=psql)
        if made_account:
            subprocess.run(["userdel", ACCOUNT], capture_output=True)
        shutil.rmtree(top, ignore_errors=True)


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
