"""The saveable result type shared by all metrics (like evo's ``Result``).

Every metric returns a frozen dataclass deriving from :class:`Result`. It turns into a
JSON-ready dict (:meth:`Result.to_dict`), is written atomically (:meth:`Result.save`, via
:func:`virtr.io.atomic.write_json`) and read back as the same class (:meth:`Result.load`).
Arrays keep dtype and shape; NaN (a missing value) is written as JSON ``null``.

File layout::

    {"format": "virtr.evaluate.result/1", "kind": "LateralErrorResult", "fields": {...}}

Example:
    >>> import tempfile, pathlib, numpy as np
    >>> from virtr.evaluate.markers import marker_error
    >>> r = marker_error([0.5, 0.4], [[0.6, np.nan]], marker_ids=["m1", "m2"])
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "markers.json"
    >>> _ = r.save(f)
    >>> back = Result.load(f)
    >>> type(back).__name__, round(back.stats.rmse, 6), bool(np.isnan(back.error_m[0, 1]))
    ('MarkerErrorResult', 0.1, True)
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from virtr.core.errors import DataError
from virtr.evaluate.stats import Stats

RESULT_FORMAT = "virtr.evaluate.result/1"

R = TypeVar("R", bound="Result")

_REGISTRY: dict[str, type[Result]] = {}


def _encode(v: Any) -> Any:
    if isinstance(v, Stats):
        return {"__stats__": v.to_dict()}
    if isinstance(v, np.ndarray):
        data: Any
        if v.dtype.kind == "f":
            obj = v.astype(object)
            obj[np.isnan(v)] = None
            data = obj.tolist()
        else:
            data = v.tolist()
        return {"__ndarray__": data, "dtype": v.dtype.str, "shape": list(v.shape)}
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, tuple | list):
        return [_encode(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _encode(x) for k, x in v.items()}
    return v


def _decode(v: Any) -> Any:
    if isinstance(v, dict):
        if "__stats__" in v:
            return Stats.from_dict(v["__stats__"])
        if "__ndarray__" in v:
            dtype = np.dtype(v["dtype"])
            data = v["__ndarray__"]
            if dtype.kind == "f":
                a = np.array(data, dtype=object)
                a = np.where(a == None, np.nan, a)  # noqa: E711 (element-wise None test)
            else:
                a = np.array(data)
            return np.asarray(a, dtype=dtype).reshape(v["shape"])
        return {k: _decode(x) for k, x in v.items()}
    if isinstance(v, list):
        return tuple(_decode(x) for x in v)
    return v


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """Base of all metric results: a frozen dataclass that saves to and loads from JSON.

    Subclasses are frozen dataclasses too; they register themselves by class name, so
    ``Result.load`` returns the class that was saved. Tuple fields come back as tuples, dict
    fields as dicts, arrays as arrays of the saved dtype and shape.

    Example:
        >>> from virtr.evaluate.markers import marker_error
        >>> d = marker_error([0.0], [[0.1]]).to_dict()
        >>> d["format"], d["kind"], round(d["fields"]["stats"]["__stats__"]["rmse"], 6)
        ('virtr.evaluate.result/1', 'MarkerErrorResult', 0.1)
    """

    FORMAT: ClassVar[str] = RESULT_FORMAT

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        _REGISTRY[cls.__name__] = cls

    def to_dict(self) -> dict[str, Any]:
        """``{"format", "kind", "fields"}``, JSON-ready (arrays tagged with dtype and shape)."""
        fields = {f.name: _encode(getattr(self, f.name)) for f in dataclasses.fields(self)}
        return {"format": RESULT_FORMAT, "kind": type(self).__name__, "fields": fields}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_dict` as JSON to ``path`` atomically; returns the path."""
        from virtr.io.atomic import write_json

        return write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls: type[R], data: dict[str, Any]) -> R:
        """Rebuild a result from :meth:`to_dict` output.

        Raises:
            DataError: not a virtr result, an unknown kind, a kind other than ``cls``, or
                fields that do not match the class.
        """
        if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
            raise DataError(
                f"not a virtr evaluation result (expected format {RESULT_FORMAT!r}); "
                "write it with Result.save"
            )
        kind = data.get("kind")
        target = _REGISTRY.get(str(kind))
        if target is None:
            raise DataError(f"unknown result kind {kind!r}; known: {sorted(_REGISTRY)}")
        if not issubclass(target, cls):
            raise DataError(f"the file holds a {kind}, not a {cls.__name__}; load it as {kind}")
        raw = data.get("fields", {})
        names = {f.name for f in dataclasses.fields(target)}
        if set(raw) != names:
            raise DataError(
                f"{kind} fields differ from this version's: missing "
                f"{sorted(names - set(raw))}, unexpected {sorted(set(raw) - names)}"
            )
        return target(**{k: _decode(v) for k, v in raw.items()})  # type: ignore[return-value]

    @classmethod
    def load(cls: type[R], path: str | os.PathLike[str]) -> R:
        """Read a result written by :meth:`save`.

        Raises:
            DataError: the file is missing, not JSON, or not a result of this class.
        """
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DataError(
                f"cannot read result {p}: {exc}; give a file written by save()"
            ) from None
        try:
            return cls.from_dict(data)
        except DataError as exc:
            raise DataError(f"{p}: {exc}") from None
