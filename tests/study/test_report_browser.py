"""The report in a real browser: headless Chromium (Debian's ``chromium``) loads ``index.html``.

Checks: the DOM Chromium builds holds every table with all its rows; every ``<img>`` and
``<video>`` source is a file on disk; each figure, shown alone in a probe page, is drawn (its
screenshot region is not blank, unlike a broken image); a screenshot of the report is not blank.
Skipped, with the reason, where no Chromium is installed. Uses the session's quick
reproduction (``test_reproduce.quick_reproduction``) and the committed reference copy.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from test_reproduce import REFERENCE, quick_reproduction

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(b)), None)
_MISSING = ("headless Chromium not found: install Debian's `chromium` package "
            "(apt-get install -y chromium; .ci/run does) to run the browser checks")
#: Set by .ci/run: there, a missing browser is a failure, not a skip.
REQUIRED = os.environ.get("TESTBED_REQUIRE_BROWSER") == "1"
pytestmark = pytest.mark.skipif(BROWSER is None and not REQUIRED, reason=_MISSING)


@pytest.fixture(autouse=True)
def _browser_present() -> None:
    if BROWSER is None:
        pytest.fail(_MISSING + " (TESTBED_REQUIRE_BROWSER=1)")
_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run",
          "--hide-scrollbars", "--allow-file-access-from-files")


def chromium(page: Path, tmp: Path, *args: str) -> str:
    """Run headless Chromium on ``page``; its stdout."""
    assert BROWSER is not None
    cmd = [BROWSER, *_FLAGS, f"--user-data-dir={tmp / 'profile'}", *args, page.as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


class _Dom(HTMLParser):
    """Tables (id -> row count of tbody), img and video sources, of a dumped DOM."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, int] = {}
        self.media: list[tuple[str, str]] = []
        self._table: str | None = None
        self._body = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table":
            self._table = a.get("id") or f"table{len(self.rows)}"
            self.rows[self._table] = 0
        elif tag == "tbody":
            self._body = True
        elif tag == "tr" and self._body and self._table:
            self.rows[self._table] += 1
        elif tag in ("img", "video") and a.get("src"):
            self.media.append((tag, str(a["src"])))

    def handle_endtag(self, tag: str) -> None:
        if tag == "tbody":
            self._body = False
        elif tag == "table":
            self._table = None


def _dom(report: Path, tmp: Path) -> _Dom:
    parser = _Dom()
    parser.feed(chromium(report / "index.html", tmp, "--dump-dom"))
    return parser


def _screenshot(page: Path, tmp: Path, size: tuple[int, int]) -> np.ndarray:
    from PIL import Image

    shot = tmp / f"{page.stem}.png"
    chromium(page, tmp, f"--screenshot={shot}", f"--window-size={size[0]},{size[1]}")
    return np.asarray(Image.open(shot).convert("L"), dtype=float)


def _check_report(report: Path, tmp: Path) -> _Dom:
    dom = _dom(report, tmp)
    context = json.loads((report / "report.json").read_text())
    for table in context["tables"]:
        assert dom.rows.get(table["id"]) == len(table["rows"]), table["id"]
    for key in ("stages_s", "versions", "machine"):
        assert dom.rows.get(key) == len(context[key]), key
    imgs = [src for tag, src in dom.media if tag == "img"]
    assert imgs and sorted(imgs) == sorted(f["png"] for f in context["figures"])
    missing = [src for _, src in dom.media if not (report / src).is_file()]
    assert missing == [], f"the page shows files that do not exist: {missing}"
    page = _screenshot(report / "index.html", tmp, (1280, 2400))
    assert page.std() > 10.0 and (page < 128).mean() > 0.005, "the report renders blank"
    return dom


def _check_images_draw(report: Path, tmp: Path, srcs: list[str]) -> None:
    """Each image alone in a 400 x 300 box of a white probe page: the box is not blank."""
    probe = tmp / "probe.html"
    boxes = "".join(f'<img src="{(report / s).as_uri()}" style="display:block;width:400px;'
                    'height:300px;margin:0;border:0">' for s in srcs)
    probe.write_text(f'<!DOCTYPE html><html><body style="margin:0;background:#fff">{boxes}'
                     "</body></html>")
    shot = _screenshot(probe, tmp, (400, 300 * len(srcs)))
    for i, src in enumerate(srcs):
        box = shot[300 * i:300 * (i + 1)]
        assert box.std() > 15.0 and (box < 200).mean() > 0.01, f"{src} does not draw"


def test_quick_report_renders_in_chromium(tmp_path: Path) -> None:
    report = quick_reproduction().config.out
    dom = _check_report(report, tmp_path)
    assert len([m for m in dom.media if m[0] == "video"]) >= 2
    _check_images_draw(report, tmp_path, [src for tag, src in dom.media if tag == "img"])


def test_reference_report_renders_in_chromium(tmp_path: Path) -> None:
    assert (REFERENCE / "index.html").is_file(), "the shipped docs/reference-report/ is missing"
    dom = _check_report(REFERENCE, tmp_path)
    assert not [m for m in dom.media if m[0] == "video"]
    _check_images_draw(REFERENCE, tmp_path, [src for tag, src in dom.media if tag == "img"])
