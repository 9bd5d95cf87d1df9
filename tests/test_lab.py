"""``./reproduce.sh lab`` in a real browser: headless Chromium loads the lab, opens one
executed notebook and finds its first figure, the notebook's own first PNG output.

Chromium is driven through the DevTools protocol over a websocket (tornado's client, which
jupyter-server brings into the lock). Debian's package: ``apt-get install -y chromium``;
without it the test is skipped and says so. The screenshot is kept under the test's tmp
(``lab.png``; pytest keeps the last runs' tmp folders), and its path is printed.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.request
import uuid
from pathlib import Path

import pytest

from progal.config import REPO_ROOT

pytestmark = pytest.mark.slow

#: The executed notebook the browser opens (committed), and the lab's copy of it.
NOTEBOOK = "results/default/notebooks/13_suites.ipynb"
LAB_COPY = "runs/lab/default/13_suites.ipynb"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str, timeout: float = 2.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.read()


def _wait(url: str, proc: subprocess.Popen, what: str, limit: float = 90.0) -> bytes:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise AssertionError(f"{what} exited with {proc.returncode}")
        try:
            return _get(url)
        except OSError:
            time.sleep(0.5)
    raise AssertionError(f"{what} did not answer {url} within {limit:.0f} s")


def _first_png(path: Path) -> tuple[int, str]:
    """(cell index, base64 data) of the notebook's first image/png output."""
    nb = json.loads(path.read_text())
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []):
            data = out.get("data", {}).get("image/png")
            if data:
                return i, "".join(data).replace("\n", "")
    raise AssertionError(f"{path} has no figure")


class _DevTools:
    """One page's DevTools session: ``call(method, **params)`` -> its result."""

    def __init__(self, conn) -> None:
        self.conn, self.next_id = conn, 0

    async def call(self, method: str, **params):
        self.next_id += 1
        mine = self.next_id
        await self.conn.write_message(json.dumps({"id": mine, "method": method, "params": params}))
        while True:
            msg = await self.conn.read_message()
            if msg is None:
                raise AssertionError("the DevTools connection closed")
            reply = json.loads(msg)
            if reply.get("id") == mine:
                if "error" in reply:
                    raise AssertionError(f"{method}: {reply['error']}")
                return reply["result"]

    async def js(self, expression: str):
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")


#: What the page shows of its first figure: the first rendered image of a notebook output.
FIND_FIGURE = """(() => {
  const img = document.querySelector('.jp-Notebook .jp-RenderedImage img');
  const title = [...document.querySelectorAll('.lm-TabBar-tabLabel')]
    .map(e => e.textContent.trim()).filter(Boolean).join(', ');
  if (!img) {
    const outer = document.querySelector('.jp-Notebook .jp-WindowedPanel-outer')
      || document.querySelector('.jp-Notebook');
    if (outer) outer.scrollTop += 600;
    return {found: false, tab: title};
  }
  img.scrollIntoView({block: 'center'});
  return {found: true, src: img.src.slice(0, 400), width: img.naturalWidth,
          height: img.naturalHeight, complete: img.complete,
          tab: title};
})()"""


async def _browse(devtools_port: int, url: str, shot: Path, limit: float = 90.0) -> dict:
    from tornado.websocket import websocket_connect

    pages = json.loads(_get(f"http://127.0.0.1:{devtools_port}/json/list"))
    page = next(p for p in pages if p.get("type") == "page")
    conn = await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=1 << 28)
    try:
        dt = _DevTools(conn)
        await dt.call("Page.enable")
        await dt.call("Page.navigate", url=url)
        end = time.monotonic() + limit
        seen: dict = {}
        while time.monotonic() < end:
            seen = await dt.js(FIND_FIGURE) or {}
            if seen.get("found") and seen.get("complete") and seen.get("width"):
                break
            await asyncio.sleep(1.0)
        await asyncio.sleep(0.5)  # the scroll settles before the picture
        png = await dt.call("Page.captureScreenshot", format="png")
        shot.write_bytes(base64.b64decode(png["data"]))
        seen["title"] = await dt.js("document.title")
        return seen
    finally:
        conn.close()


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="Chromium is not installed: on Debian, apt-get install -y chromium (root)",
)
def test_the_lab_opens_an_executed_notebook_and_shows_its_first_figure(tmp_path) -> None:
    notebook = REPO_ROOT / NOTEBOOK
    cell, png = _first_png(notebook)
    lab_port, devtools_port = _free_port(), _free_port()
    token = uuid.uuid4().hex
    env = {
        **os.environ,
        "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"),
        "JUPYTER_CONFIG_DIR": str(tmp_path / "config"),  # no user settings of this machine
        "JUPYTERLAB_WORKSPACES_DIR": str(tmp_path / "workspaces"),
    }
    lab_log = (tmp_path / "lab.log").open("w")
    lab = subprocess.Popen(
        [
            str(REPO_ROOT / "reproduce.sh"),
            "lab",
            "--no-browser",
            f"--port={lab_port}",
            "--ServerApp.ip=127.0.0.1",
            f"--IdentityProvider.token={token}",
            f"--LabApp.workspaces_dir={tmp_path / 'workspaces'}",
        ],
        cwd=REPO_ROOT,
        env=env,
        stdout=lab_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    browser = None
    try:
        _wait(f"http://127.0.0.1:{lab_port}/api/status?token={token}", lab, "./reproduce.sh lab")
        browser = subprocess.Popen(
            [
                CHROMIUM,
                "--headless=new",
                "--no-sandbox",  # root in a container has no user namespace for the sandbox
                "--disable-gpu",
                "--no-first-run",
                "--window-size=1400,1000",
                f"--remote-debugging-port={devtools_port}",
                "--remote-allow-origins=*",
                f"--user-data-dir={tmp_path / 'chromium'}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=(tmp_path / "chromium.log").open("w"),
            start_new_session=True,
        )
        version = json.loads(
            _wait(f"http://127.0.0.1:{devtools_port}/json/version", browser, "chromium")
        )
        url = f"http://127.0.0.1:{lab_port}/lab/tree/{LAB_COPY}?token={token}"
        shot = tmp_path / "lab.png"
        seen = asyncio.run(_browse(devtools_port, url, shot))
    finally:
        if browser is not None:
            _stop(browser)
        _stop(lab)
        lab_log.close()
    print(f"{version['Browser']}: {url.split('?')[0]}")
    size = f"{seen.get('width')} x {seen.get('height')} px"
    print(f"first figure: cell {cell}, {size}, tab {seen.get('tab')!r}")
    print(f"screenshot: {shot} ({shot.stat().st_size} bytes)")
    assert seen.get("found"), f"no figure rendered in the lab: {seen} (log: {tmp_path / 'lab.log'})"
    assert seen["src"].startswith("data:image/png;base64,")
    assert png.startswith(seen["src"].removeprefix("data:image/png;base64,")[:300]), (
        "the lab's first figure is not the notebook's first PNG output"
    )
    assert "13_suites.ipynb" in (seen.get("tab") or ""), f"the lab's tabs: {seen.get('tab')}"
    assert (REPO_ROOT / LAB_COPY).read_bytes() == notebook.read_bytes()  # a copy, untouched
    assert shot.stat().st_size > 10_000 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
