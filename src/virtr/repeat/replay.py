"""Teach and repeat on recorded real scans: odometry, a teach map, and localization against it.

Recipe of :func:`replay_scans`:

1. split the sequence: every ``teach_every``-th scan from the first teaches (builds the map),
   the others are held out (so the repeat runs along the taught path, as in T&R);
2. teach: LiDAR odometry over the teach scans, anchored at the first teach scan's reference
   pose when there are reference poses (else identity); its clouds become the map, its path
   the teach path; path association writes a teach map (``graph.sqlite``) into ``out_dir``;
3. repeat: the repeat estimator (odometry + localization chain) drives the whole sequence
   again at its own rate (odometry needs the scan rate the data was recorded at), starting at
   the first teach vertex; the estimates of the held-out scans are kept;
4. compare each held-out estimate with its reference pose (when given): translation and
   rotation errors, median and 95th percentile.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import InputError
from virtr.core.types import Scan, TeachPath
from virtr.graph.config import AssociationConfig
from virtr.localize.chain import ChainConfig
from virtr.localize.odometry import LidarOdometry, OdometryConfig
from virtr.localize.odometry_map import map_from_scans
from virtr.localize.pipeline import EstimatorConfig, RepeatEstimator
from virtr.localize.preprocess import PreprocessConfig
from virtr.localize.registration import LTR_STAGES, IcpStage, RegistrationConfig
from virtr.repeat.record import STATE_CODES

_COARSE = (IcpStage(10, 3.0, 3.0, 2.0), *LTR_STAGES)
_NO_BODY = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, estimate_normals=False)
RECORDED_ESTIMATOR = EstimatorConfig(
    odometry=OdometryConfig(preprocess=_NO_BODY, registration=RegistrationConfig(stages=_COARSE)),
    chain=ChainConfig(registration=RegistrationConfig(stages=_COARSE, max_source_points=1000)),
)
"""The estimator for recorded scans of unknown platforms and scan rates (hand-held, 2 Hz)."""


@dataclass(frozen=True)
class ReplayConfig:
    """How a recorded sequence is split, mapped and localized."""

    teach_every: int = 2
    """Every ``teach_every``-th scan (from the first) teaches; the others repeat."""
    estimator: EstimatorConfig = field(default_factory=lambda: RECORDED_ESTIMATOR)
    """Odometry and localization: the twin's, with no robot body to crop (the recording's
    platform is unknown) and a coarse first ICP stage for large motions between scans."""
    association: AssociationConfig = field(
        default_factory=lambda: AssociationConfig(voxel_size_m=0.3, allow_empty_submaps=True)
    )
    """Vertices and submaps of the teach map."""
    map_voxel_m: float = 0.1
    """Voxel of the teach pass's accumulated map, metres."""

    def __post_init__(self) -> None:
        if self.teach_every < 2:
            raise InputError(
                f"teach_every must be >= 2 (some scans must repeat), got {self.teach_every}"
            )


@dataclass(frozen=True)
class ReplayResult:
    """What a replay measured.

    Attributes:
        teach_stamps_ns, repeat_stamps_ns: (T,), (R,) scan times.
        T_map_base_teach: (T, 4, 4) teach odometry path.
        T_map_base_repeat: (R, 4, 4) localized repeat estimates.
        status: (R,) int8 localization states (:data:`~virtr.repeat.record.STATE_CODES`).
        translation_error_m, rotation_error_deg: (R,) against the reference (empty: none).
        figures: JSON-ready summary.
    """

    teach_stamps_ns: np.ndarray
    repeat_stamps_ns: np.ndarray
    T_map_base_teach: np.ndarray
    T_map_base_repeat: np.ndarray
    status: np.ndarray
    translation_error_m: np.ndarray
    rotation_error_deg: np.ndarray
    figures: dict


def _stats(name: str, e: np.ndarray) -> dict[str, float]:
    if len(e) == 0:
        return {}
    return {
        f"{name}_median": float(np.median(e)),
        f"{name}_p95": float(np.percentile(e, 95)),
        f"{name}_max": float(e.max()),
    }


