"""Evaluate a :class:`~virtr.world.scene.TerrainSpec`: heights, materials, snow, ground colours.

Positions are map-frame xy in metres, (N, 2); heights are map z in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError
from virtr.core.labels import SemanticLabel
from virtr.world.noise import fbm2, hash_uniform, ridges, smoothstep, speckle
from virtr.world.scene import Region, TerrainSpec


@dataclass(frozen=True)
class Material:
    """A ground material: semantic label, base colour and texture noise.

    Attributes:
        label: semantic label of its triangles.
        rgb: base colour (0..255).
        coarse: relative brightness variation at ``coarse_scale_m``.
        fine: relative brightness variation at ~0.7 m.
        tint: amplitude of a per-channel colour variation (0..255 units).
        coarse_scale_m: feature size of the coarse variation, metres.
        slab_m: concrete slab size for seams, metres (0 = no seams).
    """

    label: SemanticLabel
    rgb: tuple[int, int, int]
    coarse: float = 0.15
    fine: float = 0.12
    tint: float = 10.0
    coarse_scale_m: float = 6.0
    slab_m: float = 0.0


MATERIALS: dict[str, Material] = {
    "grass": Material(SemanticLabel.GROUND, (74, 118, 50), 0.22, 0.18, 14.0, 8.0),
    "asphalt": Material(SemanticLabel.ROAD, (94, 94, 97), 0.12, 0.12, 4.0, 5.0),
    "concrete": Material(SemanticLabel.GROUND, (168, 166, 158), 0.08, 0.10, 4.0, 6.0, 1.5),
    "gravel": Material(SemanticLabel.GROUND, (142, 126, 102), 0.15, 0.25, 8.0, 4.0),
    "dirt": Material(SemanticLabel.GROUND, (118, 96, 70), 0.18, 0.20, 8.0, 5.0),
}
MATERIAL_NAMES: tuple[str, ...] = tuple(MATERIALS)
SNOW_RGB = np.array([236.0, 239.0, 244.0])
CURB_RGB = np.array([190.0, 188.0, 182.0])


def _check_material(name: str) -> int:
    if name not in MATERIALS:
        raise ConfigError(f"unknown ground material {name!r}; valid: {list(MATERIALS)}")
    return MATERIAL_NAMES.index(name)


def distance_to_polyline(path_xy_m: np.ndarray, xy_m: np.ndarray) -> np.ndarray:
    """(N,) unsigned distance in metres from points (N, 2) to a polyline (K, 2), K >= 1."""
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    if len(p) == 1:
        return np.linalg.norm(q - p[0], axis=1)
    if len(q) * (len(p) - 1) <= 400_000:
        a, d = p[:-1], np.diff(p, axis=0)
        L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        rel = q[:, None, :] - a[None]
        t = np.clip(np.einsum("nki,ki->nk", rel, d) / L2, 0.0, 1.0)
        diff = rel - t[..., None] * d
        return np.sqrt(np.min(np.einsum("nki,nki->nk", diff, diff), axis=1))
    if len(p) > 24:
        # long polylines: nearest point of a 5 cm resampling (error < 2.5 cm at the line,
        # < 1 mm beyond 1.5 m), via a KD-tree
        from scipy.spatial import cKDTree

        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        n = np.maximum(1, np.ceil(seg / 0.05).astype(int))
        t = np.concatenate([np.arange(k) / k for k in n])
        i = np.repeat(np.arange(len(seg)), n)
        dense = np.vstack([p[i] + t[:, None] * (p[i + 1] - p[i]), p[-1:]])
        return cKDTree(dense).query(q, workers=-1)[0]
    best = np.full(len(q), np.inf)
    for a, b in zip(p[:-1], p[1:], strict=True):
        d = b - a
        L2 = float(d @ d)
        t = np.zeros(len(q)) if L2 < 1e-18 else np.clip(((q - a) @ d) / L2, 0.0, 1.0)
        diff = q - (a + t[:, None] * d)
        np.minimum(best, np.einsum("ij,ij->i", diff, diff), out=best)
    return np.sqrt(best)


def region_contains(region: Region, xy_m: np.ndarray) -> np.ndarray:
    """(N,) bool: points (N, 2) lie inside the region."""
    q = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(region.center_xy_m, dtype=np.float64)
    if region.shape == "rect":
        cy, sy = np.cos(region.yaw_rad), np.sin(region.yaw_rad)
        d = q - c
        lx = d[:, 0] * cy + d[:, 1] * sy
        ly = -d[:, 0] * sy + d[:, 1] * cy
        hx, hy = region.size_xy_m[0] / 2.0, region.size_xy_m[1] / 2.0
        return (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
    if region.shape == "disc":
        return np.linalg.norm(q - c, axis=1) <= region.radius_m
    if region.shape == "strip":
        return distance_to_polyline(np.asarray(region.path_xy_m), q) <= region.width_m / 2.0
    raise ConfigError(f"unknown region shape {region.shape!r}; valid: rect, disc, strip")


@dataclass(frozen=True)
class TerrainSample:
    """Terrain evaluated at N points.

    Attributes:
        z_bare_m: (N,) ground height without snow, metres.
        z_m: (N,) ground height including snow, metres.
        offset_m: (N,) region height offset (curbs), metres.
        material: (N,) int index into ``MATERIAL_NAMES``.
        snow_depth_m: (N,) snow depth, metres.
        snow: (N,) bool, the point is labelled snow.
    """

    z_bare_m: np.ndarray
    z_m: np.ndarray
    offset_m: np.ndarray
    material: np.ndarray
    snow_depth_m: np.ndarray
    snow: np.ndarray


class TerrainField:
    """Callable terrain of a scene; precomputes the snow threshold over the extent.

    Example:
        >>> import numpy as np
        >>> from virtr.world.scene import TerrainSpec
        >>> tf = TerrainField(TerrainSpec(base_z_m=1.0, roughness_m=0.0), (0, 0, 10, 10))
        >>> float(tf.height(np.array([[5.0, 5.0]]))[0])
        1.0
    """

    _SNOW_RAMP = 0.12

    def __init__(self, spec: TerrainSpec, extent_xy_m: tuple[float, float, float, float]):
        self.spec = spec
        self._default_mat = _check_material(spec.default_material)
        self._region_mats = [
            None if r.material is None else _check_material(r.material) for r in spec.regions
        ]
        s = spec.snow
        if not 0.0 <= s.fraction <= 1.0 or s.depth_m < 0:
            raise ConfigError(
                f"snow fraction must be in [0, 1] and depth >= 0, got {s.fraction}, {s.depth_m}"
            )
        self._snow_thr = np.inf
        if s.fraction > 0 and s.depth_m >= 0:
            x0, y0, x1, y1 = extent_xy_m
            gx, gy = np.meshgrid(np.linspace(x0, x1, 160), np.linspace(y0, y1, 160))
            n = self._snow_noise(np.stack([gx.ravel(), gy.ravel()], axis=1))
            self._snow_thr = (
                -np.inf if s.fraction >= 1.0 else float(np.quantile(n, 1.0 - s.fraction))
            )

    def _snow_noise(self, xy: np.ndarray) -> np.ndarray:
        s = self.spec.snow
        return fbm2(xy, seed=s.seed + 9001, scale_m=s.scale_m, octaves=3)

    def evaluate(self, xy_m: np.ndarray) -> TerrainSample:
        """Evaluate the terrain at points (N, 2); see :class:`TerrainSample`."""
        sp = self.spec
        q = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        z = sp.base_z_m + sp.grade_xy[0] * q[:, 0] + sp.grade_xy[1] * q[:, 1]
        for bx, by, sig, amp in sp.bumps:
            d2 = (q[:, 0] - bx) ** 2 + (q[:, 1] - by) ** 2
            z = z + amp * np.exp(-0.5 * d2 / (sig * sig))
        if sp.roughness_m > 0:
            z = z + sp.roughness_m * fbm2(q, sp.seed + 31, sp.roughness_scale_m, octaves=3)
        offset = np.full(len(q), float(sp.default_offset_m))
        mat = np.full(len(q), self._default_mat, dtype=np.int64)
        for r, m in zip(sp.regions, self._region_mats, strict=True):
            inside = region_contains(r, q)
            if r.offset_m is not None:
                offset[inside] = r.offset_m
            if m is not None:
                mat[inside] = m
        z_bare = z + offset
        depth = np.zeros(len(q))
        snow = np.zeros(len(q), dtype=bool)
        if np.isfinite(self._snow_thr) or self._snow_thr == -np.inf:
            if self._snow_thr == -np.inf:
                ramp = np.ones(len(q))
            else:
                n = self._snow_noise(q)
                ramp = np.clip((n - self._snow_thr) / self._SNOW_RAMP, 0.0, 1.0)
            depth = sp.snow.depth_m * ramp
            snow = ramp > 0.1
        return TerrainSample(z_bare, z_bare + depth, offset, mat, depth, snow)

    def height(self, xy_m: np.ndarray, snow: bool = True) -> np.ndarray:
        """(N,) ground height in metres at points (N, 2), with or without snow."""
        t = self.evaluate(xy_m)
        return t.z_m if snow else t.z_bare_m

    def colors(self, xy_m: np.ndarray, sample: TerrainSample) -> np.ndarray:
        """(N, 3) float RGB (0..255) of the ground at points (N, 2) with multi-scale texture.

        Each material has a base colour with coarse (metres) and fine brightness noise and a
        per-channel tint, then its own detail (:data:`_DETAIL`): per-vertex speckle (aggregate,
        blades, stones), cracks, patches and stains, so that photos of the ground carry
        high-contrast texture at every scale from one vertex spacing to tens of metres.
        """
        q = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        seed = self.spec.seed
        out = np.zeros((len(q), 3))
        fine = fbm2(q, seed + 101, 1.4, octaves=3)
        for k, name in enumerate(MATERIAL_NAMES):
            sel = sample.material == k
            if not np.any(sel):
                continue
            m = MATERIALS[name]
            p = q[sel]
            coarse = fbm2(p, seed + 211 + k, m.coarse_scale_m, octaves=4)
            bright = 1.0 + m.coarse * coarse + m.fine * fine[sel]
            rgb = np.asarray(m.rgb, dtype=np.float64)[None, :] * bright[:, None]
            for ch in range(3):
                rgb[:, ch] += m.tint * fbm2(p, seed + 307 + 11 * ch + k, 3.0, octaves=2)
            rgb = _DETAIL[name](p, rgb, seed * 131 + 503 + 37 * k)
            if m.slab_m > 0:
                f = np.abs(((p / m.slab_m) + 0.5) % 1.0 - 0.5) * m.slab_m
                seam = np.min(f, axis=1) < 0.06
                rgb[seam] *= 0.8
            out[sel] = rgb
        depth = sample.snow_depth_m
        if np.any(depth > 0):
            w = np.clip(depth / max(self.spec.snow.depth_m, 1e-9), 0.0, 1.0)[:, None]
            grain = speckle(q, seed + 409)
            snow_rgb = SNOW_RGB[None, :] * (1.0 + 0.04 * fine[:, None] - 0.10 * grain[:, None])
            snow_rgb = snow_rgb - 12.0 * np.clip(fbm2(q, seed + 401, 4.0, 3), 0, 1)[:, None]
            snow_rgb = snow_rgb - 30.0 * ridges(q, seed + 419, 3.0, 0.05)[:, None]
            out = (1.0 - w) * out + w * snow_rgb
        return np.clip(out, 0.0, 255.0)


def _jitter(p: np.ndarray, rgb: np.ndarray, sd: int, amp: float) -> np.ndarray:
    """Per-vertex per-channel colour jitter of +-amp (0..255 units)."""
    for ch in range(3):
        rgb[:, ch] += amp * (2.0 * speckle(p, sd + 7 * ch) - 1.0)
    return rgb


def _asphalt(p: np.ndarray, rgb: np.ndarray, sd: int) -> np.ndarray:
    s, s2 = speckle(p, sd), speckle(p, sd + 1)
    b = 1.0 + 1.0 * (s - 0.5) + 0.35 * fbm2(p, sd + 2, 1.2, 3)  # aggregate
    b = np.where(s2 > 0.93, b * 1.45, b)  # light stones
    b = np.where(s2 < 0.05, b * 0.62, b)  # voids
    b *= 1.0 - 0.38 * smoothstep(0.22, 0.34, fbm2(p, sd + 3, 4.5, 3))  # tar / sealed patches
    crack = ridges(p, sd + 4, 6.0, 0.035) * smoothstep(-0.2, 0.1, fbm2(p, sd + 5, 4.0, 2))
    b *= 1.0 - 0.55 * crack
    oil = smoothstep(0.38, 0.62, fbm2(p, sd + 6, 1.6, 2))  # oil stains and drips
    oil *= smoothstep(0.0, 0.3, fbm2(p, sd + 8, 9.0, 2))
    b *= 1.0 - 0.45 * oil
    # tyre marks: streaks along x and along y, in patches
    tx = fbm2(p * np.array([0.12, 1.8]), sd + 9, 1.0, 2)
    ty = fbm2(p * np.array([1.8, 0.12]), sd + 10, 1.0, 2)
    b *= 1.0 - 0.22 * smoothstep(0.25, 0.5, np.maximum(tx, ty))
    rgb = rgb * b[:, None]
    rgb[:, 0] += 10.0 * oil  # brownish stains
    return _jitter(p, rgb, sd + 11, 3.0)


def _grass(p: np.ndarray, rgb: np.ndarray, sd: int) -> np.ndarray:
    s, s2 = speckle(p, sd), speckle(p, sd + 1)
    b = 1.0 + 0.8 * (s - 0.5) + 0.35 * fbm2(p, sd + 2, 1.2, 3)  # blades and tufts
    b = np.where(s2 < 0.10, b * 0.55, b)  # dark gaps between tufts
    b *= 1.0 - 0.3 * smoothstep(0.3, 0.5, fbm2(p, sd + 3, 2.2, 2))  # lush dark clumps
    rgb = rgb * b[:, None]
    dry = smoothstep(0.15, 0.45, fbm2(p, sd + 4, 7.0, 3))  # dry / worn patches
    straw = np.array([[158.0, 146.0, 92.0]]) * (0.8 + 0.4 * s)[:, None]
    rgb = rgb + (straw - rgb) * (0.75 * dry)[:, None]
    light = s2 > 0.9  # sunlit yellowish blades
    rgb[light] += np.array([38.0, 32.0, 6.0])
    return _jitter(p, rgb, sd + 11, 9.0)


def _gravel(p: np.ndarray, rgb: np.ndarray, sd: int) -> np.ndarray:
    s, s2 = speckle(p, sd), speckle(p, sd + 1)
    b = 1.0 + 0.7 * (s - 0.5) + 0.2 * fbm2(p, sd + 2, 1.2, 2)
    b = np.where(s2 > 0.85, b * 1.35, b)  # pale stones
    b = np.where(s2 < 0.10, b * 0.6, b)  # shadows between stones
    b *= 1.0 - 0.3 * smoothstep(0.25, 0.5, fbm2(p, sd + 3, 3.0, 2))  # damp / compacted ruts
    rgb = rgb * b[:, None]
    return _jitter(p, rgb, sd + 11, 14.0)


def _concrete(p: np.ndarray, rgb: np.ndarray, sd: int) -> np.ndarray:
    slab = np.floor(p / 1.5 + 0.5).astype(np.int64)
    b = 0.92 + 0.16 * hash_uniform(slab[:, 0], slab[:, 1], sd + 12)  # per-slab tone
    s = speckle(p, sd)
    b = b + 0.22 * (s - 0.5) + 0.08 * fbm2(p, sd + 2, 0.7, 2)
    b *= 1.0 - 0.3 * smoothstep(0.3, 0.55, fbm2(p, sd + 3, 2.0, 2))  # stains
    b *= 1.0 - 0.45 * ridges(p, sd + 4, 5.0, 0.03)  # cracks
    rgb = rgb * b[:, None]
    return _jitter(p, rgb, sd + 11, 4.0)


def _dirt(p: np.ndarray, rgb: np.ndarray, sd: int) -> np.ndarray:
    s, s2 = speckle(p, sd), speckle(p, sd + 1)
    b = 1.0 + 0.6 * (s - 0.5) + 0.22 * fbm2(p, sd + 2, 1.0, 2)
    b = np.where(s2 > 0.9, b * 1.3, b)  # pebbles
    b *= 1.0 - 0.35 * smoothstep(0.2, 0.45, fbm2(p, sd + 3, 3.5, 3))  # moist patches
    b *= 1.0 - 0.4 * ridges(p, sd + 4, 4.0, 0.04)  # drying cracks
    rgb = rgb * b[:, None]
    return _jitter(p, rgb, sd + 11, 10.0)


_DETAIL = {
    "grass": _grass,
    "asphalt": _asphalt,
    "concrete": _concrete,
    "gravel": _gravel,
    "dirt": _dirt,
}
"""Per-material fine detail: (points (N, 2), base RGB (N, 3), seed) -> RGB (N, 3)."""
