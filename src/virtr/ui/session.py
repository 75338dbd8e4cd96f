"""One interactive teach session: the pilot's commands, the physics, the recording, saving.

Transport-free: the server feeds page messages to :meth:`TeachSession.handle`, calls
:meth:`TeachSession.tick` at ``DriveConfig.physics_rate_hz`` and streams :meth:`state`; what
the session has to tell the page collects in an outbox (:meth:`drain`). Per tick:

1. the dead man zeroes a command older than ``command_timeout_s``; the command is slew-limited;
2. unless the recording is paused (the robot is then frozen), MuJoCo advances one period;
3. every ``1 / record_rate_hz`` the pose is appended to the recording (20 Hz);
4. every ``1 / probe_rate_hz`` the slope / clearance / coverage warnings and the tyre ruler
   are refreshed.

A saved route goes through :func:`virtr.teach.traversability.check_poses` (blocked: refused
unless ``force``) and is written like the waypoint pilot's: ``SITE/routes/<name>/
teach_path.csv`` (+ ``.json``), ``virtual_ruler.csv`` and ``tyre_ruler.csv`` with marks, and
``summary.json``. When the page goes away mid-teach the recording is kept in memory and as
``SITE/routes/<name>/draft_teach_path.csv``, which :meth:`resume_draft` reloads.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.errors import InputError, SimulationError, VirtrError
from virtr.ui.config import DriveConfig
from virtr.ui.probe import TerrainProbe, rear_right_tyre_edge_base_m, tyre_ruler
from virtr.ui.protocol import Command, Ping, ProtocolError, Record, Reset, Save, parse_message
from virtr.ui.recorder import IDLE, PAUSED, RECORDING, Recorder
from virtr.world.model import Heightfield

DRAFT_FILE = "draft_teach_path.csv"


def default_start_pose(site_dir: Path, hf: Heightfield) -> tuple[float, float, float]:
    """(x m, y m, yaw rad): the twin's default route start, else the grid centre heading +x."""
    from virtr.teach.pilot import truth_meta

    if (site_dir / "truth" / "world.json").is_file():
        route = np.asarray(truth_meta(site_dir).get("default_route_xy_m", []), float)
        route = route.reshape(-1, 2)
        if len(route) >= 2:
            far = np.flatnonzero(np.linalg.norm(route - route[0], axis=1) > 0.5)
            d = route[far[0] if len(far) else 1] - route[0]
            return float(route[0, 0]), float(route[0, 1]), float(np.arctan2(d[1], d[0]))
    e = hf.extent_xy_m
    return float((e[0] + e[2]) / 2), float((e[1] + e[3]) / 2), 0.0


