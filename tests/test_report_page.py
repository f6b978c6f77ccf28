"""report.html: templates, table of contents, claims badges and links, interactive figures, re-rendering
from results.json, and the page checked in headless Chromium (tests/browser.py)."""

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

import browser
from vtfic.cli import main
from vtfic.report import page, plots, reproduction


def invoke(*args):
    r = CliRunner().invoke(main, list(args))
    assert r.exit_code == 0, r.output
    return r


def test_decimation_keeps_every_peak_and_at_most_the_display_points():
    t = np.linspace(0.0, 10.0, 100_001)
    y = np.sin(t)
    y[12_345], y[77_777] = 50.0, -40.0            # one-sample spikes
    x, d = plots.decimate(t, y, 1000)
    assert len(d) <= 1000 and np.all(np.diff(x) >= 0)
    assert d.max() == 50.0 and d.min() == -40.0
    short = np.arange(10.0)
    assert np.array_equal(plots.decimate(short, short, 1000)[1], short)


def test_labels_lose_their_mathtext_for_plotly():
    assert page.plain("$F^{df}$") == "F<sup>df</sup>"
    assert page.plain("ideal ($X^e - F^d/k^e$)") == "ideal (X<sup>e</sup> − F<sup>d</sup>/k<sup>e</sup>)"
    assert page.plain("Γ·100 N") == "Γ·100 N"


def _traces():
    t = list(np.linspace(0, 1, 50))
    return {"xlabel": "time [s]", "ylabel": "force [N]", "hline": 600.0, "vlines": {},
            "rows": [{"title": "RM", "curves": [{"label": "$F^e$", "style": "-", "x": t, "y": [600.0] * 50},
                                                 {"label": "terrain", "style": "k:", "x": t, "y": [1.0] * 50}]}]}


def test_page_has_a_toc_anchors_interactive_figures_and_png_fallbacks():
    pytest.importorskip("plotly", reason="plotly is not installed (pip install 'vtfic[report]')")
    sections = [("top", "# Title\n\nintro"),
                ("hexapod_single_slope", "## Six legs\n\ntext\n\n![force](figures/f.png)\n\n### Detail\n\n"
                                         "| a | b |\n|---|---|\n| 1 | 2 |\n"),
                ("fcac", "## FCAC\n\n![static](figures/g.png)\n\n### Detail\n")]
    claims = {"heading": "Claims", "intro": "rules", "columns": ["ours"],
              "rows": [{"id": "C1", "claim": "c", "paper": "p", "why": "w",
                        "cells": [{"ours": "o", "verdict": "does not hold", "evidence": "hexapod_single_slope"}]}]}
    html = page.render(sections, claims, {"f.png": b"\x89PNG-f", "g.png": b"\x89PNG-g"}, {"f.json": _traces()}, "t")
    ids = re.findall(r'id="([^"]+)"', html.split("</head>")[1])     # Plotly's own script left out
    assert {"hexapod_single_slope", "fcac", "detail", "detail-2", "claims"} <= set(ids)
    assert len(ids) == len(set(ids))                               # anchors are unique
    for anchor in ("claims", "hexapod_single_slope", "detail", "fcac", "detail-2"):
        assert f'<a href="#{anchor}">' in html                      # each heading is in the contents
    assert 'class="badge does-not-hold" href="#hexapod_single_slope"' in html
    assert html.count('class="plotly-graph-div"') == 1 and html.count("plotly.js v") == 1
    assert "data:image/png;base64," in html and "<table>" in html   # g.png has no traces: embedded
    assert html.count("UE5HLWY=") == 0                              # f.png is interactive, not embedded too
    assert "<p><div" not in html                                    # a figure is not put inside a paragraph


def test_without_plotly_the_page_shows_the_pngs(monkeypatch):
    monkeypatch.setattr(page, "has_plotly", lambda: False)
    html = page.render([("top", "# T\n"), ("a", "## A\n\n![f](figures/f.png)\n")], None, {"f.png": b"png"},
                       {"f.json": _traces()}, "t")
    assert "plotly-graph-div" not in html and "plotly.js" not in html
    assert "data:image/png;base64," in html and "vtfic[report]" in html


