"""The install-time warm-up compiles every cached numba kernel of the control tick, so a first scan's worker
starts from the cache instead of compiling for ~50 s past its start-up limit."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from controller import warmup

ROOT = Path(__file__).resolve().parents[2]


def test_the_kernel_modules_are_every_module_with_a_cached_kernel() -> None:
    found = set()
    for path in (ROOT / "controller").rglob("*.py"):
        if re.search(r"^@numba\.njit\(cache=True\)", path.read_text(), re.MULTILINE):
            found.add(".".join(path.relative_to(ROOT).with_suffix("").parts))
    assert found == set(warmup.KERNEL_MODULES)


@pytest.mark.slow
def test_a_cold_warm_up_compiles_every_kernel(tmp_path: Path) -> None:
    """With an empty cache (``NUMBA_CACHE_DIR``, so the checkout's own cache is not used), in a fresh process:
    every kernel, also those only called from other kernels, ends with a compiled signature."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    run = subprocess.run(
        [sys.executable, "-m", "controller.warmup", "--json"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout[run.stdout.index("{") :])
    names = {k["name"] for k in report["kernels"]}
    assert len(names) >= 20 and {m.rsplit(".", 1)[0] for m in names} >= set(warmup.KERNEL_MODULES)
    assert [k["name"] for k in report["kernels"] if k["signatures"] == 0] == []
    assert any((tmp_path / "numba").rglob("*.nbi")), "compiled into the cache"


def test_warm_up_leaves_every_kernel_compiled_or_cached_and_the_cache_ready() -> None:
    report = warmup.warm_up()
    assert report.missing == []
    by_name = {k.name: k for k in report.kernels}
    # The ones the worker calls from Python are in memory after the warm-up, compiled or loaded from the cache.
    for entry in (
        "controller.tasks.outer_loop.outer_loop",
        "controller.dynamics.arm_model.tip_terms",
        "controller.qp.assemble._assemble_kernel",
        "controller.safety.filter._filter_kernel",
        "controller.robots.sim.soft_contact._soft_contact",
        "controller.robots.sim.ft_sensor._compensate",
        "controller.guidance.surface._grid_frame",
        "controller.guidance.surface._frame_from_normal",
    ):
        assert by_name[entry].signatures >= 1, entry
    assert all(k.cached for k in report.kernels)
    assert warmup.kernel_cache_ready()


def test_a_cache_elsewhere_is_not_taken_for_ready(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/nonexistent")
    assert not warmup.kernel_cache_ready()
