"""Headless Chromium for the tests that look at pages (the report, the viewer). Installed by
scripts/setup-env.sh; a missing browser fails the test with that instruction (no skip)."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
WINDOW = (1200, 7000)


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise AssertionError("chromium is not installed: run scripts/setup-env.sh (it installs it with apt-get)")
    return exe


def _run(url: str, profile: Path, extra: list[str], timeout_s: float) -> str:
    cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}", *extra, url]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    return out.stdout


def dom_and_screenshot(url: str, profile: Path, out: Path, budget_ms: int = 5000,
                       timeout_s: float = 90) -> tuple[str, np.ndarray]:
    """The DOM after the page's scripts ran (``budget_ms`` of virtual time) and a (H, W, 3) RGB uint8
    screenshot at :data:`WINDOW`, from one browser run."""
    dom = _run(url, profile, [f"--virtual-time-budget={budget_ms}", "--dump-dom", f"--screenshot={out}"], timeout_s)
    img = cv2.imread(str(out), cv2.IMREAD_COLOR)
    if img is None:
        raise AssertionError(f"chromium wrote no screenshot to {out}")
    return dom, img[..., ::-1]


def probe_result(dom: str, element_id: str) -> str:
    """The text of ``<pre id=element_id>`` in a dumped DOM (written there by an injected probe script)."""
    m = re.search(rf'<pre id="{element_id}">(.*?)</pre>', dom, re.S)
    if m is None:
        raise AssertionError(f"the page's probe did not run (no #{element_id} in the DOM)")
    return m.group(1)