def test_the_checker_finds_each_fault_it_looks_for(tmp_path):
    """tests/browser.py can fail: a console error, an undecoded image, an undrawn figure, a claims link to
    nowhere and a request off the page are each reported, and a clean page passes."""
    browser.chromium()
    clean = tmp_path / "clean.html"
    clean.write_text('<html><body><h2 id="a">A</h2><table class="claims"><tr><td><a href="#a">C1</a></td></tr>'
                     '</table></body></html>')
    browser.assert_clean(browser.inspect(clean, wait_for_figures=False))
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><script>console.error("boom")</script><img alt="broken" '
                   'src="data:image/png;base64,AAAA"><img alt="remote" src="http://127.0.0.1:9/x.png">'
                   '<div class="plotly-graph-div" id="empty"></div>'
                   '<table class="claims"><tr><td><a href="#nowhere">C1</a></td></tr></table></body></html>')
    found = browser.inspect(bad, wait_for_figures=False)
    assert any("boom" in e for e in found["console_errors"])
    assert "broken" in found["undecoded_images"]
    assert found["undrawn_figures"] == ["empty"]
    assert found["broken_claim_links"] == ["#nowhere"]
    assert found["requests"] == ["http://127.0.0.1:9/x.png"]
    with pytest.raises(AssertionError):
        browser.assert_clean(found)


@pytest.mark.slow
def test_an_experiments_report_renders_again_from_results_json_and_is_clean_in_chromium(tmp_path):
    """The report is rendered from results.json and figures/ alone: `vtfic report --from` gives the same
    page; in the browser every figure is drawn and every claim links to its evidence."""
    pytest.importorskip("plotly", reason="plotly is not installed (pip install 'vtfic[report]')")
    out = tmp_path / "e"
    invoke("experiment", "muddy-road", "--out", str(out), "--fast", "--quiet")
    first = (out / "report.html").read_text()
    assert (out / "figures" / "hex_fig14_muddy.json").exists()
    res = json.loads((out / "results.json").read_text())
    assert [c["evidence"] for c in res["claims"]] == ["hexapod_muddy_road", "stability"]
    invoke("report", "--from", str(out / "results.json"), "--out", str(tmp_path / "again"))
    assert (tmp_path / "again" / "report.html").read_text() == first
    assert (tmp_path / "again" / "report.md").read_text() == (out / "report.md").read_text()
    found = browser.inspect(out / "report.html", screenshot="experiment-report.png")
    browser.assert_clean(found)
    assert found["figures"] == 1 and found["claim_links"] == 4     # 2 claims × (id, badge)
    before, after = browser.zoom(out / "report.html", "plot-hex_fig14_muddy")   # a user zooms in
    assert after[1] - after[0] < 0.5 * (before[1] - before[0]), (before, after)


def test_report_from_refuses_what_is_not_a_results_json(tmp_path):
    (tmp_path / "x.json").write_text("[1, 2]")
    r = CliRunner().invoke(main, ["report", "--from", str(tmp_path / "x.json")])
    assert r.exit_code == 2 and "no 'meta' key" in r.output
    r = CliRunner().invoke(main, ["report", "--from", str(tmp_path / "missing.json")])
    assert r.exit_code == 2 and "not a readable results.json" in r.output
    r = CliRunner().invoke(main, ["report", str(tmp_path), "--from", str(tmp_path / "x.json")])
    assert r.exit_code == 2 and "not both" in r.output


def test_claims_table_links_mujoco_verdicts_to_the_mujoco_sections():
    from dataclasses import replace

    from vtfic.analysis.verdict import Verdict
    row = Verdict(id="C7", claim="c", paper="p", ours="o", verdict="holds", why="w", evidence="hexapod_muddy_road")
    table = reproduction.claims_table([row, replace(row, id="C8", evidence="fcac")], [row])
    assert [c["evidence"] for c in table["rows"][0]["cells"]] == ["hexapod_muddy_road", "mujoco_muddy_road"]
    assert table["rows"][1]["cells"][1]["verdict"] is None            # C8 is not run on MuJoCo
