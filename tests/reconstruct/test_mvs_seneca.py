"""The ``mvs`` backend on the 14 real Seneca aerial photos after SfM (slow: ~2-4 min)."""

import numpy as np
import pytest

from conftest import SENECA, copy_photos, needs_seneca
from virtr.reconstruct import SfmConfig, run_sfm
from virtr.reconstruct.mvs import MvsConfig, run_mvs

pytestmark = [needs_seneca, pytest.mark.slow]


def test_seneca_dense_cloud_is_plausible(tmp_path):
    site = copy_photos(tmp_path, sorted(p.name for p in SENECA.iterdir()))
    sfm = run_sfm(site, SfmConfig(max_image_size_px=1600, max_num_features=4096))
    assert sfm.scale_known, sfm.summary()
    r = run_mvs(site, MvsConfig(image_scale=0.25, mesh_voxel_m=0.5, poisson_depth=9))
    f = r.figures
    assert f["views_used"] == sfm.images_registered and f["pairs"] >= f["views_used"]
    assert f["points_fused"] > 100_000, r.summary()
    p = r.recon.points_m
    lo, hi = np.percentile(p, [1, 99], axis=0)
    extent = hi - lo
    # fixed-wing photos at ~65 m above ground: a nearly flat patch of ~150 x 100 m
    assert 50.0 < extent[0] < 2000.0 and 50.0 < extent[1] < 2000.0, extent
    assert extent[2] < 0.25 * min(extent[:2]), extent
    import pycolmap

    rec = pycolmap.Reconstruction(str(site / "sfm"))
    sparse = np.array([q.xyz for q in rec.points3D.values()])
    # the dense cloud lies on the sparse one: median height offset within a couple of metres
    assert abs(np.median(p[:, 2]) - np.median(sparse[:, 2])) < 3.0
    assert (site / "recon" / "mesh.ply").is_file()
