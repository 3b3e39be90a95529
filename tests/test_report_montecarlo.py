"""The Monte Carlo PDF report (issue 6): ``build_report`` on an ``irsfusion montecarlo`` directory.

GIVEN a real campaign of 4 runs of the 8-minute scenario (run in this process with
:func:`irsfusion.montecarlo.run_task` and written with :func:`write_campaign`), WHEN the report is
built, THEN every page is there with its title, every number of the summary table (PDF and
``<stem>_montecarlo.csv``) equals summary.json, a rebuild is byte-identical and a missing file is
named."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from irsfusion.covariance import covariance_analysis
from irsfusion.pipeline import filter_config
from irsfusion.montecarlo import campaign_from_runs, run_task, write_campaign
from irsfusion.report import (MC_FILES, MC_PAGES, ReportError, build_montecarlo_figures, build_report,
                              is_montecarlo_dir, load_montecarlo, montecarlo_pages_for, montecarlo_rows,
                              montecarlo_verdict)
from irsfusion.report.montecarlo_data import CSV_COLUMNS
from irsfusion.report.tables import fmt
from irsfusion.scenario import load_scenario

pypdf = pytest.importorskip("pypdf")

SHORT = load_scenario("short")
N = 4
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[+-]\d+)?")


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def mc_dir(tmp_path_factory):
    """A real 4-run campaign of the short scenario, written as `irsfusion montecarlo` does."""
    d = tmp_path_factory.mktemp("mc")
    model = filter_config(SHORT).error_model
    runs = [run_task(SHORT, SHORT.seed + i, model) for i in range(N)]
    c = campaign_from_runs(SHORT, SHORT.seed, model, 1.0, runs, covariance_analysis(SHORT, model, 1.0),
                           {"executor": "test", "workers": 1, "elapsed_s": 1.0})
    write_campaign(d, c)
    return d


@pytest.fixture(scope="module")
def summary(mc_dir):
    return json.loads((mc_dir / "summary.json").read_text())


@pytest.fixture(scope="module")
def built(mc_dir, tmp_path_factory):
    return build_report(mc_dir, tmp_path_factory.mktemp("out") / "mc.pdf")


@pytest.fixture(scope="module")
def texts(built):
    return [re.sub(r"\s+", " ", p.extract_text()) for p in pypdf.PdfReader(built[0]).pages]


def _json_value(summary, key):
    cur = summary
    for part in key.split("."):
        m = re.fullmatch(r"(\w+)\[(\d+)\]", part)
        cur = cur[m.group(1)][int(m.group(2))] if m else cur[part]
    return cur


def _copy(mc_dir, tmp_path):
    d = tmp_path / "mc"
    shutil.copytree(mc_dir, d)
    return d


# ------------------------------------------------------------------------------ tests
def test_dispatch_and_paths(mc_dir, built):
    assert is_montecarlo_dir(mc_dir) and not is_montecarlo_dir(mc_dir / "nowhere")
    pdf, csv = built
    assert pdf.name == "mc.pdf" and csv.name == "mc_montecarlo.csv"
    assert all(p.is_file() and p.stat().st_size > 0 for p in built)


def test_pages_in_order(texts, mc_dir):
    """Every page title appears, in order, with its footer; one outage: no extra outage page."""
    titles = [p.title for p in montecarlo_pages_for(load_montecarlo(mc_dir))]
    assert titles == [p.title for p in MC_PAGES]
    assert len(texts) == len(titles)
    for i, (text, title) in enumerate(zip(texts, titles)):
        assert title in text, f"page {i + 1}: {title!r} not in {text[:200]!r}"
        assert f"page {i + 1} / {len(titles)}" in text
        assert f"{N} runs, seeds {SHORT.seed}–{SHORT.seed + N - 1}" in text


def test_cover(texts, summary):
    cover = texts[0]
    for s in ("Scenario: short", f"irsfusion {summary['version']}", "psi-angle error model", "Verdict",
              f"Over {N} runs the filter is", fmt(summary["anees"]["nees"]["mean"]),
              fmt(summary["runs_distribution"]["aided_hor_final_m"]["median"])):
        assert s in cover, s
    assert re.sub(r"\s+", " ", summary["replay"]) in cover
    assert "created" not in cover  # no date in the summary: none on the cover, none from the clock


def test_csv_equals_summary_json(built, summary):
    df = pd.read_csv(built[1], keep_default_na=False)
    assert tuple(df.columns) == CSV_COLUMNS
    rows = montecarlo_rows(summary)
    assert len(df) == len(rows)
    assert set(df.section) == {"rms_over_sd", "covariance", "anees", "nis", "runs", "outages"}
    for r in df.itertuples():
        expect = _json_value(summary, r.key)
        if expect is None:
            assert r.value == "", r.key
        else:
            assert float(r.value) == float(expect), (r.key, r.value, expect)
    keys = set(df.key)
    for c in summary["components"]:  # per component: time-averaged ratio and fraction of epochs in band
        assert {f"rms_over_sd.per_component.{c}.mean", f"rms_over_sd.per_component.{c}.frac_epochs_in_band"} <= keys
    for p in ("nees", "nees_pos", "nees_vel", "nees_att"):
        assert {f"anees.{p}.mean", f"anees.{p}.bounds95[0]", f"anees.{p}.bounds95[1]"} <= keys
    for k in ("aided_hor_final_m", "aided_ver_final_m", "free_hor_final_m", "free_drift_nmi_per_h"):
        assert {f"runs_distribution.{k}.median", f"runs_distribution.{k}.p95"} <= keys
    for st in ("mean", "rms", "max"):
        assert f"outages[0].hor_drift_m.{st}" in keys and f"outages[0].ver_drift_m.{st}" in keys
    assert "outages[0].filter_sd_hor_drift_m" in keys and "outages[0].filter_sd_ver_drift_m" in keys


def test_pdf_summary_page_holds_every_table_number(texts, summary):
    numbers = set(NUMBER.findall(texts[1]))
    for r in montecarlo_rows(summary):
        if r["value"] is None:
            continue
        s = fmt(r["value"])
        assert s in numbers, f"{r['key']}: {s} not on the summary page"
        v = float(r["value"])
        assert float(s) == pytest.approx(v, rel=6e-4, abs=0.5 if abs(v) >= 1e4 else 0)


def test_figures_are_labelled_and_inside_the_page(mc_dir):
    """Every drawn axes has x and y labels and a title; every page has a legend; after drawing,
    no text or legend leaves the page and no legend covers a title."""
    figs = build_montecarlo_figures(load_montecarlo(mc_dir))

    def inside(bb, outer, tol=1.0):
        return bb.x0 >= outer.x0 - tol and bb.y0 >= outer.y0 - tol and bb.x1 <= outer.x1 + tol and bb.y1 <= outer.y1 + tol

    def overlap(a, b, tol=0.5):
        return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol

    for fig in figs:
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw_without_rendering()
        texts = list(fig.texts)
        titles = []
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        for ax in fig.axes:
            own = [c for c in ax.get_children() if isinstance(c, Text) and c.get_text()]
            texts += own + [ax.xaxis.label, ax.yaxis.label]
            titles += [t for t in own if t.get_transform() is not ax.transAxes]
        for leg in legends:
            lb = leg.get_window_extent(renderer)
            assert inside(lb, fig.bbox), f"legend off the page: {fig.irs_title}"
            for t in titles:
                assert not overlap(lb, t.get_window_extent(renderer)), f"legend over {t.get_text()!r}: {fig.irs_title}"
        for t in texts:
            if t.get_visible() and t.get_text().strip():
                assert inside(t.get_window_extent(renderer), fig.bbox), f"{t.get_text()[:40]!r} cut off: {fig.irs_title}"
        plotted = [ax for ax in fig.axes if ax.axison]
        if plotted:
            assert legends, f"no legend on {fig.irs_title}"
        for ax in plotted:
            where = f"{fig.irs_title} / {ax.get_title(loc='left')!r}"
            assert ax.get_xlabel().strip() and ax.get_ylabel().strip(), f"unlabelled axes: {where}"
            assert (ax.get_title(loc="left") or ax.get_title()).strip(), f"no title: {where}"
        # panel titles do not collide with each other either
        boxes = [t.get_window_extent(renderer) for t in titles]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not overlap(boxes[i], boxes[j]), f"titles overlap on {fig.irs_title}"


def test_two_builds_byte_identical(mc_dir, built, tmp_path):
    """A second build, in another interpreter with another hash seed, writes the same bytes."""
    code = "import sys; from irsfusion.report import build_report; build_report(sys.argv[1], sys.argv[2])"
    env = {**os.environ, "PYTHONHASHSEED": "4321", "MPLBACKEND": "pdf"}
    subprocess.run([sys.executable, "-c", code, str(mc_dir), str(tmp_path / "mc.pdf")], check=True, env=env)
    for a in built:
        assert (tmp_path / a.name).read_bytes() == a.read_bytes(), a.name


@pytest.mark.parametrize("name", list(MC_FILES))
def test_missing_file_is_named(mc_dir, tmp_path, name):
    d = _copy(mc_dir, tmp_path)
    (d / name).unlink()
    with pytest.raises(FileNotFoundError, match=re.escape(name)):
        build_report(d, tmp_path / "r.pdf")
    assert not (tmp_path / "r.pdf").exists() and not (tmp_path / "r_montecarlo.csv").exists()


def test_missing_column_and_key_are_named(mc_dir, tmp_path):
    d = _copy(mc_dir, tmp_path)
    pd.read_csv(d / "mc_epochs.csv").drop(columns=["ratio_att_down_deg"]).to_csv(d / "mc_epochs.csv", index=False)
    with pytest.raises(ReportError, match=r"mc_epochs\.csv.*ratio_att_down_deg"):
        build_report(d, tmp_path / "r.pdf")
    shutil.copy(mc_dir / "mc_epochs.csv", d / "mc_epochs.csv")
    s = json.loads((d / "summary.json").read_text())
    del s["anees"]["nees_vel"]["bounds95"]
    (d / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ReportError, match=r"summary\.json.*anees\.nees_vel\.bounds95"):
        build_report(d, tmp_path / "r.pdf")
    assert not (tmp_path / "r.pdf").exists()


def test_verdict_words(summary):
    text = montecarlo_verdict(summary)
    assert text.startswith(f"Over {N} runs the filter is ") and "RMS error / σ" in text and "NIS" in text
    assert "covariance analysis" in text and "GPS outage at 330 s" in text
    s = json.loads(json.dumps(summary))
    lo, hi = s["anees"]["nees"]["bounds95"]
    s["anees"]["nees"]["mean"] = 2 * hi
    s["rms_over_sd"]["per_component"]["att_down_deg"]["mean"] = 1.5 * s["rms_over_sd"]["band95"][1]
    text = montecarlo_verdict(s)
    assert "the filter is optimistic" in text and "Outside the band: attitude D (yaw) σ optimistic by" in text
    s["anees"]["nees"]["mean"] = 0.5 * lo
    assert "the filter is pessimistic" in montecarlo_verdict(s)


def test_no_covariance_no_outage_and_many_outages(mc_dir, tmp_path):
    """Without the covariance analysis and without outages every page still builds; with seven
    outages the drift histograms go on further pages (two on the distributions page, then five)."""
    d = _copy(mc_dir, tmp_path)
    s = json.loads((d / "summary.json").read_text())
    del s["covariance"]
    one = s["outages"][0]
    s["outages"] = []
    (d / "summary.json").write_text(json.dumps(s))
    (d / "covariance.csv").unlink()
    out = pd.read_csv(d / "mc_outages.csv")
    out.iloc[:0].to_csv(d / "mc_outages.csv", index=False)
    mc = load_montecarlo(d)
    assert mc.covariance is None and mc.outage_rows.empty
    figs = build_montecarlo_figures(mc)
    assert [f.irs_title for f in figs] == [p.title for p in MC_PAGES]
    rows = montecarlo_rows(mc.summary)
    assert {r["section"] for r in rows} == {"rms_over_sd", "anees", "nis", "runs"}
    # seven outages
    s["outages"] = [dict(one, start_s=one["start_s"] + 10 * k) for k in range(7)]
    (d / "summary.json").write_text(json.dumps(s))
    pd.concat([out.assign(outage=k) for k in range(7)]).to_csv(d / "mc_outages.csv", index=False)
    mc = load_montecarlo(d)
    pages = montecarlo_pages_for(mc)
    assert [p.title for p in pages[len(MC_PAGES):]] == ["GPS outage drift over the runs (outages 3–7)"]
    fig = pages[-1].build(mc)
    assert sum(ax.axison for ax in fig.axes) == 10
    assert len(montecarlo_rows(mc.summary)) == len(rows) + 7 * 14
