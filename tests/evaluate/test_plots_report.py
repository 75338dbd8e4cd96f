"""Figures are PNG bytes (Agg, no window); the HTML report is self-contained."""

import base64
import re
import subprocess
import sys

import numpy as np
import pytest
from evaluate_synth import circle_loop

from virtr.core.errors import InputError
from virtr.evaluate.lateral import lateral_error
from virtr.evaluate.markers import marker_error
from virtr.evaluate.plots import plot_error_along_path, plot_marker_errors, plot_route_error
from virtr.evaluate.report import Report, ReportFigure, write_report
from virtr.evaluate.tables import table_i, table_i_row, table_ii, table_ii_row

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results():
    rng = np.random.default_rng(7)
    teach = circle_loop(15.0, 1501)
    t = np.linspace(0.0, 2 * np.pi, 1200)
    reps = []
    for k in range(3):
        lat = 0.1 * np.sin(3 * t + k) + rng.normal(0, 0.01, len(t))
        xy = np.column_stack([(15 - lat) * np.cos(t), (15 - lat) * np.sin(t)])
        reps.append(lateral_error(teach, xy, route="loop", name=f"r{k}"))
    teach_off = rng.uniform(0.8, 1.2, 8)
    measured = teach_off + rng.normal(0, 0.1, (3, 8))
    measured[1, 4] = np.nan
    mk = marker_error(teach_off, measured, marker_ids=[f"M{i}" for i in range(8)], route="loop")
    return reps, mk


def test_plots_return_png_and_write_files(tmp_path, results):
    reps, mk = results
    a = plot_route_error(reps[0], path=tmp_path / "route.png")
    b = plot_marker_errors(mk, path=tmp_path / "markers.png")
    c = plot_marker_errors(mk, kind="violin")
    d = plot_error_along_path(reps, band_cm=12.0, path=tmp_path / "along.png")
    for png in (a, b, c, d):
        assert png.startswith(PNG) and len(png) > 5000
    assert (tmp_path / "route.png").read_bytes() == a
    assert (tmp_path / "along.png").read_bytes() == d
    with pytest.raises(InputError):
        plot_marker_errors(mk, kind="pie")
    with pytest.raises(InputError):
        plot_error_along_path([])


def test_plots_never_touch_pyplot_or_a_gui():
    code = (
        "import sys, numpy as np\n"
        "from virtr.evaluate.lateral import lateral_error\n"
        "from virtr.evaluate.plots import plot_route_error\n"
        "t = np.column_stack([np.linspace(0, 10, 11), np.zeros(11)])\n"
        "plot_route_error(lateral_error(t, t + [0, 0.1]))\n"
        "print('matplotlib.pyplot' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_report_is_self_contained(tmp_path, results):
    reps, mk = results
    t2 = table_ii([table_ii_row("VirT&R", measured=[mk], estimated=reps)])
    t1 = table_i([table_i_row(reps)])
    figs = [
        ReportFigure("route coloured by lateral error", plot_route_error(reps[0])),
        ("per-marking error", plot_marker_errors(mk)),
        ("error along the path", plot_error_along_path(reps)),
    ]
    f = write_report(
        tmp_path / "report.html",
        "Loop <evaluation>",
        tables=[t1, t2],
        figures=figs,
        summary={"route": "loop", "repeats": 3},
        notes=["synthetic data, seed 7"],
    )
    text = f.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert "Loop &lt;evaluation&gt;" in text  # escaped
    assert text.count("<table>") == 2 and "<td>VirT&amp;R</td>" in text
    assert f"<td>{t2.records()[0]['meas_rmse_cm']:.1f}</td>" in text
    imgs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(imgs) == 3
    assert all(base64.b64decode(b).startswith(PNG) for b in imgs)
    # Nothing to fetch: no URL scheme anywhere, no src/href other than the inline images.
    outside_images = text
    for b in imgs:
        outside_images = outside_images.replace(b, "")
    assert "://" not in text and "http" not in outside_images
    assert len(re.findall(r"\b(?:src|href)=", text)) == 3
    assert "<script" not in text and "<link" not in text and "@import" not in text
    assert "<style>" in text


def test_report_refuses_non_png():
    with pytest.raises(InputError, match="not PNG"):
        Report("x", figures=[("bad", b"GIF89a")]).to_html()
