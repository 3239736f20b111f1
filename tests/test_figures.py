"""Figure tests: image regression against committed baselines, and the content of figures.

Two kinds of tests live here.

* **Image comparisons** (pytest-mpl): Fig. 1, Fig. 2 and the two sample-size figures are
  drawn from the committed reference runs table ``tests/data/reference_runs.csv`` and
  compared with the PNGs in ``tests/baseline/``. pytest-mpl only compares when pytest runs
  with ``--mpl``; without it these tests merely draw the figures. A further test checks
  that the comparison has teeth: the Fig. 1 curve shifted up by 5 % must fail it.
* **Content tests** (always run): the drawn artists carry exactly the numbers of the
  tables, errors name the offending column or value, saving is byte-deterministic.

Running::

    pytest --mpl tests/test_figures.py      # compare with the baselines
    pytest tests/test_figures.py            # draw only, no comparison

Regenerating the baselines (after an intended change of a figure or of the reference
data; inspect the new PNGs before committing them)::

    python tests/make_reference_data.py --runs RUNS.parquet
    pytest tests/test_figures.py --mpl-generate-path=tests/baseline

Tolerance. pytest-mpl fails a test when the RMS of the pixel difference (0..255 grey
levels, over all pixels and channels) exceeds ``TOLERANCE = 2``. Measured on Fig. 1
(750 x 510 px, matplotlib 3.10.9): multiplying the curve (mean, min, max) by 1.002 gives
RMS 13.7 (the autoscaled y axis moves, and with it every tick, grid line and label), by
1.05 RMS 22.2; moving the V* line by 5 % gives RMS 31.4. Any real change of the data or
the layout we probed is >= 6 times the tolerance. Re-rendering all four baselines with
matplotlib 3.8.4 and 3.9.4 (same bundled FreeType 2.6.1) gives RMS 0.0, so the
tolerance is not spent on version noise; 2 (pytest-mpl's default) still absorbs
antialiasing-level differences (a few edge pixels off by some grey levels). What no
sensible tolerance can absorb is a different text rasteriser: changing only the hinting
mode gives RMS 11-36 on the four figures. Comparisons are therefore skipped unless
matplotlib is in ``MPL_RANGE`` *and* uses FreeType ``FREETYPE_VERSION`` (the version
bundled with the PyPI wheels of matplotlib < 3.11; distribution builds against a system
FreeType are skipped with that reason).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import matplotlib.ft2font
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.testing.compare import compare_images
from matplotlib.testing.decorators import remove_ticks_and_titles

from saem_repro.analysis.aggregate import learning_curves
from saem_repro.analysis.plotting import (
    DPI,
    STYLE_PATH,
    XLABEL,
    YLABEL,
    plot_fig1_chain,
    plot_fig2_hallway,
    plot_policy_heatmap,
    plot_sample_size,
    save_figure,
)
from saem_repro.evaluation.exact import policy_value

HERE = Path(__file__).resolve().parent
BASELINE_DIR = HERE / "baseline"
REFERENCE_CSV = HERE / "data" / "reference_runs.csv"

#: RMS tolerance of every image comparison; see the module docstring for the measurements.
TOLERANCE = 2.0
#: matplotlib versions whose rendering the baselines are valid for (3.8.4, 3.9.4 and
#: 3.10.9 were checked to render the baselines identically).
MPL_RANGE = ((3, 8), (3, 11))
#: Text rasterisation depends on FreeType; the baselines were made with this one.
FREETYPE_VERSION = "2.6.1"

#: The value of good model-based Hallway policies (paper, footnote 3: "around 1").
HALLWAY_REFERENCE = 1.0


def _image_environment_problem(mpl_version: str | None = None, freetype: str | None = None) -> str | None:
    """Why the baselines do not apply to this matplotlib, or None when they do."""
    mpl_version = matplotlib.__version__ if mpl_version is None else mpl_version
    ft = matplotlib.ft2font.__freetype_version__ if freetype is None else freetype
    version = tuple(int(x) for x in mpl_version.split(".")[:2])
    lo, hi = MPL_RANGE
    if not lo <= version < hi:
        return f"baselines are for matplotlib >={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}; installed {mpl_version}"
    if ft != FREETYPE_VERSION:
        return f"baselines were rendered with FreeType {FREETYPE_VERSION}; matplotlib uses {ft}"
    return None


_IMAGE_PROBLEM = _image_environment_problem()
image_environment = pytest.mark.skipif(_IMAGE_PROBLEM is not None, reason=_IMAGE_PROBLEM or "")

MPL_COMPARE = dict(
    baseline_dir="baseline",
    tolerance=TOLERANCE,
    style=STYLE_PATH,
    savefig_kwargs={"dpi": DPI},
    deterministic=True,
)


def _load_generator():
    """tests/make_reference_data.py, loaded by path (tests/ is not a package)."""
    spec = importlib.util.spec_from_file_location("make_reference_data", HERE / "make_reference_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _load_generator()


class Reference:
    """The reference runs, their curves and the parameters the figure tests draw with."""

    def __init__(self) -> None:
        self.runs = pd.read_csv(REFERENCE_CSV)
        self.curves = learning_curves(self.runs)
        self.v_star, self.optimal_actions = gen.chain_optimal_value()
        chain_ms = sorted(int(m) for m in self.curves.loc[self.curves["env"] == "chain", "m"].unique())
        hallway_ms = sorted(int(m) for m in self.curves.loc[self.curves["env"] == "hallway", "m"].unique())
        # The paper's sample sizes when present; otherwise the quick config's largest/smallest.
        self.m_fig1 = 50 if 50 in chain_ms else chain_ms[-1]
        self.m_thick = 1000 if 1000 in hallway_ms else hallway_ms[-1]
        self.m_runs = 100 if 100 in hallway_ms else hallway_ms[0]

    def fig1(self, curves=None):
        return plot_fig1_chain(self.curves if curves is None else curves, self.v_star, m=self.m_fig1)

    def fig2(self):
        return plot_fig2_hallway(
            self.curves,
            self.runs,
            m_thick=self.m_thick,
            m_runs=self.m_runs,
            reference=HALLWAY_REFERENCE,
            reference_label="model-based solvers (about 1)",
        )


@pytest.fixture(scope="module")
def ref() -> Reference:
    return Reference()


def _close(fig) -> None:
    plt.close(fig)  # harmless for figures outside pyplot; keeps the suite's memory flat


# -- image regression ---------------------------------------------------------------------------


@image_environment
@pytest.mark.mpl_image_compare(filename="fig1_chain.png", **MPL_COMPARE)
def test_fig1_chain_image(ref):
    return ref.fig1()


@image_environment
@pytest.mark.mpl_image_compare(filename="fig2_hallway.png", **MPL_COMPARE)
def test_fig2_hallway_image(ref):
    return ref.fig2()


@image_environment
@pytest.mark.mpl_image_compare(filename="sample_size_chain.png", **MPL_COMPARE)
def test_sample_size_chain_image(ref):
    return plot_sample_size(ref.curves, "chain", reference=ref.v_star, reference_label="$V^*(1)$")


@image_environment
@pytest.mark.mpl_image_compare(filename="sample_size_hallway.png", **MPL_COMPARE)
def test_sample_size_hallway_image(ref):
    return plot_sample_size(
        ref.curves, "hallway", reference=HALLWAY_REFERENCE, reference_label="model-based solvers"
    )


@image_environment
def test_comparison_detects_a_shifted_fig1_curve(ref, tmp_path):
    """The production save path reproduces the baseline; +5 % on the curve does not."""
    baseline = BASELINE_DIR / "fig1_chain.png"
    assert baseline.exists(), f"missing baseline {baseline}: regenerate (see module docstring)"

    fig = ref.fig1()
    _, png = save_figure(fig, tmp_path / "unaltered")
    _close(fig)
    assert compare_images(str(baseline), str(png), tol=TOLERANCE) is None

    shifted = ref.curves.copy()
    sel = (shifted["env"] == "chain") & (shifted["m"] == ref.m_fig1)
    shifted.loc[sel, ["mean", "min", "max"]] *= 1.05
    fig = ref.fig1(shifted)
    _, png_shifted = save_figure(fig, tmp_path / "shifted")
    _close(fig)
    result = compare_images(str(baseline), str(png_shifted), tol=TOLERANCE, in_decorator=True)
    assert result is not None, "a 5 % shift of the Fig. 1 curve passed the image comparison"
    assert result["rms"] > TOLERANCE


# -- text-free image regression (any matplotlib, any FreeType) ---------------------------------
#
# Everything text is removed before the comparison (pytest-mpl's ``remove_text`` clears tick
# labels and titles; legends, axis labels and annotations are removed here), so what is
# compared -- curves, bands, markers, reference lines, tick marks, with a
# fixed axes placement -- does not pass through the text rasteriser. These baselines
# (tests/baseline/notext/) apply to every matplotlib >= 3.8; regenerate them with
#     pytest tests/test_figures.py -k without_text --mpl-generate-path=tests/baseline/notext

MPL_COMPARE_NO_TEXT = dict(MPL_COMPARE, baseline_dir="baseline/notext", remove_text=True)


def _without_text(fig):
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
        for text in list(ax.texts):
            text.remove()
        ax.set_xlabel("")
        ax.set_ylabel("")
    for artist in [*fig.legends, *fig.texts]:  # figure legends, suptitle, supxlabel
        artist.remove()
    # Fixed axes placement: constrained layout sizes the margins from text extents, which
    # differ between matplotlib versions even for the empty strings left behind.
    fig.set_layout_engine("none")
    fig.subplots_adjust(left=0.04, right=0.98, bottom=0.04, top=0.97, wspace=0.08, hspace=0.12)
    for ax in fig.axes:
        ax.set_position(ax.get_subplotspec().get_position(fig))
    return fig


@pytest.mark.mpl_image_compare(filename="fig1_chain.png", **MPL_COMPARE_NO_TEXT)
def test_fig1_chain_image_without_text(ref):
    return _without_text(ref.fig1())


@pytest.mark.mpl_image_compare(filename="fig2_hallway.png", **MPL_COMPARE_NO_TEXT)
def test_fig2_hallway_image_without_text(ref):
    return _without_text(ref.fig2())


@pytest.mark.mpl_image_compare(filename="sample_size_chain.png", **MPL_COMPARE_NO_TEXT)
def test_sample_size_chain_image_without_text(ref):
    fig = plot_sample_size(ref.curves, "chain", reference=ref.v_star, reference_label="$V^*(1)$")
    return _without_text(fig)


@pytest.mark.mpl_image_compare(filename="sample_size_hallway.png", **MPL_COMPARE_NO_TEXT)
def test_sample_size_hallway_image_without_text(ref):
    fig = plot_sample_size(ref.curves, "hallway", reference=HALLWAY_REFERENCE, reference_label="model-based")
    return _without_text(fig)


def test_text_free_comparison_detects_a_shifted_fig1_curve(ref, tmp_path):
    """The text-free comparison has teeth too: +5 % on the Fig. 1 curve fails it."""
    baseline = BASELINE_DIR / "notext" / "fig1_chain.png"
    assert baseline.exists(), f"missing baseline {baseline}: regenerate (see above)"
    shifted = ref.curves.copy()
    sel = (shifted["env"] == "chain") & (shifted["m"] == ref.m_fig1)
    shifted.loc[sel, ["mean", "min", "max"]] *= 1.05
    images = []
    for curves in (ref.curves, shifted):
        with plt.style.context(STYLE_PATH):
            fig = _without_text(ref.fig1(curves))
            remove_ticks_and_titles(fig)
            path = tmp_path / f"{len(images)}.png"
            fig.savefig(path, dpi=DPI, metadata={"Software": None})
        _close(fig)
        images.append(path)
    assert compare_images(str(baseline), str(images[0]), tol=TOLERANCE) is None
    result = compare_images(str(baseline), str(images[1]), tol=TOLERANCE, in_decorator=True)
    assert result is not None and result["rms"] > TOLERANCE


@pytest.mark.parametrize(
    "version, freetype, reason",
    [
        ("3.10.9", "2.6.1", None),
        ("3.8.0", "2.6.1", None),
        ("3.7.3", "2.6.1", "installed 3.7.3"),
        ("3.11.0", "2.6.1", "installed 3.11.0"),
        ("3.10.1", "2.13.2", "matplotlib uses 2.13.2"),
    ],
)
def test_image_tests_skip_outside_the_baseline_environment(version, freetype, reason):
    problem = _image_environment_problem(version, freetype)
    assert (problem is None) if reason is None else (reason in problem)


# -- figure content ----------------------------------------------------------------------------


def _legend_texts(ax) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None, "axes have no legend"
    return [t.get_text() for t in legend.get_texts()]


def _horizontal_lines(ax, linestyle):
    out = []
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        if line.get_linestyle() == linestyle and y.size == 2 and y[0] == y[1]:
            out.append(float(y[0]))
    return out


def test_fig1_draws_mean_band_and_optimum(ref):
    fig = ref.fig1()
    (ax,) = fig.axes
    rows = ref.curves[(ref.curves["env"] == "chain") & (ref.curves["m"] == ref.m_fig1)].sort_values(
        "iteration"
    )
    mean_lines = [l for l in ax.get_lines() if len(l.get_xdata()) == len(rows)]
    assert len(mean_lines) == 1
    np.testing.assert_array_equal(mean_lines[0].get_xdata(), rows["iteration"].to_numpy(float))
    np.testing.assert_array_equal(mean_lines[0].get_ydata(), rows["mean"].to_numpy(float))
    # The band spans exactly mean - std .. mean + std.
    (band,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
    verts = band.get_paths()[0].vertices
    lo = (rows["mean"] - rows["std"]).to_numpy(float)
    hi = (rows["mean"] + rows["std"]).to_numpy(float)
    assert np.isclose(verts[:, 1].min(), lo.min()) and np.isclose(verts[:, 1].max(), hi.max())
    assert _horizontal_lines(ax, "--") == [ref.v_star]
    assert ax.get_xlabel() == XLABEL and ax.get_ylabel() == YLABEL
    texts = _legend_texts(ax)
    assert any("V^*(1)" in t and f"{ref.v_star:.2f}" in t for t in texts)
    assert any(f"m = {ref.m_fig1}" in t for t in texts)
    assert ax.get_title() == ""  # the caption names the figure
    _close(fig)


def test_fig2_draws_thick_mean_and_every_small_m_run(ref):
    fig = ref.fig2()
    (ax,) = fig.axes
    rows = ref.curves[(ref.curves["env"] == "hallway") & (ref.curves["m"] == ref.m_thick)].sort_values(
        "iteration"
    )
    (container,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    thick, _caps, (bars,) = container.lines
    np.testing.assert_array_equal(thick.get_ydata(), rows["mean"].to_numpy(float))
    # Error bar segments run from mean - std to mean + std at every iteration.
    segs = np.array([s[:, 1] for s in bars.get_segments()])
    np.testing.assert_allclose(segs[:, 0], (rows["mean"] - rows["std"]).to_numpy(float))
    np.testing.assert_allclose(segs[:, 1], (rows["mean"] + rows["std"]).to_numpy(float))

    small = ref.runs[(ref.runs["env"] == "hallway") & (ref.runs["m"] == ref.m_runs)]
    # the runs are dashed curves; the reference is a dashed horizontal line (2 points)
    dashed = [l for l in ax.get_lines() if l.get_linestyle() == "--" and len(l.get_xdata()) > 2]
    assert len(dashed) == small["seed"].nunique()
    drawn = sorted(tuple(l.get_ydata()) for l in dashed)
    expected = sorted(
        tuple(g.sort_values("iteration")["value"].to_numpy(float)) for _, g in small.groupby("seed")
    )
    assert drawn == expected
    assert all(thick.get_linewidth() > l.get_linewidth() for l in dashed)
    assert _horizontal_lines(ax, "--") == [HALLWAY_REFERENCE]
    texts = _legend_texts(ax)
    assert len(texts) == 3 and f"m = {ref.m_thick}" in texts[0] and f"m = {ref.m_runs}" in texts[1]
    _close(fig)


def test_fig2_without_reference_has_no_reference_line(ref):
    fig = plot_fig2_hallway(ref.curves, ref.runs, m_thick=ref.m_thick, m_runs=ref.m_runs)
    assert _horizontal_lines(fig.axes[0], "--") == []
    assert len(_legend_texts(fig.axes[0])) == 2
    _close(fig)


@pytest.mark.parametrize("env", ["chain", "hallway"])
def test_sample_size_one_shared_panel_per_m(ref, env):
    curves = ref.curves[ref.curves["env"] == env]
    ms = sorted(int(m) for m in curves["m"].unique())
    fig = plot_sample_size(ref.curves, env, reference=7.5)
    axes = fig.axes
    assert len(axes) == len(ms)
    assert fig.get_suptitle() == env
    assert all(axes[0].get_shared_y_axes().joined(axes[0], ax) for ax in axes[1:])
    assert axes[0].get_ylabel() == YLABEL and fig.get_supxlabel() == XLABEL
    for ax, m in zip(axes, ms):
        rows = curves[curves["m"] == m].sort_values("iteration")
        assert ax.get_title().startswith(f"m = {m} ")
        ys = [np.asarray(l.get_ydata(), float) for l in ax.get_lines() if len(l.get_ydata()) == len(rows)]
        for col in ("mean", "min", "max"):
            assert any(np.array_equal(y, rows[col].to_numpy(float)) for y in ys), (m, col)
        assert _horizontal_lines(ax, "--") == [7.5]
    # ``ms`` selects and orders the panels.
    fig2 = plot_sample_size(ref.curves, env, ms=ms[::-1])
    assert [ax.get_title().split(" (")[0] for ax in fig2.axes] == [f"m = {m}" for m in ms[::-1]]
    _close(fig)
    _close(fig2)


def test_policy_heatmap_shows_each_action_table():
    rng = np.random.default_rng(3)
    pol = rng.dirichlet(np.ones(3), size=(6, 4))  # K=6 iterations, 4 inputs, 3 actions
    fig = plot_policy_heatmap(pol, ["s1", "s2", "s3", "s4"], ["a", "b", "c"])
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 3
    for a, ax in enumerate(panels):
        np.testing.assert_array_equal(ax.images[0].get_array(), pol[:, :, a].T)
        assert ax.images[0].get_clim() == (0.0, 1.0)
        assert ax.get_title() == f"action {'abc'[a]}"
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ["s1", "s2", "s3", "s4"]
    _close(fig)


@pytest.mark.parametrize(
    "policies, inputs, actions, message",
    [
        (np.full((2, 3), 0.5), ["x"] * 3, ["a", "b"], r"shape \(K, n_inputs, A\)"),
        (np.full((2, 3, 2), 0.5), ["x", "y"], ["a", "b"], "input_names: expected 3"),
        (np.full((2, 3, 2), 0.5), ["x", "y", "z"], ["a"], "action_names: expected 2"),
        (np.full((2, 3, 2), 0.4), ["x", "y", "z"], ["a", "b"], r"policies\[0, 0, :\] sums to 0.8"),
        (np.array([[[1.5, -0.5]]]), ["x"], ["a", "b"], r"policies\[0, 0, 0\] = 1.5 is not a probability"),
    ],
)
def test_policy_heatmap_rejects_bad_input(policies, inputs, actions, message):
    with pytest.raises(ValueError, match=message):
        plot_policy_heatmap(policies, inputs, actions)


def test_plotting_leaves_pyplot_and_rcparams_alone(ref):
    before_figs = plt.get_fignums()
    before_rc = dict(matplotlib.rcParams)
    figs = [ref.fig1(), ref.fig2(), plot_sample_size(ref.curves, "chain")]
    assert plt.get_fignums() == before_figs
    assert dict(matplotlib.rcParams) == before_rc
    # The style really was applied to what was drawn.
    import matplotlib.font_manager as fm

    label = figs[0].axes[0].xaxis.label
    assert Path(fm.findfont(label.get_fontproperties())).name == "DejaVuSans.ttf"
    assert label.get_fontsize() == 9.0
    for fig in figs:
        _close(fig)


def test_style_fonts_are_matplotlibs_bundled_dejavu():
    import matplotlib.font_manager as fm

    with plt.style.context(STYLE_PATH, after_reset=True):
        assert matplotlib.rcParams["text.hinting"] == "none"
        assert matplotlib.rcParams["mathtext.fontset"] == "dejavusans"
        path = Path(
            fm.findfont(
                fm.FontProperties(family=matplotlib.rcParams["font.family"]), fallback_to_default=False
            )
        )
    assert path.name == "DejaVuSans.ttf"
    assert Path(matplotlib.get_data_path()) in path.parents


# -- errors in the tables -------------------------------------------------------------------------


def test_missing_column_is_named(ref):
    with pytest.raises(ValueError, match=r"curves: missing column\(s\) std"):
        plot_fig1_chain(ref.curves.drop(columns="std"), ref.v_star)
    with pytest.raises(ValueError, match=r"runs: missing column\(s\) seed"):
        plot_fig2_hallway(ref.curves, ref.runs.drop(columns="seed"), ref.m_thick, ref.m_runs)


def test_absent_env_or_m_is_named(ref):
    with pytest.raises(ValueError, match=r"no rows for env='chain', m=7 \(m present: \["):
        plot_fig1_chain(ref.curves, ref.v_star, m=7)
    with pytest.raises(ValueError, match=r"no rows for env='tiger'"):
        plot_sample_size(ref.curves, "tiger")
    with pytest.raises(ValueError, match=r"runs: no rows for env='hallway', m=3"):
        plot_fig2_hallway(ref.curves, ref.runs, ref.m_thick, m_runs=3)


def test_non_finite_values_are_rejected(ref):
    bad = ref.curves.copy()
    idx = bad.index[(bad["env"] == "chain") & (bad["m"] == ref.m_fig1) & (bad["iteration"] == 2)]
    bad.loc[idx, "mean"] = np.nan
    with pytest.raises(ValueError, match=r"column 'mean' is not finite .* iteration=2"):
        plot_fig1_chain(bad, ref.v_star, m=ref.m_fig1)
    with pytest.raises(ValueError, match="v_star"):
        plot_fig1_chain(ref.curves, float("inf"), m=ref.m_fig1)


# -- aggregation ---------------------------------------------------------------------------------


def test_single_seed_has_nan_std_and_still_plots(ref):
    one = ref.runs[(ref.runs["env"] == "chain") & (ref.runs["seed"] == ref.runs["seed"].min())]
    curves = learning_curves(one)
    assert curves["n"].eq(1).all() and curves["std"].isna().all()
    fig = plot_fig1_chain(curves, ref.v_star, m=ref.m_fig1)
    assert any("mean of 1 run)" in t for t in _legend_texts(fig.axes[0]))
    _close(fig)


# -- saving -----------------------------------------------------------------------------------------


def test_save_figure_is_byte_deterministic_and_atomic(ref, tmp_path):
    fig = ref.fig1()
    a = save_figure(fig, tmp_path / "a")
    b = save_figure(fig, tmp_path / "b")
    _close(fig)
    assert [p.name for p in a] == ["a.pdf", "a.png"]
    for pa, pb in zip(a, b):
        assert pa.read_bytes() == pb.read_bytes(), pa.suffix
    pdf = a[0].read_bytes()
    assert pdf.startswith(b"%PDF") and b"CreationDate" not in pdf and b"Matplotlib" not in pdf
    png = a[1].read_bytes()
    assert png.startswith(b"\x89PNG") and b"Software" not in png and b"matplotlib" not in png.lower()
    from PIL import Image

    with Image.open(a[1]) as im:
        assert im.size == (round(5.0 * DPI), round(3.4 * DPI))  # style figsize x DPI
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pdf", "a.png", "b.pdf", "b.png"]
    with pytest.raises(ValueError, match="stem: .* should not carry a suffix"):
        save_figure(Figure(), tmp_path / "c.png")


_SUBPROCESS_SAVE = """
import sys, pandas as pd
from saem_repro.analysis.aggregate import learning_curves
from saem_repro.analysis.plotting import plot_sample_size, save_figure
runs = pd.read_csv(sys.argv[1])
save_figure(plot_sample_size(learning_curves(runs), "chain", reference=1.0), sys.argv[2])
"""


@pytest.mark.slow
def test_save_figure_identical_across_processes(tmp_path):
    """Different hash seeds (set and dict order) and a hostile matplotlibrc give the same bytes."""
    rc_file = tmp_path / "matplotlibrc"
    rc_file.write_text("font.family: serif\ntext.hinting: auto\nsavefig.dpi: 72\nlines.linewidth: 4\n")
    outputs = []
    for i, (hash_seed, rc) in enumerate([("1", None), ("2", rc_file)]):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed, MPLBACKEND="Agg")
        env.pop("MATPLOTLIBRC", None)
        if rc is not None:
            env["MATPLOTLIBRC"] = str(rc)
        stem = tmp_path / f"p{i}"
        subprocess.run(
            [sys.executable, "-c", _SUBPROCESS_SAVE, str(REFERENCE_CSV), str(stem)],
            check=True,
            env=env,
            timeout=120,
        )
        outputs.append([(stem.parent / (stem.name + s)).read_bytes() for s in (".pdf", ".png")])
    assert outputs[0][0] == outputs[1][0], "PDF differs between processes"
    assert outputs[0][1] == outputs[1][1], "PNG differs between processes"


# -- the committed reference data ---------------------------------------------------------------


def test_reference_data_keeps_the_runs_contract(ref):
    gen.check_runs(ref.runs)
    assert set(ref.runs["env"]) == {"chain", "hallway"}
    assert len(REFERENCE_CSV.read_bytes()) < 200_000, "reference data should stay small"


def test_reference_values_are_exact_policy_values(ref):
    """Iteration 0 is the uniform policy of every run; no chain policy beats V*(1)."""
    assert ref.optimal_actions == (0,) * gen.MODELS["chain"]().n_states  # paper: "always take action 'a'"
    # The CSV keeps 10 significant digits, i.e. relative rounding error <= 5e-10.
    for env in ("chain", "hallway"):
        model = gen.MODELS[env]()
        start = ref.runs.loc[(ref.runs["env"] == env) & (ref.runs["iteration"] == 0), "value"]
        np.testing.assert_allclose(
            start.to_numpy(float), policy_value(model, model.uniform_policy()), rtol=1e-9, err_msg=env
        )
    assert ref.runs.loc[ref.runs["env"] == "chain", "value"].max() <= ref.v_star * (1 + 1e-9)


def test_check_runs_rejects_non_cumulative_steps(ref):
    bad = ref.runs.copy()
    i = bad.index[(bad["env"] == "chain") & (bad["iteration"] == 3)][0]
    bad.loc[i, "env_steps"] = -1
    with pytest.raises(ValueError, match="env_steps is not cumulative"):
        gen.check_runs(bad)
    with pytest.raises(ValueError, match="iterations are not 0, 1"):
        gen.check_runs(ref.runs[ref.runs["iteration"] != 0])
