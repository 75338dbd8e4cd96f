"""Named, measured error presets of the ``model`` backend (``--error-preset``).

Each preset is a :class:`~virtr.reconstruct.model_config.ModelBackendConfig` whose error
parameters come from a measured reconstruction, and cites the run that measured it
(:data:`PRESET_SOURCES`, also written into ``recon.json``):

- ``ideal``: the model backend's historical defaults (5 cm normal noise, 5 cm smooth drift, no
  scale error, holes or floaters): a reconstruction better than any measured one, kept as the
  default of ``virtr reconstruct --backend model`` so existing sweeps keep their meaning.
  Measured itself, not fitted: 3.4 cm median / 8.4 cm p90 cloud-to-truth on ``parking``.
- ``photogrammetry``: virtr's own SfM + MVS on the twin's realistic drone survey
  (``virtr survey --realism drone``, density 0.05) as virtr reconstructs it now (OPENCV lens
  model, principal point freed with the focal length, barometer offset against the take-off
  altitude, GLS under the drifting GNSS bias), fitted against the truth by
  ``benchmarks/fit_recon_error_model.py``. Surface noise per class (roads 0.8 cm, the ground's
  5 m tiles 4.8 cm, cars 7 cm, walls 9 cm), a smooth drift (6 cm vertical over a 134 m
  wavelength, 18 cm horizontal on walls, car sides and curbs), no significant scale, holes
  per class (the MVS keeps 38 % of the walls, 15 % of the trees, 10 % of the roofs, 65 % of
  the cars) and 0.7 % floaters. The map's common offset (the GNSS bias' 0.38 m) is taken off
  first: a rigid offset moves map and taught path alike.
- ``photogrammetry-simple-radial``: the same survey and pipeline with a one-term lens model
  and the principal point held (virtr's SfM before 2026-12-25, COLMAP's default camera): the
  map bends into a 20 cm bowl (textureless ground 28 cm, roads 2.7 cm, drift 0.27 m / 72 m);
  what a pipeline that under-models a drone lens delivers, and the map of the README's
  imperfect-map figures measured before then.
- ``nerf``: nerfacto through the ``nerfstudio`` backend. No GPU run has been measured (no GPU
  was lent to the task that made the preset); its surface noise, floaters and offsets are
  fitted to the CPU run of ``benchmarks/bench_nerfstudio_cpu.py`` (2000 iterations of the
  small ``CPU_SMOKE`` nerfacto, docs/nerfstudio.md), and its drift and scale are the
  photogrammetry preset's (nerfstudio trains on virtr's SfM poses, so it inherits their
  georegistration). A GPU nerfacto at 30000 iterations will be sharper: remeasure then.

Example:
    >>> error_preset("photogrammetry").preset
    'photogrammetry'
    >>> cfg = error_preset("photogrammetry", noise_sigma_m=0.02)
    >>> cfg.noise_sigma_m, cfg.noise_by_class_m, cfg.preset_overrides
    (0.02, (), ('noise_sigma_m',))
    >>> error_preset("ideal") == error_preset("ideal")
    True
"""

from __future__ import annotations

import dataclasses

from virtr.core.errors import ConfigError
from virtr.reconstruct.model_config import ModelBackendConfig

