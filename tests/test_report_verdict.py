"""The single-run report's consistency words (issue 25) on the `short` flight and on the default
one-hour flight: no "pessimistic" / "optimistic" from a mean-NEES band that takes time-correlated
epochs as independent, the fraction of epochs in the per-epoch band and the pointer to the Monte
Carlo test instead; the GPS outages get their close-up pages."""

import re

import numpy as np
import pytest

import irsfusion as irs
from irsfusion.evaluation import nees_epoch_band
from irsfusion.report import load_run, pages_for, verdict
from irsfusion.report.tables import consistency


@pytest.fixture(scope="module", params=["short", None], ids=["short", "default"])
def written(request, tmp_path_factory):
    res = irs.compare(request.param, quiet=True)
    d = tmp_path_factory.mktemp("run")
    res.write(d)
    return res, load_run(d)


def test_single_run_verdict_names_no_label_from_independent_epochs(written):
    res, run = written
    a = res.summary["aided"]
    lo, hi = a["nees_bounds95"]
    text = verdict(run.summary, run.health)
    # the old test: on the default flight the mean NEES 7.60 is below the band of the mean
    # [8.86, 9.14] of 3,450 epochs taken as independent, which said "pessimistic"
    assert not re.search("pessimistic|optimistic", text), text
    assert not re.search("pessimistic|optimistic", consistency(run.summary, run.health))
    band = nees_epoch_band(9)
    x = run.health.nees.to_numpy()
    inside = np.mean((x >= band[0]) & (x <= band[1]))
    assert f"{100 * inside:.1f} % of the {len(x)} GPS epochs" in text and "Monte Carlo" in text
    assert inside > 0.8  # a consistent filter's epochs: 95 % expected; 0.8 leaves room for correlation
    assert "times smaller" in text and "e+0" not in text and "within 0 s" not in text
    assert "vertical channel is unaided" in text


def test_outage_close_up_pages(written):
    res, run = written
    titles = [p.title for p in pages_for(run)]
    n = len(res.summary["outages"])
    assert n >= 1
    at = titles.index("GPS outages")
    assert titles[at + 1:at + 1 + min(n, 6)] == [f"GPS outage {i + 1} (close-up)" for i in range(min(n, 6))]
