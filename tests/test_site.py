"""The documentation site in a real browser: ``mkdocs build --strict``, served
on 127.0.0.1, pages loaded in headless Chromium (Debian's ``chromium``):
no console error, no request that fails (figures, scripts, styles, fonts:
nothing is fetched from another host), the equations and figures on the
page. A control page with a script error and a missing figure shows that
both checks see what they look for."""

import http.server
import os
import re
import shutil
import subprocess
import sys
import threading
from functools import partial

import pytest
from conftest import REPO

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("site"),  # one build and one server (conftest.py)
    pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (install.sh as root)"),
]


class _Log(http.server.SimpleHTTPRequestHandler):
    failed: list = []

    def log_request(self, code="-", size="-"):
        if int(code) >= 400:
            self.failed.append((self.path, int(code)))

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (out / "control").mkdir()
    (out / "control" / "index.html").write_text(
        "<html><body><img src='missing.png'><script>undefined_name();</script></body></html>"
    )
    handler = partial(_Log, directory=str(out))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}", out
    server.shutdown()


def _load(url: str):
    """(DOM after the scripts ran, console errors, failed requests) of ``url``."""
    _Log.failed = []
    r = subprocess.run(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
            "--dump-dom",
            url,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    console = [
        line
        for line in r.stderr.splitlines()
        if "CONSOLE" in line and re.search(r"error|uncaught|failed", line, re.I)
    ]
    return r.stdout, console, list(_Log.failed)


def test_the_control_page_shows_that_errors_are_seen(served):
    base, _ = served
    dom, console, failed = _load(f"{base}/control/")
    assert any("undefined_name" in line for line in console), console
    assert ("/control/missing.png", 404) in failed


@pytest.mark.parametrize(
    "page,expect",
    [
        ("", "Getting started"),
        ("envs/quadrotor/", "Reference policies"),
        # the display equations typeset as MathML, with their numbers
        (
            "theory/",
            (
                '<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">',
                '<span class="eqno">(129)</span>',
            ),
        ),
        ("gallery/", "robustness_quad_mass"),
        ("api/", "reward_terms"),
        # figures, and a list right below its paragraph, as GitHub reads it (docs/hooks.py)
        ("results/", ("<img", "<li>the arm and the FJR use 4 past actions")),
    ],
)
def test_a_page_loads_without_errors_with_its_content(served, page, expect):
    base, out = served
    dom, console, failed = _load(f"{base}/{page}")
    assert not console, console
    assert not failed, failed
    for text in (expect,) if isinstance(expect, str) else expect:
        assert text in dom, text
    # every figure of the page is a file of the site (and was fetched: no failure above)
    for src in re.findall(r'<img[^>]+src="([^"]+)"', dom):
        assert not re.match(r"^[a-z]+://(?!127\.0\.0\.1)", src), src
    assert "fonts.googleapis" not in dom and "cdn." not in dom