PHOTOGRAMMETRY_RUN = (
    "2026-12-25: SfM + MVS of the realistic parking survey (parking seed 0, realism drone "
    "seed 0, density 0.05): the SfM of commit f72144f (OPENCV lens model, principal point "
    "freed in the final bundle adjustment: `python benchmarks/bench_realistic_survey.py "
    "--site /work/sites/rsurvey_pp --mvs`, 281/290 photos, focal -0.11 % vs the truth, "
    "vertical scale -0.20 %) and the MVS of commit 2cd93ac (pairs rectified parallel to their "
    "baseline, so the forward passes' walls are matched; depth tolerance 0.5 %; `python "
    "benchmarks/bench_realistic_survey.py --site /work/sites/rsurvey_t1 --reuse --mvs`): "
    "delivered cloud 3.1 cm median / 8.1 cm p90 from the truth, route completeness 100 %; "
    "then `python benchmarks/fit_recon_error_model.py --site /work/sites/rsurvey_t1 --align "
    "offset` (2 M of 7.2 M points; the cameras' mean offset from the truth, (+0.27, +0.27, "
    "-0.02) m, taken off: 2.8 cm median / 6.1 cm p90; noise and holes from this aligned fit, "
    "where the earlier fits took them from the unaligned one): noise 0.9 cm (road 0.8, curb "
    "3.4, marking 3.4, pole 6.8, car 7.2, building 9.1, vegetation 11.1 cm; ground 0.8 cm "
    "within its 5 m tiles, whose offsets scatter 4.8 cm robust std, 5.9 cm plain std: "
    "modelled as 4.8 cm noise on it); drift, on the roads' 5 m tiles: vertical amplitude "
    "0.061 m, wavelength 134 m, horizontal (walls, car sides, curbs) 0.18 m; scale +0.03 %; "
    "floaters 0.7 % at 0.32-1.25 m; holes per class of the surface two survey cameras saw: "
    "road 0.5 %, curb 1 %, marking 4.5 %, ground 24 %, car 35 %, building 71 % (walls 62 %, "
    "the walls 2-4 m high 33 %, roofs 90 %: 2-18 m under a 20 m nadir flight), vegetation "
    "85 %, pole 91 %; mean hole radius within 30 m of the route 5.7 m. The model with this "
    "preset on that site: 2.3 cm median / 8.6 cm p90 (`virtr reconstruct --backend model "
    "--error-preset photogrammetry`). The MVS before the "
    "new rectification (commit f72144f's, the same SfM) kept 3.5 % of the walls (the "
    "forward passes' pairs gave no depth): building holes 96 %, pole 95 %, trees not "
    "modelled, noise building 1.2 cm on the roofs left. Before the lens model (SIMPLE_RADIAL, "
    "principal point held; 2026-12-16, commit 56a4eb3) the same survey gave 13.7 cm / 34 cm, "
    "a 0.27 m / 72 m drift and a 28 cm ground scatter: that preset is the `photogrammetry` "
    "of the README's figures measured before 2026-12-25"
)
"""The run the ``photogrammetry`` preset was fitted from (command, date, figures)."""

SIMPLE_RADIAL_RUN = (
    "the `photogrammetry` preset until 2026-12-25. 2026-12-16: SfM + MVS of the realistic "
    "parking survey (parking seed 0, realism drone seed 0, density 0.05; `python "
    "benchmarks/bench_realistic_survey.py --mvs --site /tmp/bench_full_after`, 18:07-18:39 "
    "UTC, SfM of commit 56a4eb3, SIMPLE_RADIAL lens model with the principal point held: "
    "281/290 photos, focal -0.16 % vs the truth), re-georegistered as virtr's "
    "georegistration now does it (commits 4b207b4, 6ffe707: barometer offset 12.00 m taken "
    "off against the take-off altitude, GLS Sim(3) under the drifting GNSS bias, scale "
    "-0.77 %; the MVS cloud mapped by the same similarity) into /tmp/maps_site_v2; "
    "`bench_realistic_survey.py --site /tmp/maps_site_v2 --reuse --mvs`: delivered cloud "
    "13.7 cm median / 34 cm p90 from the truth, route completeness 99.7 %; then (20:15 UTC)"
    " `python benchmarks/fit_recon_error_model.py --site /tmp/maps_site_v2` (2 M of 8.46 M "
    "points, the map as delivered, no alignment): noise 3.2 cm (road 2.7, ground 3.3, "
    "marking 6.0, building 7.9, curb 9.5, car 11.8, pole 16.3 cm); drift, on the roads' 5 m"
    " tiles (`--drift-class road`): vertical amplitude 0.27 m (tile medians' std 8.5 cm), "
    "wavelength 72 m, horizontal (walls) 0.39 m; the textureless 'ground' class errs apart:"
    " its tiles sit 19 cm low with a 28 cm std (modelled as 28 cm noise on it; over all "
    "surfaces the tile field's amplitude is 0.85 m); scale -0.06 %; floaters 1.0 % at "
    "0.31-0.87 m; holes per class of the surface two survey cameras saw: road 0.8 %, curb "
    "0.3 %, marking 5 %, ground 27 %, car 38 %, pole 96 %, building 97 % (the MVS keeps "
    "almost nothing above 4 m: roofs 2-18 m under a 20 m nadir flight), mean hole radius "
    "within 30 m of the route 5.7 m. The model with this preset on that site (20:35 UTC): "
    "9.3 cm median / 36.8 cm p90, route completeness 97.7 % (refitted: road drift 0.21 m / "
    "66 m, road noise 2.9 cm, car 11.6 cm, scale -0.06 %)"
)
"""The run the ``photogrammetry-simple-radial`` preset was fitted from: virtr's SfM + MVS of the
same survey with a one-term lens model (COLMAP's default SIMPLE_RADIAL, which cannot take the
drone lens' k2) and the principal point held, the pipeline before 2026-12-25."""

