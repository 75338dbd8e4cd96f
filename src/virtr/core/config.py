"""Base helpers for stage configs: frozen dataclasses that round-trip through JSON."""

from __future__ import annotations

import dataclasses
import enum
from typing import Any, TypeVar

from virtr.core.errors import ConfigError

C = TypeVar("C")


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (nested) config dataclass; tuples become lists."""
    if not dataclasses.is_dataclass(cfg):
        raise ConfigError(f"{type(cfg).__name__} is not a config dataclass")

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {str(k): conv(x) for k, x in v.items()}
        return v

    return conv(cfg)


def replace_checked(cfg: C, **changes: Any) -> C:
    """``dataclasses.replace`` that names the valid fields when an unknown one is given."""
    names = {f.name for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ConfigError(
            f"unknown option(s) {unknown} for {type(cfg).__name__}; valid: {sorted(names)}"
        )
    return dataclasses.replace(cfg, **changes)  # type: ignore[type-var]
