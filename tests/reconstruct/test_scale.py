"""Scale/pose recovery without GPS: Sim(3) of a cloud onto a metric reference (Open3D)."""

import numpy as np

from virtr.core.se3 import so3_exp
from virtr.reconstruct import align_to_reference_cloud, apply_similarity, similarity_matrix


def test_reference_cloud_alignment_recovers_scale_and_pose():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-30, 30, (2, 6000))
    z = 3 * np.sin(x / 5) * np.cos(y / 7) + 0.5 * np.sin(x * y / 40)
    ref = np.c_[x, y, z]
    S_ref_src = similarity_matrix(12.0, so3_exp(np.array([0.05, -0.03, 0.4])), [5.0, -3.0, 2.0])
    src = apply_similarity(np.linalg.inv(S_ref_src), ref[rng.permutation(len(ref))[:4000]])
    fit = align_to_reference_cloud(src, ref, seed=0)
    assert abs(fit.scale / 12.0 - 1) < 0.02
    err = np.linalg.norm(
        apply_similarity(fit.S_ref_src, src) - apply_similarity(S_ref_src, src), axis=1
    )
    assert np.median(err) < 0.3 and fit.fitness > 0.5
