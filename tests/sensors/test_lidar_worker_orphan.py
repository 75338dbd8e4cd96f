"""A LiDAR worker whose parent is killed ends itself (no process left waiting forever)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from virtr.sensors.lidar_worker import LidarWorker
    from virtr.world.model import WorldMesh

    if __name__ == "__main__":
        v = np.array([[-50.0, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]])
        ground = WorldMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32),
                           np.zeros((4, 3), np.uint8), np.ones(2, np.uint8))
        T = np.tile(np.eye(4), (512, 1, 1)); T[:, 2, 3] = 1.0
        worker = LidarWorker(ground, "os1-64-512", seed=0)
        worker.submit(T, 0.0, 0).result()
        print(worker._pool._processes and list(worker._pool._processes)[0], flush=True)
        sys.stdin.read()  # wait to be killed
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is gone for our purpose
        return f.read().split()[2] != "Z"


def test_the_child_ends_when_its_parent_is_killed(tmp_path) -> None:
    script = tmp_path / "parent.py"
    script.write_text(SCRIPT)
    p = subprocess.Popen(
        [sys.executable, str(script)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    child = int(p.stdout.readline())
    assert _alive(child)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=10)
    deadline = time.monotonic() + 10.0
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(child), "the LiDAR worker outlived its killed parent"