NERF_RUN = (
    "docs/nerfstudio.md, 2026-12-13: `python benchmarks/bench_nerfstudio_cpu.py --ns-bin "
    "/work/nsvenv/bin --iterations 2000` (coarse parking, 44 photos at 640 x 360, CPU_SMOKE "
    "nerfacto on 2 shared CPU cores): cloud median 0.35 m, p90 1.6 m, 55 % of the points "
    "farther than 0.3 m, route ground completeness 7 % (600 iterations with the SfM box: "
    "0.49 m / 3.6 m, 11 %). Fitted as |N(0, 0.29 m)| surface noise with 53 % floaters "
    "0.5-2.05 m off the surface (median 0.35 m, p90 1.60 m, 55 % beyond 0.3 m). Not "
    "measured: a GPU nerfacto (none was lent), the NeRF's own drift and scale (taken from "
    "the photogrammetry preset), its holes (none modelled: at 0.29 m noise the route "
    "completeness of the model falls by itself)"
)
"""The run the ``nerf`` preset was derived from, and what was not measured."""

IDEAL_RUN = (
    "the model backend's defaults before presets existed (README, Reconstruction): "
    "`virtr reconstruct --backend model` on parking measured 3.4 cm median / 8.4 cm p90 "
    "cloud-to-truth, 100 % ground completeness along the route"
)
"""Where the ``ideal`` preset comes from."""

_PHOTOGRAMMETRY_NOISE = (
    ("road", 0.008),
    ("ground", 0.048),
    ("curb", 0.034),
    ("marking", 0.034),
    ("pole", 0.068),
    ("car", 0.072),
    ("building", 0.091),
    ("vegetation", 0.111),
)

_PHOTOGRAMMETRY_DRIFT: dict[str, float] = {
    "drift_amplitude_m": 0.061,
    "drift_horizontal_ratio": 2.9,
    "drift_wavelength_m": 134.0,
    "scale_error": 0.0,
}
"""The photogrammetry map's smooth drift and scale (shared by the ``nerf`` preset)."""

_SIMPLE_RADIAL_NOISE = (
    ("road", 0.027),
    ("ground", 0.28),
    ("marking", 0.060),
    ("building", 0.079),
    ("curb", 0.095),
    ("car", 0.118),
    ("pole", 0.163),
)

