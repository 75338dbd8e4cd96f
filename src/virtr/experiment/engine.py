"""Where an experiment's stages and repeats run: the engine interface and its jobs.

An experiment is a list of :class:`Job` batches (the world stage of every preset, then the
reconstruction, ..., then all repeats). An :class:`Engine` runs a batch and calls
``done(job, outcome)`` in the driver as each job finishes, so the driver alone writes the
experiment's records. Two engines implement it:

- ``local`` (:mod:`virtr.experiment.local_engine`, the default): stages in this process,
  repeats in a pool of worker processes on this machine, which share the site folder;
- ``ray`` (:mod:`virtr.experiment.ray_engine`, extra ``virtr[cluster]``): every job is a Ray
  task on a local Ray instance or a cluster; a worker gets the site's files by content hash and
  returns what it wrote, which the driver writes into the site (no shared filesystem).

A job's function is ``fn(site, *args) -> figures`` (a JSON-able dict); a repeat's writes the run
folder ``SITE/runs/<route>/<run-id>`` and appends the run to the route's pose graph. With the
same seeds both engines give the same files (see ``tests/experiment/test_engine_ray.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from virtr.core.errors import ConfigError

ENGINES = ("local", "ray")
"""Engine names (``virtr experiment --engine``)."""


@dataclass(frozen=True)
class Job:
    """One stage of one site, or one repeat.

    Attributes:
        key: what it is, e.g. ``"world"`` or ``"virtr/repeat-001"`` (the key in
            ``experiment.json``).
        site: the site folder on the driver.
        fn: ``fn(site, *args) -> dict`` (module-level, so it can be sent to a worker).
        args: the arguments after ``site`` (picklable).
        route: for a repeat, the route it repeats; None for a stage.
        run_id: for a repeat, its run id (``repeat-NNN``); None for a stage.
        distance_m: the distance the job is expected to drive (a repeat: the route), m.
        reads: run folders (``<route>/<run-id>``, under the site's ``runs/``) a stage reads;
            an engine whose workers do not share the driver's folder ships them with the site
            (a site's runs are otherwise the driver's alone).
    """

    key: str
    site: Path
    fn: Callable[..., dict]
    args: tuple = ()
    route: str | None = None
    run_id: str | None = None
    distance_m: float = 0.0
    reads: tuple[str, ...] = ()

    @property
    def is_repeat(self) -> bool:
        """A repeat (its outputs are a run folder and graph rows), not a stage."""
        return self.run_id is not None


@dataclass(frozen=True)
class Outcome:
    """How a job ended: ``figures`` when it succeeded, else ``error`` (type: message)."""

    figures: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    wall_s: float = 0.0
    """Seconds from the job's start (on its worker) to its end."""

    @property
    def ok(self) -> bool:
        """The job succeeded."""
        return self.error is None


Done = Callable[[Job, Outcome], None]
"""Called in the driver, once per job, as it finishes (in completion order)."""


class Engine(Protocol):
    """Runs batches of independent jobs (module docstring)."""

    name: str

    def run(self, jobs: Sequence[Job], done: Done) -> None:
        """Run every job; ``done`` for each as it ends. Ctrl-C cancels what is still running."""

    def close(self) -> None:
        """Release workers (and a local Ray instance this engine started)."""


def make_engine(name: str = "local", workers: int = 2, address: str | None = None) -> Engine:
    """The engine called ``name``; ``workers``: the local pool's size; ``address``: Ray's.

    Raises:
        ConfigError: an unknown engine, an address without Ray, or Ray not installed.
    """
    if name == "local":
        if address is not None:
            raise ConfigError("--ray-address needs --engine ray")
        from virtr.experiment.local_engine import LocalEngine

        return LocalEngine(workers)
    if name == "ray":
        from virtr.experiment.ray_engine import RayEngine

        return RayEngine(address=address)
    raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {name!r}")


class StageProgress:
    """Done / total, km driven and an ETA for one batch, as a text line.

    Args:
        jobs: the batch (its repeats' ``distance_m`` give the km).
    """

    def __init__(self, jobs: Sequence[Job]) -> None:
        self.total = len(jobs)
        self.done = 0
        self.km_total = sum(j.distance_m for j in jobs) / 1e3
        self.km_done = 0.0
        self._t0 = time.monotonic()

    def advance(self, job: Job, outcome: Outcome) -> None:
        """Count a finished job (the distance it drove when it says, else its expected one)."""
        self.done += 1
        self.km_done += float(outcome.figures.get("distance_driven_m", job.distance_m)) / 1e3

    def detail(self) -> str:
        """``"0.04/0.08 km, ETA 0:35"`` (no km for stages; ETA once something finished)."""
        parts = []
        if self.km_total > 0:
            parts.append(f"{self.km_done:.2f}/{self.km_total:.2f} km")
        if 0 < self.done < self.total:
            left_s = (time.monotonic() - self._t0) / self.done * (self.total - self.done)
            parts.append(f"ETA {int(left_s // 60)}:{int(left_s % 60):02d}")
        return ", ".join(parts)