class TeachSession:
    """Pilot the MuJoCo Warthog over a reconstruction and record routes (module recipe).

    Args:
        site_dir: the site folder (routes are written under ``SITE/routes``).
        heightfield, coverage: the RECONSTRUCTION's grids (``SITE/recon/heightfield.npz``).
        route_name: default name of the route (and of its draft).
        marks: (ids (M,), xy (M, 2)) ground marks, or None.
        config: rates, limits, traversability.
        start_pose: (x m, y m, yaw rad) of the robot; None: :func:`default_start_pose`.
    """

    def __init__(
        self,
        site_dir: str | os.PathLike[str],
        heightfield: Heightfield,
        coverage: np.ndarray | None,
        route_name: str,
        marks: tuple[np.ndarray, np.ndarray] | None = None,
        config: DriveConfig | None = None,
        start_pose: tuple[float, float, float] | None = None,
        recon_backend: str = "unknown",
    ) -> None:
        from virtr.sim.physics import WarthogSim
        from virtr.teach.pilot import route_dir

        self.site = Path(site_dir)
        self.config = cfg = config or DriveConfig()
        route_dir(self.site, route_name)  # validates the name
        self.route_name = route_name
        self.hf, self.coverage, self.marks = heightfield, coverage, marks
        self.recon_backend = recon_backend
        self.sim = WarthogSim(heightfield, seed=cfg.seed)
        n_sub = cfg.dt_s / self.sim.config.timestep_s
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise InputError(
                f"1 / physics_rate_hz = {cfg.dt_s} s is not a whole number of MuJoCo steps "
                f"({self.sim.config.timestep_s} s); use e.g. 100 or 50 Hz"
            )
        self.start_pose = start_pose or default_start_pose(self.site, heightfield)
        self.sim.reset(*self.start_pose)
        self.probe = TerrainProbe(heightfield, coverage, cfg.traversability)
        self._tyre = rear_right_tyre_edge_base_m(self.sim.params)
        self.recorder = Recorder(cfg.max_samples)
        self.ticks = 0
        self._target = (0.0, 0.0)
        self._cmd = (0.0, 0.0)
        self._last_cmd_tick = -(10**9)
        self._outbox: list[dict] = []
        self._probe: dict = {}
        self._ruler: dict | None = None
        self._draft_key: tuple | None = None
        self.refresh_probe()

    # ---------------------------------------------------------------------------- messages

    def handle(self, text: str | bytes, max_bytes: int = 4096) -> None:
        """Act on one page message; a bad one only puts an ``error`` in the outbox."""
        try:
            msg = parse_message(text, max_bytes)
            if isinstance(msg, Command):
                self._target = (
                    msg.v * self.config.max_speed_mps,
                    msg.w * self.config.max_omega_radps,
                )
                self._last_cmd_tick = self.ticks
            elif isinstance(msg, Record):
                self.record(msg.action, msg.route)
            elif isinstance(msg, Save):
                self.save(msg.route, msg.force, msg.overwrite)
            elif isinstance(msg, Reset):
                self.reset_robot()
            elif isinstance(msg, Ping):
                self._outbox.append({"type": "pong", "t": msg.t})
        except ProtocolError as exc:
            self.error(str(exc), "bad_message")
        except VirtrError as exc:
            self.error(str(exc), "refused")

    def error(self, message: str, code: str) -> None:
        """Queue an ``error`` for the page."""
        self._outbox.append({"type": "error", "code": code, "message": message})

    def event(self, message: str) -> None:
        """Queue an informative ``event`` for the page."""
        self._outbox.append({"type": "event", "message": message})

    def drain(self) -> list[dict]:
        """Take every queued message for the page."""
        out, self._outbox = self._outbox, []
        return out

    # ---------------------------------------------------------------------------- physics

    def tick(self) -> None:
        """Advance one physics period (module recipe)."""
        cfg = self.config
        if (self.ticks - self._last_cmd_tick) * cfg.dt_s > cfg.command_timeout_s:
            self._target = (0.0, 0.0)
        dv = cfg.max_accel_mps2 * cfg.dt_s
        dw = cfg.max_alpha_radps2 * cfg.dt_s
        v = self._cmd[0] + float(np.clip(self._target[0] - self._cmd[0], -dv, dv))
        w = self._cmd[1] + float(np.clip(self._target[1] - self._cmd[1], -dw, dw))
        self.ticks += 1
        if self.recorder.state == PAUSED:
            self._cmd = (0.0, 0.0)
            return
        self._cmd = (v, w)
        try:
            self.sim.step(v, w, cfg.dt_s)
        except SimulationError as exc:
            self._recover(str(exc))
            return
        record_now = self.ticks % cfg.every(cfg.record_rate_hz) == 0
        if record_now and self.recorder.state == RECORDING:  # noqa: SIM102
            if not self.recorder.add(self.sim.T_map_base):
                self.recorder.pause()
                self.error("the recording is full (max_samples); save it", "full")
        if self.ticks % cfg.every(cfg.probe_rate_hz) == 0:
            self.refresh_probe()

    def _recover(self, why: str) -> None:
        """After a physics failure: back on the last recorded pose (or the start), paused."""
        if self.recorder.state == RECORDING:
            self.recorder.pause()
        P = self.recorder.poses()
        self._cmd = self._target = (0.0, 0.0)
        self._place(P[-1] if len(P) else None)
        self.error(f"{why}; the robot was put back on the last recorded pose", "simulation")

    def _place(self, T_map_base: np.ndarray | None) -> None:
        if T_map_base is None:
            self.sim.reset(*self.start_pose)
        else:
            self.sim.reset(float(T_map_base[0, 3]), float(T_map_base[1, 3]),
                           float(se3.yaw_of(T_map_base)))  # fmt: skip
        self._cmd = (0.0, 0.0)
        self.refresh_probe()

    def refresh_probe(self) -> None:
        """Recompute the HUD warnings and the tyre ruler at the current pose."""
        T = self.sim.T_map_base
        self._probe = self.probe.at(T[:2, 3], float(se3.yaw_of(T)))
        self._ruler = None
        if self.marks is not None:
            self._ruler = tyre_ruler(T, self.marks[1], self.marks[0], self.config.ruler_range_m,
                                     self._tyre)  # fmt: skip

    def reset_robot(self) -> None:
        """Put the robot back on the start pose (refused while a recording holds samples)."""
        if self.recorder.state != IDLE:
            raise InputError("cannot reset while a recording is kept; save or discard it first")
        self._place(None)
        self.event("robot back on the start pose")

    # -------------------------------------------------------------------------- recording

    def record(self, action: str, route: str | None = None) -> None:
        """start | pause | resume | undo | discard (see :class:`virtr.ui.recorder.Recorder`)."""
        rec = self.recorder
        if action == "start":
            if route is not None:
                self.route_name = route
            rec.start(self.sim.T_map_base)
        elif action == "pause":
            rec.pause()
        elif action == "resume":
            rec.resume()
        elif action == "undo":
            self._place(rec.undo())
        elif action == "discard":
            rec.discard()
        self._outbox.append(self.path_message())

    def path_message(self) -> dict:
        """The recorded route for the page: xyz every 0.2 s (metres) and the segment sizes."""
        every = max(1, int(round(self.config.record_rate_hz / 5)))
        return {
            "type": "path",
            "route": self.route_name,
            "xyz": np.round(self.recorder.positions_m(every), 3).tolist(),
            "segments": self.recorder.segment_sizes,
        }

    def state(self) -> dict:
        """The robot and HUD figures, as streamed to the page."""
        T = self.sim.T_map_base
        v, w = self.sim.body_twist
        q = se3.quat_wxyz_from_matrix(T[:3, :3])
        return {
            "type": "state",
            "t": round(self.sim.time_s, 3),
            "xyz": np.round(T[:3, 3], 4).tolist(),
            "quat_wxyz": np.round(q, 5).tolist(),
            "yaw_rad": round(float(se3.yaw_of(T)), 4),
            "v_mps": round(v, 3),
            "w_radps": round(w, 3),
            "cmd": [round(self._cmd[0], 3), round(self._cmd[1], 3)],
            "rec": self.recorder.state,
            "route": self.route_name,
            "samples": self.recorder.num_samples,
            "segments": len(self.recorder.segment_sizes),
            "distance_m": round(self.recorder.distance_m, 2),
            **self._probe,
            "ruler": self._ruler,
        }

    # ----------------------------------------------------------------------------- saving

    def draft_path(self, route: str | None = None) -> Path:
        """``SITE/routes/<route>/draft_teach_path.csv``."""
        from virtr.teach.pilot import route_dir

        return route_dir(self.site, route or self.route_name) / DRAFT_FILE

    def disconnect(self) -> Path | None:
        """The page went away: stop, pause, and keep the recording as a draft (its path)."""
        self._target = self._cmd = (0.0, 0.0)
        if self.recorder.state == RECORDING:
            self.recorder.pause()
        key = (self.route_name, tuple(self.recorder.segment_sizes))
        if self.recorder.num_samples < 2 or key == self._draft_key:
            return None  # nothing, or nothing new since the last draft
        self._draft_key = key
        from virtr.teach.pathfile import write_teach_path

        tp = self.recorder.teach_path(self.config.record_rate_hz)
        prov = {"created_by": "virtr.ui (draft: the page disconnected mid-teach)",
                "segments": self.recorder.segment_sizes, "saved_unix_s": time.time()}  # fmt: skip
        return write_teach_path(self.draft_path(), tp, site=self.site.name, provenance=prov)

    def resume_draft(self, route: str | None = None) -> bool:
        """Reload ``route``'s draft (paused, robot on its last pose); False when there is none."""
        from virtr.teach.pathfile import read_teach_path

        p = self.draft_path(route)
        if not p.is_file():
            return False
        if self.recorder.state != IDLE:
            raise InputError("cannot load a draft over a recording; save or discard it first")
        tp = read_teach_path(p)
        self.route_name = route or self.route_name
        self.recorder.load(tp.T_map_base)
        self._place(tp.T_map_base[-1])
        self.event(f"draft of '{self.route_name}' reloaded: {len(tp.stamps_ns)} samples, paused")
        self._outbox.append(self.path_message())
        return True

    def save(self, route: str, force: bool = False, overwrite: bool = False) -> dict:
        """Check and write the recording as route ``route``; returns the ``saved`` message.

        Raises:
            InputError: too short, the route exists (and not ``overwrite``), or the path fails
                the traversability check (and not ``force``); nothing is written.
        """
        from virtr.ui.saving import write_route

        cfg = self.config
        if self.recorder.num_samples < cfg.min_save_samples:
            raise InputError(f"the recording holds {self.recorder.num_samples} samples; drive "
                             f"at least {cfg.min_save_samples} before saving")  # fmt: skip
        if self.recorder.state == RECORDING:
            self.recorder.pause()
        tp = self.recorder.teach_path(cfg.record_rate_hz)
        draft = self.draft_path()
        msg = write_route(self.site, route, tp, self.hf, self.coverage, self.marks, cfg,
                          force=force, overwrite=overwrite, tyre_base_m=self._tyre,
                          extra={"segments": self.recorder.segment_sizes,
                                 "recon_backend": self.recon_backend})  # fmt: skip
        if draft.is_file():
            draft.unlink()
        self.recorder.discard()
        self._outbox += [msg, self.path_message()]
        return msg
