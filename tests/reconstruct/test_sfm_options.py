"""SfM options: mapper, bundle-adjustment budget, intrinsics refinement (auto for the twin)."""

import json

import pytest

from conftest import SENECA, copy_photos, needs_seneca
from virtr.core.errors import ConfigError
from virtr.reconstruct import SfmConfig, run_sfm
from virtr.reconstruct.sfm import refine_intrinsics


def test_defaults_are_a_bounded_incremental_mapper():
    cfg = SfmConfig()
    assert cfg.mapper == "incremental"
    assert cfg.refine_intrinsics is None  # auto
    assert cfg.ba_global_ratio == pytest.approx(1.4, abs=1e-12)
    assert cfg.ba_global_max_iterations == 25 and cfg.ba_local_max_iterations == 15
    assert cfg.ba_global_max_refinements == 2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mapper": "glomap"}, "mapper must be one of"),
        ({"ba_global_ratio": 1.0}, "ba_global_ratio"),
        ({"ba_global_max_iterations": 0}, "ba_global_max_iterations"),
        ({"ba_local_max_iterations": -2}, "ba_local_max_iterations"),
        ({"ba_global_max_refinements": 0}, "ba_global_max_refinements"),
    ],
)
def test_bad_options_are_refused_with_the_field_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SfmConfig(**kwargs)


def test_unlimited_iterations_and_the_global_mapper_are_accepted():
    cfg = SfmConfig(mapper="global", ba_global_max_iterations=-1, ba_local_max_iterations=-1)
    assert (cfg.mapper, cfg.ba_global_max_iterations) == ("global", -1)


def test_intrinsics_are_refined_for_real_photos_and_fixed_for_the_twin_survey(tmp_path):
    real, twin = tmp_path / "real", tmp_path / "twin"
    real.mkdir()
    twin.mkdir()
    (twin / "survey_summary.json").write_text(json.dumps({"generator": "virtr survey"}))
    assert refine_intrinsics(real, SfmConfig()) is True
    assert refine_intrinsics(twin, SfmConfig()) is False
    # an explicit choice wins over the auto rule, both ways
    assert refine_intrinsics(twin, SfmConfig(refine_intrinsics=True)) is True
    assert refine_intrinsics(real, SfmConfig(refine_intrinsics=False)) is False


@needs_seneca
def test_global_mapper_registers_and_georegisters_real_photos(tmp_path):
    site = copy_photos(tmp_path, sorted(p.name for p in SENECA.iterdir()))
    r = run_sfm(site, SfmConfig(mapper="global", max_image_size_px=800, max_num_features=2048))
    assert r.mapper == "global" and r.intrinsics_refined
    assert r.images_registered >= 8, r.summary()
    assert r.alignment == "gps" and r.gps_rms_m < 10.0, r.summary()
    assert set(r.stage_s) == {"extract", "match", "map", "intrinsics", "georegister"}


def test_camera_model_is_checked_and_the_cli_offers_the_same_models():
    from virtr.cli.reconstruct_cmd import CAMERA_MODELS as CLI_MODELS
    from virtr.reconstruct.config import CAMERA_MODELS

    assert set(CLI_MODELS) == set(CAMERA_MODELS)
    assert SfmConfig().camera_model == "OPENCV" and SfmConfig().refine_principal_point
    with pytest.raises(ConfigError, match="camera_model must be one of"):
        SfmConfig(camera_model="FISHEYE_NOPE")
