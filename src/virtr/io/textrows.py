"""Numeric text tables (CSV or whitespace, ``#`` comments) and TUM trajectory rows.

The readers of teach paths (:mod:`virtr.teach.pathfile`) and of trajectories to evaluate
(:mod:`virtr.evaluate.trajectory_io`) share this parsing and add their own checks on top.
Errors name the file and the line.

Example:
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "t.txt"
    >>> _ = f.write_text("# stamp x y z qx qy qz qw\\n0.5 1 2 3 0 0 0 1\\n")
    >>> stamps_ns, T, lines = read_tum_rows(f)
    >>> int(stamps_ns[0]), T[0, :3, 3].tolist(), lines
    (500000000, [1.0, 2.0, 3.0], [2])
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.errors import DataError

TUM_FIELDS = "stamp_s tx ty tz qx qy qz qw"
"""The columns of a TUM trajectory line."""


def read_rows(path: str | os.PathLike[str]) -> list[tuple[int, list[str]]]:
    """(1-based line number, fields) of the non-empty, non-comment lines; commas or whitespace.

    Raises:
        DataError: the file cannot be read as text.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read {p}: {exc}; give a readable text file") from None
    out = []
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if s and not s.startswith("#"):
            out.append((i, [f for f in s.replace(",", " ").split() if f]))
    return out


def numbers(path: Path, line: int, fields: Sequence[str], n: int, what: str) -> np.ndarray:
    """(n,) float64 values of one row, which must hold exactly ``n`` finite numbers.

    Raises:
        DataError: another count, a non-numeric field, or NaN/inf (names the line).
    """
    if len(fields) != n:
        raise DataError(f"{path} line {line}: expected {n} numbers ({what}), got {len(fields)}")
    try:
        v = np.array([float(f) for f in fields])
    except ValueError:
        raise DataError(f"{path} line {line}: non-numeric value in {fields}") from None
    if not np.all(np.isfinite(v)):
        raise DataError(f"{path} line {line}: NaN or inf value; fix or drop the row")
    return v


def parse_stamp_ns(path: Path, line: int, field: str, scale_digits: int) -> int:
    """Exact integer ns of a decimal string in units of 10^-scale_digits s (0: ns, 9: s).

    Raises:
        DataError: not a number (names the line).
    """
    try:
        if scale_digits == 0:
            return int(field) if field.lstrip("-").isdigit() else int(round(float(field)))
        whole, _, frac = field.partition(".")
        if "e" in field.lower() or not (whole.lstrip("-") or "0").isdigit():
            return int(round(float(field) * 10**scale_digits))
        ns = int(whole or "0") * 10**scale_digits
        frac_ns = int((frac + "0" * scale_digits)[:scale_digits] or "0")
        return ns - frac_ns if field.startswith("-") else ns + frac_ns
    except ValueError:
        raise DataError(f"{path} line {line}: bad timestamp {field!r}") from None


def read_tum_rows(
    path: str | os.PathLike[str], quaternion_tol: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Every pose of a TUM file (``stamp_s tx ty tz qx qy qz qw``), in file order.

    Stamps are parsed from their decimal text exactly; quaternions are normalised. The caller
    checks the order of the stamps and the number of poses.

    Returns:
        (N,) int64 stamps in ns, (N, 4, 4) float64 poses, and the (N,) line numbers.

    Raises:
        DataError: unreadable file, a row without 8 numbers, NaN/inf, or a quaternion whose norm
            is not 1 to ``quaternion_tol`` (names the line).
    """
    p = Path(path)
    stamps, values, lines = [], [], []
    for line, fields in read_rows(p):
        v = numbers(p, line, fields, 8, TUM_FIELDS)
        norm = float(np.linalg.norm(v[4:]))
        if abs(norm - 1.0) > quaternion_tol:
            raise DataError(
                f"{p} line {line}: quaternion norm {norm:.4f} is not 1; the file is corrupt or "
                "not in TUM order (qx qy qz qw last)"
            )
        stamps.append(parse_stamp_ns(p, line, fields[0], 9))
        values.append(v)
        lines.append(line)
    v = np.array(values).reshape(-1, 8)
    T = se3.from_rt(se3.matrix_from_quat_wxyz(v[:, [7, 4, 5, 6]]), v[:, 1:4])
    return np.array(stamps, dtype=np.int64), T.reshape(-1, 4, 4), lines