ERROR_PRESETS: dict[str, ModelBackendConfig] = {
    "ideal": ModelBackendConfig(preset="ideal"),
    "photogrammetry": ModelBackendConfig(
        preset="photogrammetry",
        noise_sigma_m=0.009,
        noise_by_class_m=_PHOTOGRAMMETRY_NOISE,
        **_PHOTOGRAMMETRY_DRIFT,
        hole_fraction=0.0,
        hole_fraction_by_class=(
            ("road", 0.005),
            ("curb", 0.01),
            ("marking", 0.045),
            ("ground", 0.24),
            ("car", 0.35),
            ("building", 0.71),
            ("vegetation", 0.85),
            ("pole", 0.91),
        ),
        hole_radius_m=5.7,
        floater_fraction=0.007,
        floater_offset_m=(0.32, 1.25),
    ),
    "photogrammetry-simple-radial": ModelBackendConfig(
        preset="photogrammetry-simple-radial",
        noise_sigma_m=0.032,
        noise_by_class_m=_SIMPLE_RADIAL_NOISE,
        drift_amplitude_m=0.27,
        drift_horizontal_ratio=1.4,
        drift_wavelength_m=72.0,
        scale_error=-0.0006,
        hole_fraction=0.0,
        hole_fraction_by_class=(
            ("road", 0.008),
            ("marking", 0.05),
            ("ground", 0.27),
            ("car", 0.38),
            ("pole", 0.956),
            ("building", 0.967),
        ),
        hole_radius_m=5.7,
        floater_fraction=0.010,
        floater_offset_m=(0.31, 0.87),
    ),
    "nerf": ModelBackendConfig(
        preset="nerf",
        noise_sigma_m=0.29,
        **_PHOTOGRAMMETRY_DRIFT,  # nerfstudio trains on virtr's SfM poses
        floater_fraction=0.53,
        floater_offset_m=(0.5, 2.05),
    ),
}
"""The named presets (immutable configs); use :func:`error_preset` to get one with overrides."""

PRESET_SOURCES: dict[str, str] = {
    "ideal": IDEAL_RUN,
    "photogrammetry": PHOTOGRAMMETRY_RUN,
    "photogrammetry-simple-radial": SIMPLE_RADIAL_RUN,
    "nerf": NERF_RUN,
}
"""The measurement behind each preset (recorded in recon.json)."""

_BOOKKEEPING = ("preset", "preset_overrides")


def error_preset(name: str, **overrides: object) -> ModelBackendConfig:
    """The preset ``name`` with the given fields replaced (``None`` values are ignored, so CLI
    options left unset keep the preset's values); the overridden fields are recorded in
    ``preset_overrides``. An explicit ``noise_sigma_m`` replaces the per-class noise too,
    and an explicit ``hole_fraction`` the per-class holes, unless those are given as well.

    Raises:
        ConfigError: unknown preset or field, or an invalid resulting config.
    """
    if name not in ERROR_PRESETS:
        raise ConfigError(
            f"unknown error preset {name!r}; choose one of {', '.join(ERROR_PRESETS)}"
        )
    given = {k: v for k, v in overrides.items() if v is not None}
    fields = {f.name for f in dataclasses.fields(ModelBackendConfig)} - set(_BOOKKEEPING)
    unknown = sorted(set(given) - fields)
    if unknown:
        raise ConfigError(f"unknown model backend field(s) {unknown}; valid: {sorted(fields)}")
    if "noise_sigma_m" in given:
        given.setdefault("noise_by_class_m", ())
    if "hole_fraction" in given:
        given.setdefault("hole_fraction_by_class", ())
    base = ERROR_PRESETS[name]
    changed = tuple(sorted(k for k, v in overrides.items() if v is not None))
    return dataclasses.replace(base, **given, preset_overrides=changed)


def preset_record(config: ModelBackendConfig) -> dict:
    """What recon.json records of the preset: its name, the fields given over it and the run
    that measured it."""
    return {
        "name": config.preset,
        "overrides": list(config.preset_overrides),
        "source": PRESET_SOURCES.get(config.preset, "custom parameters (no preset)"),
    }
