"""The committed report as a reader sees it: rendered by a real browser (headless Chromium).

* at 420 px wide no element sticks out of the page (a wide table scrolls in its own box),
  and no identifier (check id, config key, claim id) is broken inside a word;
* every figure's text is at least 9 px tall on the screen at 1280 px and at 420 px (where a
  figure keeps the width its text needs and scrolls in its own box), each figure measured;
* printed to PDF (A4, the default), every page carries its number ("page i of N"), the
  sign-off with its decision block fills pages 1-2 and the appendices start on page 3, and
  every claim id prints whole (issue 25: the claims ledger printed "C U R - F I L T E R").

The report is this session's render of the committed one (conftest ``committed_render``);
nothing here builds a document.  The measurements run inside the page: a copy of
index.html with a small script appended (the report itself has no script) is loaded in an
iframe of the wanted width, the script measures and posts its numbers to the parent page,
and Chromium's ``--dump-dom`` prints the parent with them.  Needs the system packages
``chromium`` and ``poppler-utils`` (pdftotext, pdfinfo); skipped without them.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium): "
                                                         "the report is not checked in a real browser")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--mute-audio", "--hide-scrollbars")
TIMEOUT = 180  # seconds of wall time for one Chromium run (two cores shared by several jobs)
NARROW, WIDE = 420, 1280
MIN_FIGURE_TEXT_PX = 9.0

#: Measures the page it is appended to and posts the numbers to the parent page.
MEASURE = r"""
(function () {
  var vw = document.documentElement.clientWidth, bad = [], sizes = [], broken = [];
  function clipped(el) {  // inside a box that scrolls or clips: it cannot widen the page
    for (var a = el.parentElement; a && a !== document.documentElement; a = a.parentElement) {
      var o = getComputedStyle(a).overflowX;
      if (o === "auto" || o === "scroll" || o === "hidden" || o === "clip") return true;
    }
    return false;
  }
  var all = document.body.getElementsByTagName("*");
  for (var i = 0; i < all.length; i++) {
    var el = all[i];
    if (el.ownerSVGElement) continue;
    var r = el.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;
    if ((r.right > vw + 0.5 || r.left < -0.5) && !clipped(el))
      bad.push(el.tagName.toLowerCase() + (el.id ? "#" + el.id : "") + " " + Math.round(r.left) + ".." + Math.round(r.right));
  }
  var ids = document.querySelectorAll("code.id");
  for (var k = 0; k < ids.length; k++) {  // each word of an identifier on one line
    var walker = document.createTreeWalker(ids[k], NodeFilter.SHOW_TEXT), node;
    while ((node = walker.nextNode())) {
      var range = document.createRange();
      range.selectNodeContents(node);
      var lines = {}, rects = range.getClientRects();
      for (var q = 0; q < rects.length; q++) if (rects[q].width > 0) lines[Math.round(rects[q].top)] = 1;
      if (Object.keys(lines).length > 1) broken.push(node.textContent);
    }
  }
  function px(t) {  // a text's font size on the screen: its computed size times the SVG's scale
    var m = t.getScreenCTM();
    return m ? parseFloat(getComputedStyle(t).fontSize) * Math.sqrt(m.a * m.a + m.b * m.b) : null;
  }
  var texts = document.querySelectorAll("svg text");
  for (var j = 0; j < texts.length; j++) { var s = px(texts[j]); if (s !== null) sizes.push(s); }
  var figures = [], figs = document.querySelectorAll("figure");
  for (var f = 0; f < figs.length; f++) {  // each figure on its own: its number of texts and the smallest
    if (!figs[f].querySelector("svg")) continue;
    var ts = figs[f].querySelectorAll("svg text"), least = null;
    for (var u = 0; u < ts.length; u++) { var z = px(ts[u]); if (z !== null && (least === null || z < least)) least = z; }
    figures.push({id: figs[f].id, texts: ts.length, min_text_px: least});
  }
  var result = {viewport: vw, scroll_width: document.documentElement.scrollWidth, overflowing: bad.slice(0, 20),
                n_overflowing: bad.length, identifiers: ids.length, broken_identifiers: broken.slice(0, 20),
                n_broken: broken.length, texts: sizes.length, min_text_px: sizes.length ? Math.min.apply(null, sizes) : null,
                figures: figures};
  window.parent.postMessage(JSON.stringify({frame: window.name, result: result}), "*");
})();
"""

#: A page that is too wide, so that the measurement is seen to fail.
CONTROL = ('<!DOCTYPE html><html><head><meta name="viewport" content="width=device-width"></head><body>'
           '<div style="width: 900px">a row that does not fit</div><p><code class="id">break_<wbr>me_'
           '<wbr>not</code></p><p style="width: 3em"><code class="id" style="overflow-wrap: anywhere">averyveryverylongword</code></p>'
           '<figure id="fig-tiny"><svg width="300" height="20" viewBox="0 0 3000 200"><text x="0" y="100" '
           'font-size="40">4 px on the screen</text></svg></figure><figure id="fig-no-text"><svg width="30" '
           'height="20"></svg></figure></body></html>')


def _chromium(*args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="wv-chromium-") as profile:
        return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True,
                              text=True, timeout=TIMEOUT, check=False)


def _frames_page(frames: dict[str, tuple[str, int]]) -> str:
    """A parent page with one iframe per ``{name: (file, width)}``; each frame's measurement
    lands in ``<pre id="wv-result">`` as JSON."""
    iframes = "".join(f'<iframe name="{n}" src="{src}" style="width:{w}px;height:1200px;border:0;display:block">'
                      f"</iframe>" for n, (src, w) in frames.items())
    return ('<!DOCTYPE html><html><body style="margin:0"><pre id="wv-result">{}</pre>' + iframes +
            '<script>var got = {}; window.addEventListener("message", function (e) { var m = JSON.parse(e.data); '
            'got[m.frame] = m.result; document.getElementById("wv-result").textContent = JSON.stringify(got); });'
            "</script></body></html>")


@pytest.fixture(scope="module")
def measured(committed_render, tmp_path_factory):
    """The measurements of the committed report at 420 and 1280 px, and of the control page."""
    d = tmp_path_factory.mktemp("browser")
    html = (committed_render / "index.html").read_text(encoding="utf-8")
    assert "<script" not in html   # the report has none: the measuring copy adds one
    (d / "measure.html").write_text(html.replace("</body>", f"<script>{MEASURE}</script>\n</body>"), encoding="utf-8")
    (d / "control.html").write_text(CONTROL.replace("</body>", f"<script>{MEASURE}</script></body>"), encoding="utf-8")
    frames = {"narrow": ("measure.html", NARROW), "wide": ("measure.html", WIDE), "control": ("control.html", NARROW)}
    (d / "frames.html").write_text(_frames_page(frames), encoding="utf-8")
    run = _chromium(f"--window-size={WIDE + 100},1400", "--virtual-time-budget=20000", "--dump-dom",
                    (d / "frames.html").as_uri())
    m = re.search(r'<pre id="wv-result">([^<]*)</pre>', run.stdout)
    assert m, f"Chromium printed no page (exit {run.returncode}): {run.stderr[-800:]}"
    got = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert set(got) == set(frames), f"frames that reported: {sorted(got)}"
    return got


def test_the_measurement_fails_on_a_page_that_is_too_wide(measured):
    c = measured["control"]
    assert c["n_overflowing"] >= 1 and any(x.startswith("div") for x in c["overflowing"])
    assert c["n_broken"] >= 1 and "averyveryverylongword" in c["broken_identifiers"]
    assert _small_figures(c) == ["fig-tiny: 4.0 px", "fig-no-text: no text"]


def test_nothing_is_wider_than_a_420_px_screen(measured):
    n = measured["narrow"]
    # the frame is 420 px wide; a scroll bar may take its part of it
    assert NARROW - 20 <= n["viewport"] <= NARROW
    assert n["scroll_width"] <= n["viewport"], n
    assert n["n_overflowing"] == 0, n["overflowing"]


def test_no_identifier_is_broken_inside_a_word(measured):
    for width in ("narrow", "wide"):
        m = measured[width]
        assert m["identifiers"] > 500, m   # check ids, keys, claim ids are marked as identifiers
        assert m["n_broken"] == 0, (width, m["broken_identifiers"])


def _small_figures(m: dict) -> list[str]:
    """The figures whose smallest text is under MIN_FIGURE_TEXT_PX on the screen, or that have no text."""
    return [f"{f['id']}: " + ("no text" if not f["texts"] or f["min_text_px"] is None else f"{f['min_text_px']:.1f} px")
            for f in m["figures"] if not f["texts"] or f["min_text_px"] is None or f["min_text_px"] < MIN_FIGURE_TEXT_PX]


def test_every_figure_s_text_is_at_least_9_px_at_1280_and_at_420_px(measured, committed_render):
    """Each figure measured on its own (issue 25: figure text was 6.7-7 px at 420 px): at
    1280 px and at 420 px, where a figure keeps the width its text needs and scrolls in its box."""
    html = (committed_render / "index.html").read_text(encoding="utf-8")
    n_figures = len(re.findall(r"<figure\b(?:(?!</figure>).)*?<svg\b", html, re.S))
    for width in ("wide", "narrow"):
        m = measured[width]
        assert len(m["figures"]) == n_figures >= 30, (width, len(m["figures"]), n_figures)
        assert m["texts"] > 100 and _small_figures(m) == [], (width, _small_figures(m))
        assert m["min_text_px"] >= MIN_FIGURE_TEXT_PX, (width, m["min_text_px"])


def _print(html_path: Path, pdf: Path) -> dict:
    run = _chromium("--no-pdf-header-footer", f"--print-to-pdf={pdf}", html_path.as_uri())
    assert pdf.exists() and pdf.stat().st_size > 0, f"Chromium printed nothing (exit {run.returncode}): " \
                                                    f"{run.stderr[-800:]}"
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))
    text = subprocess.run(["pdftotext", "-enc", "UTF-8", str(pdf), "-"], capture_output=True, text=True,
                          check=True).stdout
    return {"info": info, "pages": text.split("\f")[:pages], "n": pages}


@pytest.fixture(scope="module")
def printed(committed_render, tmp_path_factory):
    """The committed report printed to PDF, and a page without the report's print rules (the
    control: the checks below must fail on it)."""
    if not (shutil.which("pdftotext") and shutil.which("pdfinfo")):
        pytest.skip("poppler-utils is not installed (apt-get install poppler-utils): the PDF is not read")
    d = tmp_path_factory.mktemp("print")
    (d / "control.html").write_text("<!DOCTYPE html><html><body><h1>Not a report</h1>" + "<p>text</p>" * 400
                                    + "</body></html>", encoding="utf-8")
    return {"report": _print(committed_render / "index.html", d / "report.pdf"),
            "control": _print(d / "control.html", d / "control.pdf")}


def _a4_problems(p: dict) -> list[str]:
    size = re.search(r"^Page size:\s+([\d.]+) x ([\d.]+) pts", p["info"], re.M)
    w, h = float(size.group(1)), float(size.group(2))
    out = [] if abs(w - 595.3) < 2 and abs(h - 841.9) < 2 else [f"page size {w} x {h} pt, not A4"]
    n = p["n"]
    return out + [f"no 'page {i} of {n}' on page {i}" for i in sorted({1, 2, 3, n} & set(range(1, n + 1)))
                  if f"page {i} of {n}" not in p["pages"][i - 1]]


def _signoff_problems(p: dict) -> list[str]:
    first = "".join(p["pages"][:2])
    out = [f"{part!r} not on pages 1-2" for part in ("Sign-off", "What this document includes",
                                                      "Gate checks by family", "At a glance", "Decision", "reviewer",
                                                      "signature") if part not in first]
    if not re.search(r"(Not ready|Ready) to sign", first):
        out.append("no verdict on pages 1-2")
    if "Appendix A." in first or p["n"] < 3 or "Appendix A." not in p["pages"][2]:
        out.append("the appendices do not start on page 3")
    return out


def test_prints_on_a4_with_page_numbers(printed):
    assert _a4_problems(printed["report"]) == []   # A4: 210 mm x 297 mm, "page i of N" on every page
    assert _a4_problems(printed["control"])        # the check fails on a page without the print rules


def test_the_sign_off_fills_pages_1_and_2(printed):
    assert _signoff_problems(printed["report"]) == []
    assert _signoff_problems(printed["control"])


def test_identifiers_print_whole(printed, committed_render):
    """Claim ids print whole; check ids may break at their dots only, so each part prints whole."""
    doc = json.loads((committed_render / "results.json").read_text())
    text = "\f".join(printed["report"]["pages"])
    for c in doc["claims"]:
        assert c["id"] in text, c["id"]
    for c in doc["checks"]:
        for part in c["id"].split("."):
            assert part in text, (c["id"], part)