def replay_scans(
    scans: list[Scan],
    out_dir: str | os.PathLike[str],
    T_base_lidar: np.ndarray | None = None,
    reference_T_world_base: np.ndarray | None = None,
    config: ReplayConfig | None = None,
) -> ReplayResult:
    """Teach on part of ``scans`` and localize the rest against it (module recipe).

    Args:
        scans: the sequence in time order (points in the LiDAR frame).
        out_dir: where the teach map (``graph.sqlite``) and the teach map cloud go.
        T_base_lidar: (4, 4) LiDAR mounting (identity: poses are the LiDAR's).
        reference_T_world_base: (N, 4, 4) reference poses of every scan, or None.
        config: split, estimator and association options.
    """
    from virtr.graph.association import build_teach_map
    from virtr.graph.store import GraphStore
    from virtr.io.ply import write_cloud_ply
    from virtr.localize.chain import TeachVertices

    cfg = config or ReplayConfig()
    n = len(scans)
    if n < 2 * cfg.teach_every:
        raise InputError(f"replay needs at least {2 * cfg.teach_every} scans, got {n}")
    ref = None if reference_T_world_base is None else np.asarray(reference_T_world_base, float)
    if ref is not None and ref.shape != (n, 4, 4):
        raise InputError(f"reference poses must be ({n}, 4, 4), got {ref.shape}")
    T_bl = np.eye(4) if T_base_lidar is None else np.asarray(T_base_lidar, dtype=np.float64)
    teach_idx = np.arange(0, n, cfg.teach_every)
    rep_idx = np.setdiff1d(np.arange(n), teach_idx)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    # 2. teach: odometry, map, teach map (the odometry told the subsequence's scan period)
    T_world_map = np.eye(4) if ref is None else ref[teach_idx[0]]
    odo_cfg = cfg.estimator.odometry.with_period_of([scans[i].stamp_ns for i in teach_idx])
    odo = LidarOdometry(odo_cfg, T_bl)
    stamps_t, T_teach, cloud = map_from_scans([scans[i] for i in teach_idx], odo, cfg.map_voxel_m)
    teach = TeachPath(stamps_t, T_teach)
    write_cloud_ply(out / "teach_map.ply", cloud.astype(np.float32))
    db = out / "graph.sqlite"
    build_teach_map(
        teach, cloud, db, cfg.association, cloud_sha256="", metadata={"map_source": "lidar"}
    )
    t_teach = time.perf_counter() - t0

    # 3. repeat: localize the other scans
    with GraphStore.open(db) as g:
        V = TeachVertices.from_vertices(g.vertices("teach"))
        every = np.arange(n)
        period = cfg.estimator.odometry.with_period_of([s.stamp_ns for s in scans])
        ecfg = replace(cfg.estimator, odometry=period)
        est = RepeatEstimator(V, g.submap, T_bl, ecfg)
        est.start(0)
        held_out = set(rep_idx.tolist())
        outs = []
        for i in every:  # the repeat drives the whole sequence; the held-out scans are scored
            o = est.process(scans[i])
            if i in held_out:
                outs.append(o)
    T_rep = np.stack([o.chain.T_map_base for o in outs])
    status = np.array([STATE_CODES[o.chain.state] for o in outs], dtype=np.int8)

    # 4. compare with the reference, in the teach map's frame
    e_t = e_r = np.zeros(0)
    if ref is not None:
        T_ref = se3.inverse(T_world_map) @ ref[rep_idx]
        d = se3.relative(T_ref, T_rep)
        e_t = np.linalg.norm(d[:, :3, 3], axis=1)
        e_r = np.degrees(se3.rotation_angle(d[:, :3, :3]))
    times = np.array([o.total_s for o in outs])
    figures = {
        "num_scans": n,
        "teach_scans": len(teach_idx),
        "repeat_scans": len(rep_idx),
        "teach_length_m": float(
            np.linalg.norm(np.diff(teach.T_map_base[:, :3, 3], axis=0), axis=1).sum()
        ),
        "localized_fraction": float(np.mean(status == STATE_CODES["localized"])),
        **_stats("translation_error_m", e_t),
        **_stats("rotation_error_deg", e_r),
        "estimator_ms_median": float(np.median(times) * 1e3),
        "teach_s": t_teach,
        "config": config_to_dict(cfg),
    }
    return ReplayResult(
        teach.stamps_ns,
        np.array([scans[i].stamp_ns for i in rep_idx]),
        teach.T_map_base,
        T_rep,
        status,
        e_t,
        e_r,
        figures,
    )
