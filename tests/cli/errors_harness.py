"""The harness of the table-driven error sweeps (tests/cli/test_errors_*.py).

Each case runs one command line through the real CLI (``virtr.cli.main.main`` in-process) and
checks what a hostile new user would: the exit code, one line on stderr that names the fix
(never a traceback), that the site's files are byte-identical before and after (a SHA-256
snapshot of every file) and that it refused within 5 s.

The tiny site is built once per test process (module-level cache): the teach tests' coarse
parking world with its truth-DSM reconstruction (tests/teach/sites.py, ~2 s), a 20 m route
``south`` taught and mapped through the CLI, and (once evaluate asks) one repeat run written
with the repeat recorder from the teach path itself (a real ``virtr repeat`` costs ~20 s).
"""

from __future__ import annotations

import hashlib
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "teach"))

from sites import build_site  # noqa: E402

from virtr.cli.main import main  # noqa: E402

MAX_REFUSAL_S = 5.0
"""No case may take longer than this before it refuses (issue 16)."""

ROUTE = "south"
"""The route of the sites: 20 m along the south side of the parking lot."""


@dataclass(frozen=True)
class Case:
    """One command line and what it must do.

    ``argv`` may hold the placeholders {site} (the shared site), {tmp} (a fresh empty folder
    for this case), {file} (an existing regular file), {scans} (a folder of 6 real LiDAR
    scans), {corrupt} (a copy of the site whose graph.sqlite has a corrupt page).
    """

    id: str
    argv: tuple[str, ...]
    code: int = 2
    """Expected exit code."""
    fix: tuple[str, ...] = ()
    """Substrings the message must hold (the option or command that fixes it)."""
    never: tuple[str, ...] = ()
    """Substrings the message must not hold (a misleading hint that was fixed)."""
    out: tuple[str, ...] = ()
    """Substrings stdout must hold (for the cases that succeed)."""
    creates: tuple[str, ...] = ()
    """Paths (with placeholders) that must exist afterwards; all others under {tmp} must not."""
    setup: Callable[[Path], None] | None = None
    """Prepares {tmp} before the run (e.g. a user's file in an output folder)."""
    damage: tuple[str, bytes] | None = None
    """(file relative to the site, new bytes): the case runs on a copy of the site, {copy},
    whose file was replaced so (b"" empties it); the copy must stay as damaged."""
    slow_ok: bool = False
    """A case that does the real work (not a refusal): the 5 s bound does not apply."""


@dataclass
class Places:
    """The folders the placeholders stand for."""

    site: Path
    file: Path
    scans: Path
    corrupt: Path | None = None
    extra: dict[str, Path] = field(default_factory=dict)


def read_only_below(monkeypatch, root: Path | str = "") -> None:
    """Make every folder under ``root`` (default: every folder) read as not writable to the
    CLI's writability checks (tests run as root, which no real read-only folder stops)."""
    import virtr.cli.common as common

    below = str(root)
    monkeypatch.setattr(common, "_is_writable_dir", lambda p: not str(p).startswith(below))


