"""A run's report.html as a person sees it: rendered by headless Chromium, every image loads, and the top view's
drawn pixels span both axes with the ground-truth (grey) and estimate (coloured) traces. The run is `rigor run`
of the session's small synthetic capture at the demo's test sizes (the page `rigor demo` writes, without
synthesizing another capture)."""
import json

import numpy as np
from chromium_helpers import dom_and_screenshot, probe_result
from pipeline_fixtures import TINY

from rigor.cli import main

PROBE = """<pre id="probe"></pre><script>window.addEventListener('load', () => {
  const imgs = [...document.images].map(i => ({ok: i.complete && i.naturalWidth > 0, alt: i.alt}));
  const r = document.querySelector('img.topview').getBoundingClientRect();
  document.getElementById('probe').textContent = JSON.stringify({imgs, top: [r.x, r.y, r.width, r.height],
    scroll: [window.scrollX, window.scrollY], dpr: window.devicePixelRatio});
});</script></body>"""


def _spread(mask: np.ndarray) -> tuple[float, float]:
    """5-95 % extent of a mask's pixels as fractions of its width and height."""
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    return (np.percentile(xs, 95) - np.percentile(xs, 5)) / w, (np.percentile(ys, 95) - np.percentile(ys, 5)) / h


def test_the_report_renders_in_chromium(small_capture, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 0
    page = out / "reconstruction" / "report.html"
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text().replace("</body>", PROBE))
    dom, shot = dom_and_screenshot(probed.as_uri(), tmp_path / "chrome", tmp_path / "shot.png")
    result = json.loads(probe_result(dom, "probe"))
    assert len(result["imgs"]) >= 5 and all(i["ok"] for i in result["imgs"]), result["imgs"]
    assert result["dpr"] == 1
    shot = shot.astype(int)
    x, y, w, h = (int(round(v)) for v in result["top"])
    top = shot[y:y + h, x:x + int(0.8 * w)]  # the plot without its colour bar
    sat = top.max(axis=2) - top.min(axis=2)
    estimate = sat > 80                                        # the error-coloured estimate
    grey = (sat < 20) & (top.mean(axis=2) > 120) & (top.mean(axis=2) < 215)  # the ground truth underneath
    assert estimate.sum() > 500 and grey.sum() > 500
    for mask in (estimate, grey):
        sx, sy = _spread(mask)
        assert sx > 0.3 and sy > 0.3, (sx, sy)  # a walk across the plane, not a line
