"""Table I and Table II: values in cm / m / km, writers, and refusal of mixed routes."""

import csv
import io
import json

import numpy as np
import pytest
from evaluate_synth import straight

from virtr.core.errors import InputError
from virtr.evaluate.lateral import lateral_error
from virtr.evaluate.markers import marker_error
from virtr.evaluate.tables import table_i, table_i_row, table_ii, table_ii_row


@pytest.fixture
def runs():
    teach = straight(100.0, 1001)
    r1 = lateral_error(teach, teach + [0.0, 0.10], route="parking", name="r1")
    r2 = lateral_error(teach, teach + [0.0, -0.20], route="parking", name="r2")
    mk = marker_error([1.0, 1.0, 1.0], [[1.1, 0.9, 1.3]], route="parking")
    other = lateral_error(teach, teach + [0.0, 0.05], route="dome", name="d1")
    return r1, r2, mk, other


def test_table_ii_values_in_cm(runs):
    r1, r2, mk, other = runs
    t = table_ii(
        [
            table_ii_row("VirT&R", measured=[mk], estimated=[r1, r2]),
            table_ii_row("LT&R", measured=[other]),
        ]
    )
    row = t.records()[0]
    # estimated: 1001 samples at +10 cm and 1001 at -20 cm -> RMSE sqrt((100 + 400) / 2)
    assert row["est_rmse_cm"] == pytest.approx(np.sqrt(250.0), abs=1e-9)
    assert row["est_max_cm"] == pytest.approx(20.0, abs=1e-9)
    # measured: 10, -10, 30 cm -> RMSE sqrt(1100 / 3), max 30
    assert row["meas_rmse_cm"] == pytest.approx(np.sqrt(1100.0 / 3.0), abs=1e-9)
    assert row["meas_max_cm"] == pytest.approx(30.0, abs=1e-9)
    assert t.rows[1]["est_rmse_cm"] is None and t.rows[1]["route"] == "dome"


def test_rows_refuse_mixed_routes(runs):
    r1, _, mk, other = runs
    with pytest.raises(InputError, match="mixes routes"):
        table_ii_row("VirT&R", measured=[mk], estimated=[other])
    with pytest.raises(InputError, match="mixes routes"):
        table_ii_row("VirT&R", measured=[r1], route="dome")
    with pytest.raises(InputError, match="mixes routes"):
        table_i_row([r1, other])
    with pytest.raises(InputError, match="no route"):
        table_ii_row("X", measured=[marker_error([0.0], [[0.1]])])
    with pytest.raises(InputError):
        table_ii_row("X")
    with pytest.raises(InputError, match="two rows"):
        table_ii([table_ii_row("A", measured=[r1]), table_ii_row("A", measured=[r1])])


def test_table_i(runs):
    r1, r2, _, other = runs
    t = table_i([table_i_row([r1, r2]), table_i_row([other])])
    row = t.rows[0]
    assert (row["route"], row["repeats"]) == ("parking", 2)
    assert row["teach_distance_m"] == pytest.approx(100.0, abs=1e-9)
    assert row["km_driven"] == pytest.approx(0.2, abs=1e-12)
    shorter = lateral_error(straight(50.0, 501), straight(50.0, 501), route="parking")
    with pytest.raises(InputError, match="different lengths"):
        table_i_row([r1, shorter])


def test_writers(tmp_path, runs):
    r1, r2, mk, _ = runs
    t = table_ii([table_ii_row("VirT&R", measured=[mk], estimated=[r1, r2])])
    md = t.to_markdown().splitlines()
    assert md[0].startswith("| Modality | Route | Est. RMSE [cm]")
    # trust gap = est - meas RMSE = 15.8 - 19.1; no band coverage given; completion unknown
    assert md[2] == "| VirT&R | parking | 15.8 | 20.0 | 19.1 | 30.0 | -3.3 | - | - |"
    assert "15.8" in t.to_text() and t.to_text().startswith(t.title)
    rows = list(csv.DictReader(io.StringIO(t.to_csv())))
    assert float(rows[0]["est_rmse_cm"]) == pytest.approx(np.sqrt(250.0), abs=1e-12)
    data = json.loads(t.to_json())
    assert data["rows"][0]["modality"] == "VirT&R" and len(data["columns"]) == 9
    assert "<td>VirT&amp;R</td>" in t.to_html()
    for ext in ("md", "txt", "csv", "json", "html"):
        p = t.write(tmp_path / f"table2.{ext}")
        assert p.read_text().strip()
    with pytest.raises(InputError, match="unknown table format"):
        t.write(tmp_path / "table.xlsx")
    empty = table_ii([table_ii_row("LT&R", measured=[mk])])
    assert "| - | - |" in empty.to_markdown() and ",," in empty.to_csv()
    banded = table_ii([table_ii_row("VirT&R", measured=[mk], estimated=[r1], band95_pct=93.4)])
    assert "| 93 |" in banded.to_markdown()
