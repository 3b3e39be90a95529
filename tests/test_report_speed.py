"""What the report's speed work (issue 26) must not change: the decimated lines keep every column's
extremes (a one-sample spike survives), the layout that stops once converged puts every axes
where matplotlib's own two-pass constrained layout puts it, and the page list and titles are those of
the page registry. No timing here: the figures are printed by benchmarks/report_speed.py."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.layout_engine import ConstrainedLayoutEngine

from irsfusion.report import build_report, decimate_index, load_run, pages_for
from irsfusion.report.style import A4_PORTRAIT, ConvergedLayout, style

from test_report import make_fake_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_fake_run(tmp_path_factory.mktemp("speed") / "run")


@pytest.fixture(scope="module")
def built(run_dir, tmp_path_factory):
    """One build of the report (about 7 s) with the spies of every test below that reads it: the
    figures build_report wrote (build.build_figures), the texts drawn on each page (each
    ``Text.draw`` while pdf.write_page wrote it), matplotlib's tick updates (Axis._update_ticks)
    counted, and the PDF's text page by page (pypdf, when installed). The spies only record, so
    the PDF is the report's own: test_memo_ticks... compares it byte for byte with a build made
    without them."""
    import types

    import matplotlib.axis as maxis
    from matplotlib.text import Text

    from irsfusion.report import build
    from irsfusion.report import pdf as pdfmod

    figs, drawn, ticks = [], [], {"n": 0}
    real_figs, real_page, real_draw, real_ticks = build.build_figures, pdfmod.write_page, Text.draw, maxis.Axis._update_ticks

    def page_(pdf, fig):
        drawn.append([])
        return real_page(pdf, fig)

    def draw(self, renderer):
        if drawn and self.get_visible() and self.get_text().strip():
            drawn[-1].append(self.get_text())
        return real_draw(self, renderer)

    def counted(self):
        ticks["n"] += 1
        return real_ticks(self)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(build, "build_figures", lambda r: figs.extend(real_figs(r)) or figs)
        mp.setattr(pdfmod, "write_page", page_)
        mp.setattr(Text, "draw", draw)
        mp.setattr(maxis.Axis, "_update_ticks", counted)
        pdf = build_report(run_dir, tmp_path_factory.mktemp("built") / "r.pdf")[0]
    try:
        import pypdf
    except ImportError:
        texts = None
    else:
        texts = [page.extract_text() for page in pypdf.PdfReader(pdf).pages]
    return types.SimpleNamespace(pdf=pdf, figs=figs, drawn=drawn, ticks=ticks["n"], texts=texts)


def test_decimation_keeps_every_columns_min_and_max():
    """GIVEN 360,001 samples (an hour at 100 Hz) on a page axis of 2,500 columns (max_points 5000:
    a 7.6 in axis at 300 dpi has 2,280) THEN every column's minimum and maximum sample is kept, so
    the drawn envelope equals the full series' envelope column by column, and a spike of one
    sample, up or down, in any column survives (plain striding would keep 1 sample in 144)."""
    rng = np.random.default_rng(3)
    n, max_points = 360_001, 5000
    y = rng.standard_normal(n)
    spikes = rng.choice(n, 40, replace=False)
    y[spikes[:20]] = 30.0 + rng.random(20)
    y[spikes[20:]] = -30.0 - rng.random(20)
    idx = decimate_index(n, y, max_points=max_points)
    assert idx.size <= max_points + 2 and np.all(np.diff(idx) > 0)
    assert set(spikes) <= set(idx)
    k = math.ceil(n / (max_points // 2))  # samples per column
    kept = np.zeros(n, bool)
    kept[idx] = True
    for c in range(0, n, k):
        col = y[c:c + k]
        assert kept[c + int(np.argmax(col))] and kept[c + int(np.argmin(col))], f"column at sample {c}"
        sub = y[c:c + k][kept[c:c + k]]
        assert sub.max() == col.max() and sub.min() == col.min()
    strided = np.arange(0, n, k)
    assert not set(spikes) <= set(strided)  # the test's spikes would be lost by striding


def _positions(fig):
    w, h = A4_PORTRAIT
    return np.array([ax.get_position().bounds for ax in fig.axes]) * np.array([w, h, w, h])


def test_converged_layout_equals_matplotlibs_two_passes(run_dir):
    """GIVEN every page laid out by ConvergedLayout WHEN the same page is laid out by matplotlib's
    ConstrainedLayoutEngine (two passes) with the same pads THEN every axes is at the same place (to
    1e-6 in, the rounding of pdf.write_page); and some pages did stop after one pass (the saving)."""
    run = load_run(run_dir)
    passes = []
    with style():
        for p in pages_for(run):
            mine = p.build(run)
            if mine.get_layout_engine() is None:  # the cover: placed by hand
                continue
            assert isinstance(mine.get_layout_engine(), ConvergedLayout), p.title
            ref = p.build(run)
            ref.set_layout_engine(ConstrainedLayoutEngine(h_pad=0.06, w_pad=0.06, rect=(0.0, 0.022, 1.0, 0.978)))
            mine.get_layout_engine().execute(mine)
            ref.get_layout_engine().execute(ref)
            np.testing.assert_allclose(_positions(mine), _positions(ref), atol=1e-6, err_msg=p.title)
            passes.append(mine.get_layout_engine().passes)
    assert len(passes) >= 10 and set(passes) <= {1, 2} and 1 in passes, passes


def test_pdf_pages_are_the_registry_pages(run_dir, built, tmp_path):
    """GIVEN a run WHEN its report is built THEN the PDF has one page per entry of pages_for (its
    page tree's /Count, read without a PDF library), and each figure carries its page's title.
    The figures checked are those build_report writes (build.build_figures spied on: one build of
    the pages, not a second one beside the report's)."""
    run = load_run(run_dir)
    pages = pages_for(run)
    pdf, figs = built.pdf, built.figs
    assert len(figs) == len(pages) >= 12
    for p, f in zip(pages, figs):  # a close-up's title adds its window: "GPS outage 1 (close-up): 60 s from 200 s"
        assert f.irs_title == p.title or f.irs_title.startswith(p.title + ": "), (p.title, f.irs_title)
    counts = [int(a or b) for a, b in re.findall(rb"/Type /Pages[^>]*?/Count (\d+)|/Count (\d+)[^>]*?/Type /Pages",
                                                 pdf.read_bytes())]
    assert max(counts) == len(pages) == len(figs)
    with PdfPages(tmp_path / "n.pdf") as out:  # the registry's count is what PdfPages writes, too
        for f in figs[:2]:
            out.savefig(f)
        assert out.get_pagecount() == 2


def test_memo_ticks_writes_the_same_pdf_with_fewer_tick_updates(run_dir, built, tmp_path, monkeypatch):
    """GIVEN the report written with each axis's ticks made once per layout state (pdf.memo_ticks)
    WHEN it is written again with matplotlib's own tick updates on every request THEN the two PDFs
    are byte-identical (same pages, text, numbers and drawing), and the memo did skip most of the
    updates (counted on matplotlib's Axis._update_ticks): the saving is real, not a no-op."""
    import contextlib

    import matplotlib.axis as maxis

    from irsfusion.report import pdf as pdfmod

    calls = {"n": 0}
    real = maxis.Axis._update_ticks

    def counted(self):
        calls["n"] += 1
        return real(self)

    monkeypatch.setattr(maxis.Axis, "_update_ticks", counted)
    monkeypatch.setattr(pdfmod, "memo_ticks", lambda fig: contextlib.nullcontext())
    build_report(run_dir, tmp_path / "plain.pdf")
    assert built.pdf.read_bytes() == (tmp_path / "plain.pdf").read_bytes()
    assert 0 < built.ticks < 0.5 * calls["n"], (built.ticks, calls["n"])


def test_every_drawn_text_is_in_the_pdf_page(run_dir, built):
    """GIVEN the report of a run THEN the PDF keeps the page count of the page registry, and on
    each page (text extracted by pypdf) its title and every text matplotlib drew on it (each
    ``Text.draw`` recorded while the page was written: titles, axis labels, legend entries, table
    cells, tick labels, the footer; each line of a multi-line text, spaces normalised). So a speed
    change that dropped or rasterized a text, or moved it to another page, fails here."""
    pytest.importorskip("pypdf")
    figs, pages, drawn = built.figs, built.texts, built.drawn
    assert len(pages) == len(figs) == len(drawn) == len(pages_for(load_run(run_dir))) >= 12

    def norm(s):
        return re.sub(r"\s+", "", s.replace("\u2212", "-"))

    checked = 0
    for i, (fig, page_text, texts) in enumerate(zip(figs, pages, drawn), 1):
        text = norm(page_text)
        assert norm(fig.irs_title) in text, (i, fig.irs_title)
        for t in texts:
            for line in t.split("\n"):
                if line.strip():
                    assert norm(line) in text, f"page {i} ({fig.irs_title}): {line!r} not in its PDF text"
                    checked += 1
    assert checked > 500, checked


def test_report_does_not_import_the_measurement_models(run_dir, tmp_path):
    """GIVEN a fresh interpreter WHEN it builds a report THEN the measurement models (and filterpy,
    which imports scipy.stats: about 1 s of CPU) are not imported: without an open registry scope
    the report titles its sensors from the catalog (health_pages.run_sensors); nor are numba (the
    earth model's kernels, the error models behind irsfusion.evaluation, the log readers),
    scipy.special (the chi-square bands: chisquare._GAMMAINCINV) or irsfusion.logs."""
    import subprocess
    import sys

    code = ("import sys; from irsfusion.report import build_report; build_report(sys.argv[1], sys.argv[2]); "
            "print(sorted(m for m in ('filterpy', 'scipy.stats', 'irsfusion.measurements', 'numba', 'scipy.special', "
            "'irsfusion.logs', 'irsfusion.evaluation', 'irsfusion.earth') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(run_dir), str(tmp_path / "r.pdf")], check=True,
                         capture_output=True, text=True).stdout
    assert out.strip().splitlines()[-1] == "[]", out


def test_run_sensors_reads_an_open_scope():
    """GIVEN a user sensor's registry scope WHEN the report titles its sensors THEN the scope's
    sensor is among them (the registry is imported then, so it is asked), and outside it is not."""
    from irsfusion.measurements import registry
    from irsfusion.report.health_pages import run_sensors

    from _toy_bias_sensor import SENSOR as TOY

    class _Run:
        summary: dict = {}

    names = {m.name for m in TOY.infos}
    assert names and not names & set(run_sensors(_Run()))
    with registry.extended([TOY]):
        assert names <= set(run_sensors(_Run()))


def _embedded_font_tables(pdf_path) -> list[set]:
    """The table tags of every TrueType font embedded in a PDF (its /FontFile2 streams, read with
    pypdf and parsed with fontTools)."""
    import io

    import pypdf
    from fontTools.ttLib import TTFont

    out = []
    reader = pypdf.PdfReader(pdf_path)
    seen = set()
    for page in reader.pages:
        fonts = page["/Resources"].get_object().get("/Font", {})
        for ref in fonts.values():
            font = ref.get_object()
            for desc in font.get("/DescendantFonts", []):
                ff = desc.get_object()["/FontDescriptor"].get_object().get("/FontFile2")
                if ff is None or ff.idnum in seen:
                    continue
                seen.add(ff.idnum)
                out.append(set(TTFont(io.BytesIO(ff.get_object().get_data())).keys()))
    return out


def test_lean_font_subsets_keep_every_pages_text(run_dir, built, tmp_path, monkeypatch):
    """GIVEN the report written with its fonts subset without the OpenType layout tables
    (pdf.lean_font_subsets) WHEN it is written again with matplotlib's own subsetting THEN both
    PDFs have the page registry's page count and, page by page, the same text as pypdf extracts
    it; the lean fonts hold no layout table while matplotlib's own do (so the saving is real), and
    both keep the glyph outlines, metrics and character map (glyf, hmtx, cmap)."""
    pypdf = pytest.importorskip("pypdf")
    import contextlib

    from irsfusion.report import pdf as pdfmod

    lean = built.pdf  # the report as written (lean subsets)
    monkeypatch.setattr(pdfmod, "lean_font_subsets", lambda: contextlib.nullcontext())
    plain = build_report(run_dir, tmp_path / "plain.pdf")[0]
    a, b = built.texts, [p.extract_text() for p in pypdf.PdfReader(plain).pages]
    assert len(a) == len(b) == len(pages_for(load_run(run_dir))) >= 12
    for i, (p, q) in enumerate(zip(a, b), 1):
        assert p == q, f"page {i}"
    lean_tables, plain_tables = _embedded_font_tables(lean), _embedded_font_tables(plain)
    assert len(lean_tables) == len(plain_tables) >= 2
    for t in lean_tables + plain_tables:
        assert {"glyf", "hmtx", "cmap"} <= t, t
    assert not any(t & set(pdfmod.LAYOUT_TABLES) for t in lean_tables), lean_tables
    assert any(t & {"GSUB", "GPOS"} for t in plain_tables), plain_tables


def test_the_bands_table_is_scipys_gammaincinv():
    """GIVEN the table of gammaincinv values the report's chi-square bands read (chisquare._GAMMAINCINV,
    so that a report needs no scipy.special) THEN every entry equals scipy.special.gammaincinv at
    its (a, q) to the last bit, P(a, x) = q at each (scipy.special.gammainc, to 1e-13), and the
    bands through the table equal scipy's own call for the per-epoch NEES band (9 states) and the
    NIS bands of 1-3 dimensions; an (a, q) outside the table is scipy's call (the 9-state mean of
    420 epochs)."""
    from scipy.special import gammainc, gammaincinv

    from irsfusion import chisquare, evaluation

    table = chisquare._GAMMAINCINV
    assert len(table) == 36 and {a for a, _ in table} == {k / 2 for k in range(1, 13)}
    for (a, q), v in table.items():
        assert v == float(gammaincinv(a, q)), (a, q)
        assert abs(gammainc(a, v) - q) < 1e-13, (a, q)
    assert chisquare.nees_epoch_band(9) == (2.0 * gammaincinv(4.5, 0.025000000000000022),
                                            2.0 * gammaincinv(4.5, 0.975))
    for k in (1, 2, 3):
        assert chisquare.chi2_mean_band(k, 1) == (2.0 * gammaincinv(k / 2, 0.025), 2.0 * gammaincinv(k / 2, 0.975))
    assert chisquare.nees_bounds(9, 420) == [2.0 * gammaincinv(9 * 420 / 2, 0.025) / 420,
                                             2.0 * gammaincinv(9 * 420 / 2, 0.975) / 420]
    assert evaluation.chi2_mean_band is chisquare.chi2_mean_band  # re-exported, one definition


def test_wgs84_is_the_earth_models_constants_and_radii():
    """GIVEN the numba-free WGS-84 module a report's map reads THEN irsfusion.earth's constants and
    radii are its own objects (one definition), and the radii agree with the closed forms of
    Groves Eq. 2.105-2.106 at 0, 45 and 90 deg: M = a (1 - e^2) / W^3, N = a / W, W^2 = 1 - e^2 sin^2 lat;
    at the equator N = a and M = a (1 - e^2), at the pole M = N = a^2 / b."""
    from irsfusion import earth, wgs84

    assert earth.radii is wgs84.radii
    for name in ("A", "B", "E2", "FLAT", "GAMMA_E", "GM", "K_SOMIGLIANA", "M_RATIO", "OMEGA_IE"):
        assert getattr(earth, name) == getattr(wgs84, name), name
    m, n = wgs84.radii(0.0)
    assert n == wgs84.A and m == pytest.approx(wgs84.A * (1 - wgs84.E2), rel=1e-15)
    m, n = wgs84.radii(np.pi / 2)
    assert m == pytest.approx(wgs84.A ** 2 / wgs84.B, rel=1e-12) and n == pytest.approx(wgs84.A ** 2 / wgs84.B, rel=1e-12)
    w = math.sqrt(1 - wgs84.E2 * 0.5)
    assert wgs84.radii(np.pi / 4) == pytest.approx((wgs84.A * (1 - wgs84.E2) / w ** 3, wgs84.A / w), rel=1e-14)
