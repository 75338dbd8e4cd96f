"""``SITE/site.json``: the site's geo origin (WGS84) that defines its map frame (local ENU)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from virtr.core.errors import DataError

SITE_FILE = "site.json"


def site_geo_origin(site_dir: str | os.PathLike[str]) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m) of ``SITE/site.json``'s geo origin.

    Raises:
        DataError: no site.json, or no valid geo_origin in it (the message says how to fix it).
    """
    p = Path(site_dir) / SITE_FILE
    try:
        g = json.loads(p.read_text())["geo_origin"]
        return float(g["lat_deg"]), float(g["lon_deg"]), float(g.get("alt_m", 0.0))
    except FileNotFoundError:
        raise DataError(
            f"{p} is missing: georeferenced input needs the site's geo origin; create the site "
            "with `virtr world` or `virtr reconstruct`, or write site.json with "
            '{"geo_origin": {"lat_deg": .., "lon_deg": .., "alt_m": ..}}'
        ) from None
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{p} has no valid geo_origin ({exc}); fix or regenerate it") from None


def site_geo_origin_or_none(site_dir: str | os.PathLike[str]) -> tuple[float, float, float] | None:
    """The geo origin, or None when the site has no site.json (a bad one still raises)."""
    return site_geo_origin(site_dir) if (Path(site_dir) / SITE_FILE).is_file() else None
