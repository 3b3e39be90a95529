"""The plot helpers (irsfusion.plot_error, irsfusion.plot_nees) on the `short` flight: the band
is drawn over the outage shading, the NEES band is the chi-square one."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.stats import chi2  # noqa: E402

import irsfusion as irs  # noqa: E402


@pytest.fixture(scope="module")
def aided():
    return irs.compare("short", seed=1, quiet=True)


def test_plot_error_band_above_the_outage_shading(aided):
    fig = irs.plot_error(aided, "aided", "position")
    axes = fig.axes
    assert len(axes) == 3
    for ax in axes:
        shade = [p for p in ax.patches]  # axvspan: the outage
        bands = [c for c in ax.collections]  # fill_between: the 3-sigma band
        assert len(shade) == len(aided.summary["outages"]) == 1 and len(bands) == 1
        assert bands[0].get_zorder() > shade[0].get_zorder()  # the band is visible over the outage
    # the band is +-3 sd_* of the table (its vertices' extent)
    y = axes[0].collections[0].get_paths()[0].vertices[:, 1]
    assert np.max(y) == pytest.approx(3 * aided.aided.sd_north_m.max(), rel=1e-12)


def test_plot_nees_band_is_the_chi_square_band(aided):
    fig = irs.plot_nees(aided)
    ax = fig.axes[0]
    band = ax.patches[0]  # axhspan: a rectangle in data units along y
    lo, hi = chi2.ppf(0.025, 9), chi2.ppf(0.975, 9)
    assert band.get_y() == pytest.approx(lo, rel=1e-12) and band.get_y() + band.get_height() == pytest.approx(hi, rel=1e-12)
    x = aided.filter_health.nees.to_numpy()
    frac = np.mean((x >= lo) & (x <= hi))
    assert f"{100 * frac:.1f} % of {len(x)} epochs" in ax.get_title()
    with pytest.raises(KeyError, match="column: 'nope'"):
        irs.plot_nees(aided, column="nope")