def snapshot(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (relative path -> hex digest).

    SQLite's side files of a reader (``-shm``, and an empty ``-wal``) are left out: opening a
    WAL database read-only creates them, and they hold no data.
    """
    out = {}
    for p in sorted(folder.rglob("*")):
        if not p.is_file():
            continue
        if p.name.endswith("-shm") or (p.name.endswith("-wal") and p.stat().st_size == 0):
            continue
        out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def run_case(case: Case, places: Places, tmp: Path, capsys) -> tuple[str, str]:
    """Run ``case`` and assert its bars; returns (stdout, stderr)."""
    tmp.mkdir(parents=True, exist_ok=True)
    if case.setup is not None:
        case.setup(tmp)
    copy = tmp / "copy" / "site"
    if case.damage is not None:
        shutil.copytree(places.site, copy, symlinks=True)
        (copy / case.damage[0]).write_bytes(case.damage[1])
    subs = {
        "{site}": str(places.site),
        "{tmp}": str(tmp),
        "{file}": str(places.file),
        "{scans}": str(places.scans),
        "{corrupt}": str(places.corrupt),
        "{route}": ROUTE,
        "{copy}": str(copy),
        **{"{" + k + "}": str(v) for k, v in places.extra.items()},
    }

    def sub(a: str) -> str:
        for k, v in subs.items():
            a = a.replace(k, v)
        return a

    argv = [sub(a) for a in case.argv]
    watched = [places.site] + ([copy] if case.damage is not None else [])
    for key, folder in (("{scans}", places.scans), ("{corrupt}", places.corrupt)):
        if folder is not None and any(key in a for a in case.argv):
            watched.append(folder)
    before = {str(w): snapshot(w) for w in watched}
    tmp_before = _tree(tmp)
    file_before = places.file.read_bytes()
    capsys.readouterr()
    t0 = time.perf_counter()
    code = main(argv)
    seconds = time.perf_counter() - t0
    out, err = capsys.readouterr()
    where = f"{case.id}: virtr {' '.join(argv)}\nstdout: {out}\nstderr: {err}"
    assert code == case.code, where
    assert "Traceback" not in err and "Traceback" not in out, where
    if case.code != 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, where
        assert lines[0].startswith("virtr"), where
        assert "internal error" not in lines[0], where
    for s in case.fix:
        assert s in err, f"{where}\nmissing in the message: {s!r}"
    for s in case.never:
        assert s not in err, f"{where}\nmisleading: {s!r}"
    for s in case.out:
        assert s in out, f"{where}\nmissing on stdout: {s!r}"
    for w in watched:
        assert snapshot(w) == before[str(w)], f"{where}\n{w} changed"
    assert places.file.read_bytes() == file_before, where
    if not case.slow_ok:
        assert seconds < MAX_REFUSAL_S, f"{where}\ntook {seconds:.1f} s"
    made = [sub(c) for c in case.creates]
    for m in made:
        assert Path(m).exists(), f"{where}\n{m} was not made"
    if not made:  # a refusal leaves the case's folder as it was (no empty folder behind)
        assert _tree(tmp) == tmp_before, f"{where}\n{tmp} changed"
    return out, err


def _tree(folder: Path) -> dict[str, str]:
    """Every file's SHA-256 and every folder (as "dir") under ``folder``."""
    out = snapshot(folder)
    out.update({str(p.relative_to(folder)): "dir" for p in folder.rglob("*") if p.is_dir()})
    return out


# ---------------------------------------------------------------------------------------------
# the sites, built once per test process
# ---------------------------------------------------------------------------------------------

_CACHE: dict[str, Places] = {}


def _teach_and_map(site: Path) -> None:
    wp = site.parent / "wp.csv"
    wp.write_text("x,y\n-30,-33\n-10,-33\n")
    assert main(["teach", "--site", str(site), "--route", ROUTE, "--waypoints", str(wp)]) == 0
    assert main(["map", "--site", str(site), "--route", ROUTE, "--voxel", "0.9"]) == 0


def _scans(root: Path) -> Path:
    from shared_data import SHARED_DATA

    scans = root / "scans"
    scans.mkdir()
    for f in sorted((SHARED_DATA / "lidar" / "balm_realworld").glob("full*.pcd"))[:6]:
        (scans / f.name).symlink_to(f)
    return scans


def _corrupt_copy(site: Path, root: Path) -> Path:
    """A copy of the site whose graph.sqlite has 10 pages overwritten in its middle."""
    bad = root / "corrupt" / "site"
    shutil.copytree(site, bad, symlinks=True)
    db = bad / "routes" / ROUTE / "graph.sqlite"
    b = bytearray(db.read_bytes())
    mid = (len(b) // 4096 // 2) * 4096
    b[mid : mid + 10 * 4096] = b"\xab" * (10 * 4096)
    db.write_bytes(bytes(b))
    return bad


def _fake_run(site: Path) -> None:
    """One completed repeat run of ROUTE that drives the teach path exactly (its own estimate
    and its truth), written with the repeat recorder."""
    from virtr.repeat.record import RunLog, write_run
    from virtr.teach.pathfile import read_teach_path

    teach = read_teach_path(site / "routes" / ROUTE / "teach_path.csv")
    T = np.asarray(teach.T_map_base)[::4]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(T[:, :2, 3], axis=0), axis=1))])
    log = RunLog()
    for k in range(len(T)):
        log.append(
            stamp_ns=k * 200_000_000,
            trunk_id=int(s[k] / 0.3),
            T_vertex_base_est=np.eye(4),
            T_map_base_est=T[k],
            T_odom_base_est=T[k],
            status=0,
            accepted=True,
            matched_ratio=0.8,
            min_eigenvalue=0.1,
            odometry_ok=True,
            cmd=(1.0, 0.0),
            lateral_error_est_m=0.0,
            arc_length_m=float(s[k]),
            t_estimator_s=0.01,
            t_control_s=0.002,
            sigma_lateral_m=0.05,
            strain_map=np.zeros(5),
            T_world_base_true=T[k],
        )
    summary = {
        "route": ROUTE,
        "completed": True,
        "stop_reason": "",
        "localized_fraction": 1.0,
        "map_source": "recon",
    }
    write_run(site, ROUTE, "repeat-001", log, {}, summary)


def places(tmp_path_factory, with_run: bool = False) -> Places:
    """The shared site (taught and mapped; with one run once any caller asked ``with_run``),
    a regular file, a folder of 6 real scans and a corrupt copy of the site (made before the
    run, so its route has no runs)."""
    if "plain" not in _CACHE:
        root = tmp_path_factory.mktemp("errors")
        site = build_site(root / "site")
        _teach_and_map(site)
        f = root / "a_file.txt"
        f.write_text("a user's file\n")
        _CACHE["plain"] = Places(site, f, _scans(root), _corrupt_copy(site, root))
    p = _CACHE["plain"]
    if with_run and not (p.site / "runs" / ROUTE / "repeat-001").is_dir():
        _fake_run(p.site)
    return p
