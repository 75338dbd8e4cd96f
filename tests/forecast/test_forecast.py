"""The localizability forecast on a seeded synthetic route: a structured stretch, a corridor.

The forecast's own recipe runs unchanged (LiDAR model ray casting, preprocessing,
registration to submaps from a seeded offset); only the teach map is synthetic
(:mod:`forecast_synth`). ~10 s.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import forecast_synth as fs  # noqa: E402

from virtr.forecast import (  # noqa: E402
    REASONS,
    Forecast,
    ForecastConfig,
    classify_stretches,
    forecast_from_dict,
    forecast_geojson,
    forecast_to_dict,
    predict_samples,
    score_stretches,
)
from virtr.forecast.localizability import lateral_sigma_m, sample_indices  # noqa: E402
from virtr.forecast.outputs import stretches_from_geojson  # noqa: E402

GEO = (43.78, -79.47, 150.0)


@pytest.fixture(scope="module")
def forecast() -> Forecast:
    from virtr.forecast.site import recon_lidar
    from virtr.sim.warthog import WarthogParams

    V, submaps = fs.teach_route()
    cfg = ForecastConfig(sample_spacing_m=2.5, lidar_preset="os1-64-512", seed=3)
    simulate = recon_lidar(fs.world_mesh(), cfg.lidar_preset)
    samples = predict_samples(V, submaps, simulate, WarthogParams().T_base_lidar, cfg)
    st = classify_stretches(V, samples, cfg)
    return Forecast("synth", "r1", float(V.arc_length_m[-1]), tuple(st), samples, "synthetic",
                    "0" * 64, {"seed": 3}, 1.0, GEO)  # fmt: skip


def _in(s, rng_m) -> bool:
    return s.start_m >= rng_m[0] and s.end_m <= rng_m[1]


def test_corridor_flagged_structured_not(forecast):
    structured = [s for s in forecast.stretches if _in(s, fs.STRUCTURED_M)]
    corridor = [s for s in forecast.stretches if _in(s, fs.CORRIDOR_M)]
    assert len(structured) == 8 and len(corridor) == 11
    assert all(not s.weak for s in structured), [(s.start_m, s.reasons) for s in structured]
    # the corridor's walls pin the lateral offset: it does not come back along the path (a
    # sample's return there is random, 0.03-1.9 m: 2 samples a stretch leave one in 11 at most)
    flagged = [s for s in corridor if s.weak]
    assert len(flagged) >= 10, [(s.start_m, s.reasons) for s in corridor]
    assert all("no_return" in s.reasons for s in flagged)
    smp = forecast.samples
    in_c = (smp.arc_length_m > fs.CORRIDOR_M[0]) & (smp.arc_length_m < fs.CORRIDOR_M[1])
    in_s = smp.arc_length_m < fs.STRUCTURED_M[1]
    # (the walls' ends at x = 75 m stay within the 40 m crop up to 115 m: a little to hold on)
    assert np.mean(smp.return_error_m[in_c] > 0.15) > 0.8
    assert np.all(smp.return_error_m[in_s] < 0.05)
    # well conditioned in the structured part; laterally certain in both (walls, blocks)
    assert np.all(smp.min_eigenvalue[in_s] > 0.02)
    assert np.all(smp.matched_ratio[in_s] > 0.85)
    assert np.all(smp.lateral_sigma_m[in_s | in_c] < 0.03)
    assert forecast.weak_share == pytest.approx(
        sum(s.end_m - s.start_m for s in forecast.stretches if s.weak) / forecast.route_length_m,
        abs=1e-9,
    )
    assert set(r for s in forecast.stretches for r in s.reasons) <= set(REASONS)


def test_json_and_geojson_round_trip(forecast):
    d = json.loads(json.dumps(forecast_to_dict(forecast), allow_nan=False))
    back = forecast_from_dict(d)
    assert [s.quality for s in back.stretches] == [s.quality for s in forecast.stretches]
    assert [s.reasons for s in back.stretches] == [s.reasons for s in forecast.stretches]
    for a, b in zip(back.stretches, forecast.stretches, strict=True):
        np.testing.assert_allclose(a.xy_m, b.xy_m, atol=1e-3)
        assert a.min_eigenvalue == pytest.approx(b.min_eigenvalue, rel=1e-12)
    np.testing.assert_array_equal(back.samples.weak, forecast.samples.weak)
    np.testing.assert_allclose(back.samples.hessian_eigenvalues,
                               forecast.samples.hessian_eigenvalues, rtol=1e-12)  # fmt: skip
    assert back.weak_share == pytest.approx(forecast.weak_share, abs=1e-12)
    gj = json.loads(json.dumps(forecast_geojson(forecast), allow_nan=False))
    assert gj["type"] == "FeatureCollection" and len(gj["features"]) == len(forecast.stretches)
    lon, lat, _ = gj["features"][0]["geometry"]["coordinates"][0]
    assert lat == pytest.approx(GEO[0], abs=1e-4) and lon == pytest.approx(GEO[1], abs=1e-4)
    for (q, xyz), s in zip(stretches_from_geojson(gj, GEO), forecast.stretches, strict=True):
        assert q == s.quality
        np.testing.assert_allclose(xyz[:, :2], s.xy_m, atol=1e-3)  # mm through WGS84
        np.testing.assert_allclose(xyz[:, 2], s.z_m, atol=1e-3)


def test_score_against_repeat_weak_stretches(forecast):
    # a repeat that lost localization in the corridor and stopped at 120 m
    sc = score_stretches(forecast.stretches, [(86.0, 120.0)], reached_m=120.0)
    assert sc.scored == 24  # stretches up to 120 m
    assert sc.hit_rate == 1.0
    n_fa = sum(1 for s in forecast.stretches if s.weak and s.end_m <= 85.0)
    assert sc.false_alarms == n_fa and sc.false_alarm_rate == pytest.approx(n_fa / 17)
    assert score_stretches(forecast.stretches, [], 0.0).scored == 0


def test_score_matching_tolerance():
    from virtr.forecast.localizability import Stretch

    def st(i, q):
        return Stretch(i, 5.0 * i, 5.0 * i + 5, q, (), 5, 0, 1.0, 1.0, 0.0,
                       np.zeros((0, 2)), np.zeros(0))  # fmt: skip

    fc = [st(0, "good"), st(1, "weak"), st(2, "good"), st(3, "good"), st(4, "weak")]
    weak = [(10.5, 11.0), (16.0, 16.6)]  # just past stretch 1, and in stretch 3
    strict = score_stretches(fc, weak, 25.0)
    assert (strict.hits, strict.misses, strict.false_alarms, strict.correct_good) == (0, 2, 2, 1)
    near = score_stretches(fc, weak, 25.0, tolerance_m=2.5)
    # 10.5-11.0 is 0.5 m past the flagged stretch 1: a hit; 16.0-16.6 is 1 m from nothing flagged
    assert (near.hits, near.misses, near.false_alarms, near.correct_good) == (1, 1, 1, 1)
    assert near.near == 1 and near.scored == 5  # stretch 1 is next to a weak interval
    stopped = score_stretches(fc, [(0.0, 0.0)], 0.0)  # stopped at the start, unlocalized
    assert (stopped.scored, stopped.misses) == (1, 1)


def test_lateral_sigma_from_the_hessian():
    H = np.diag([4.0, 1.0, 9.0, 1.0, 1.0, 1.0])
    # Cov = r^2 / N H^-1: lateral (base y) variance 0.02^2 / 100 / 1
    assert lateral_sigma_m(H, 100, 0.02, np.array([0.0, 1.0, 0.0])) == pytest.approx(0.002)
    assert lateral_sigma_m(H, 100, 0.02, np.array([1.0, 0.0, 0.0])) == pytest.approx(0.001)
    H[1, 1] = 0.0  # lateral unobserved (flat ground only)
    assert lateral_sigma_m(H, 100, 0.02, np.array([0.0, 1.0, 0.0])) == math.inf
    assert lateral_sigma_m(H, 100, 0.02, np.array([1.0, 0.0, 0.0])) == pytest.approx(0.001)


def test_sample_indices_and_config_checks():
    s = np.arange(0.0, 10.01, 0.3)
    idx = sample_indices(s, 1.0)
    np.testing.assert_allclose(s[idx], np.arange(0.5, 10.0, 1.0), atol=0.15)
    from virtr.core.errors import ConfigError

    with pytest.raises(ConfigError, match="sample_spacing_m"):
        ForecastConfig(sample_spacing_m=6.0)
    with pytest.raises(ConfigError, match="min_weak_samples"):
        ForecastConfig(min_weak_samples=0)


@pytest.mark.parametrize("name", ["localizability", "score"])
def test_docstring_examples(name):
    import doctest
    import importlib

    mod = importlib.import_module(f"virtr.forecast.{name}")
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0 and res.attempted > 0
