"""A synthetic nadir survey as a pycolmap Reconstruction, in a model frame related to the site
frame by a known similarity, with ground control points marked in its photos (seeded)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.geo import enu_to_geodetic
from virtr.core.sim3 import apply_similarity, similarity_matrix

ORIGIN = (34.4085, -119.8800, 0.0)
"""Site geo origin (lat_deg, lon_deg, alt_m): near Coal Oil Point, UTM zone 11N."""
W, H, F = 2000, 1500, 1500.0


@dataclass
class GcpScene:
    rec: object
    S_model_site: np.ndarray
    gcp_site: np.ndarray
    gcp_file: Path
    cam_site: np.ndarray


def _rot(rng, deg):
    a = np.radians(rng.normal(0, deg, 3))
    cx, sx, cy, sy, cz, sz = (
        np.cos(a[0]),
        np.sin(a[0]),
        np.cos(a[1]),
        np.sin(a[1]),
        *(
            np.cos(a[2]),
            np.sin(a[2]),
        ),
    )
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def make_scene(
    tmp: Path, seed: int = 0, mark_noise_px: float = 0.3, bad_gcp: bool = False
) -> GcpScene:
    """15 nadir photos at 60 m over a 60 x 50 m field, 9 GCPs (one marked in one photo only)."""
    import pycolmap
    from pyproj import Transformer

    rng = np.random.default_rng(seed)

    # ground: gentle undulation (+-0.3 m) + 2 cm roughness; GCPs on it
    def height(xy):
        return 0.3 * np.sin(xy[:, 0] / 9.0) * np.cos(xy[:, 1] / 11.0)

    xy = rng.uniform([-40, -35], [40, 35], (3000, 2))
    ground = np.c_[xy, height(xy) + rng.normal(0, 0.02, len(xy))]
    gcp_xy = rng.uniform([-25, -20], [25, 20], (9, 2))
    gcp = np.c_[gcp_xy, height(gcp_xy)]
    cams = [(x, y, 60.0) for y in (-15.0, 0.0, 15.0) for x in np.linspace(-24, 24, 5)]
    S_model_site = similarity_matrix(0.07, _rot(rng, 60.0), np.array([3.0, -1.0, 2.0]))
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.SIMPLE_RADIAL, F, W, H)
    rec.add_camera_with_trivial_rig(cam)
    R_down = np.diag([1.0, -1.0, -1.0])  # camera x east, y south, z down
    poses, obs = [], {k: [] for k in range(len(ground))}
    marks = []
    for c in cams:
        R = _rot(rng, 2.0) @ R_down
        t = -R @ np.array(c)
        poses.append((R, t))
    s, Rm, tm = 0.07, S_model_site[:3, :3] / 0.07, S_model_site[:3, 3]
    for k, (R, t) in enumerate(poses):
        pc = ground @ R.T + t
        uv = F * pc[:, :2] / pc[:, 2:3] + [W / 2, H / 2]
        vis = np.flatnonzero((uv[:, 0] > 0) & (uv[:, 0] < W) & (uv[:, 1] > 0) & (uv[:, 1] < H))
        kp = uv[vis] + rng.normal(0, 0.3, (len(vis), 2))
        im = pycolmap.Image(name=f"IMG_{k:04d}.jpg", keypoints=kp, camera_id=1, image_id=k + 1)
        # model-frame pose: X_site = (X_model - tm) Rm / s  ->  cam = R X_site + t
        R_m = R @ Rm.T
        t_m = t - R_m @ tm / s
        rec.add_image_with_trivial_frame(im, pycolmap.Rigid3d(pycolmap.Rotation3d(R_m), t_m * s))
        for j, g in enumerate(vis):
            obs[g].append((k + 1, j))
        pcg = gcp @ R.T + t
        uvg = F * pcg[:, :2] / pcg[:, 2:3] + [W / 2, H / 2]
        for i, p in enumerate(uvg):
            if 20 < p[0] < W - 20 and 20 < p[1] < H - 20:
                marks.append((i, im.name, p + rng.normal(0, mark_noise_px, 2)))
    ground_model = apply_similarity(S_model_site, ground)
    for g, track_obs in obs.items():
        if len(track_obs) < 2:
            continue
        track = pycolmap.Track()
        for image_id, p2 in track_obs:
            track.add_element(image_id, p2)
        pid = rec.add_point3D(ground_model[g], track)
        for image_id, p2 in track_obs:
            rec.image(image_id).set_point3D_for_point2D(p2, pid)
    # GCP 0 in one photo only; optionally GCP 1 surveyed 3 m off (all heights written as 0)
    first0 = next(m for m in marks if m[0] == 0)
    marks = [m for m in marks if m[0] != 0] + [first0]
    survey = gcp.copy()
    if bad_gcp:
        survey[1, :2] += [3.0, 0.0]
    llh = enu_to_geodetic(survey, *ORIGIN)
    tr = Transformer.from_crs("EPSG:4326", "EPSG:32611", always_xy=True)
    e, n = tr.transform(llh[:, 1], llh[:, 0])
    lines = ["WGS84 UTM 11N"]
    for i, name, p in sorted(marks, key=lambda m: m[0]):
        lines.append(f"{e[i]:.3f}\t{n[i]:.3f}\t0.0\t{p[0]:.3f}\t{p[1]:.3f}\t{name}\tgcp{i:02d}")
    path = tmp / "gcp_list.txt"
    path.write_text("\n".join(lines) + "\n")
    return GcpScene(rec, S_model_site, gcp, path, np.array(cams))
