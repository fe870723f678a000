"""``python -m controller.warmup``: compile every cached numba kernel of the control tick once, at install time.

The tick's arithmetic is numba-compiled with ``cache=True``: compiled once, the machine code is kept beside the
sources (``__pycache__``) and later processes load it in milliseconds. On a fresh install nothing is cached, and
the first scan's worker compiled everything in its set-up — about 40 s on a busy 2-core machine, past the
worker's start-up limit, so the first scan aborted (issue 16). ``make install`` runs this module instead, after
``pip install``; a worker then starts from the cache.

The kernels are compiled by driving the same code the worker drives, with the same argument types (numba keys
its cache on them: an array of another layout or a float passed as an int compiles, and caches, a different
specialisation): a few ticks of the simulated board experiment (the simulated robot and its sensors, the arm
model, the outer loop and its task kernels, the QP assembly), the command filter as the scan job calls it, and the
skin-surface frames on and off their grid. ``warm_up`` then checks every ``@numba.njit(cache=True)`` kernel of
``KERNEL_MODULES`` has a compiled signature, and names any that none of these paths reached (a new kernel needs
a line here).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

# Every module that defines an ``@numba.njit(cache=True)`` kernel (tests/controller/test_warmup.py checks the list
# against the sources).
KERNEL_MODULES: tuple[str, ...] = (
    "controller.tasks.kernels",
    "controller.tasks.outer_loop",
    "controller.dynamics.arm_model",
    "controller.safety.filter",
    "controller.qp.assemble",
    "controller.guidance.surface",
    "controller.robots.sim.sim_robot",
    "controller.robots.sim.ft_sensor",
    "controller.robots.sim.soft_contact",
)
BOARD_TICKS = 5


@dataclass(frozen=True)
class KernelStatus:
    name: str  # module.function
    signatures: int  # specialisations compiled or loaded in this process (0 for one only called from kernels)
    cached: bool  # numba's cache on disk has it


@dataclass(frozen=True)
class WarmupReport:
    kernels: tuple[KernelStatus, ...]
    elapsed_s: float

    @property
    def missing(self) -> list[str]:
        return [k.name for k in self.kernels if k.signatures == 0 and not k.cached]


def cached_kernels() -> dict[str, Any]:
    """``module.function`` -> numba dispatcher, for every ``cache=True`` kernel defined in ``KERNEL_MODULES``."""
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher

    kernels: dict[str, Any] = {}
    for module_name in KERNEL_MODULES:
        module = importlib.import_module(module_name)
        for attr, value in vars(module).items():
            if (
                isinstance(value, CPUDispatcher)
                and value.py_func.__module__ == module_name
                and not isinstance(getattr(value, "_cache", None), NullCache)  # cache=True (no public flag)
            ):
                kernels[f"{module_name}.{attr}"] = value
    return kernels


def _board_ticks() -> None:
    """The simulated robot, its F/T sensor and soft contact, the arm model, the outer loop and the QP."""
    from controller.experiments.board import BoardConfig, BoardExperiment

    experiment = BoardExperiment(BoardConfig(reference="step"))
    experiment.start()
    try:
        for _ in range(BOARD_TICKS):
            experiment.step()
        _command_filter(experiment)
    finally:
        experiment.close()


def _command_filter(experiment: Any) -> None:
    """``CommandFilter.apply`` with the arguments the scan job gives it (observation and model state arrays)."""
    from controller.safety import CommandFilter, FilterLimits, SafetyConfig

    limits = FilterLimits.from_safety(
        SafetyConfig(), near_patient=False, ddq_max_rad_s2=(20.0,) * 6, dq_max_rad_s=(1.5,) * 6
    )
    command_filter = CommandFilter(limits, experiment.dt_s)
    obs = experiment.robot.get_observation()
    out = experiment.controller.step(obs, experiment._references_at(experiment.time_s), experiment.dt_s)
    command_filter.apply(
        obs.q_rad, obs.dq_rad_s, out.action.ddq_rad_s2, experiment.model.state.J_world[:3], obs.p_world_probe_m
    )


class _FlatBack:
    """A level skin 0.1 m above the patient frame's origin: enough to exercise the surface kernels."""

    def skin_height_m(self, x_m: Any, y_m: Any) -> Any:
        return np.full(np.shape(np.asarray(x_m, dtype=float)), 0.1)

    def skin_normal(self, x_m: Any, y_m: Any) -> Any:
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        return np.tile(np.array([0.0, 0.0, 1.0]), (x.size, 1))


def _surface_frames() -> None:
    from controller.guidance.surface import SurfaceModel

    surface = SurfaceModel(_FlatBack(), np.eye(4), x_range_m=(-0.01, 0.01), y_range_m=(-0.01, 0.01))
    surface.frame_at(0.0, 0.0)  # on the grid
    surface.frame_at(0.5, 0.5)  # off it: the analytic normal


def _soft_skin() -> None:
    """The soft back's contact, evaluated as ``SimRobot.warm_up_contacts`` does (a scan's robot has one)."""
    from controller.robots.sim.soft_contact import HeightField, SoftSkinContact, face_samples

    nodes = 5
    field = HeightField(
        x0_m=-0.1,
        dx_m=0.05,
        y0_m=-0.1,
        dy_m=0.05,
        z_m=np.zeros((nodes, nodes)),
        normals=np.ascontiguousarray(np.broadcast_to([0.0, 0.0, 1.0], (nodes, nodes, 3))),
    )
    skin = SoftSkinContact(field, np.eye(4), 1.0e4, 100.0, 0.1, face_samples(0.01, 0.04))
    skin.wrench(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))


def _on_disk(kernel: Any) -> bool:
    """Whether numba's cache holds the kernel: a kernel only ever called from other kernels is compiled, and
    cached, when its caller is; a process that loads the caller from the cache never loads it (no signature in
    memory), so its index file is what says it was built. (``_cache_file`` is numba's own, pinned 0.68.)"""
    index = getattr(getattr(getattr(kernel, "_cache", None), "_cache_file", None), "_index_path", None)
    return index is not None and os.path.exists(index)


def warm_up() -> WarmupReport:
    """Compile (or load from the cache) every cached kernel; report what each has, in memory and on disk."""
    t0 = time.perf_counter()
    _board_ticks()
    _surface_frames()
    _soft_skin()
    kernels = tuple(KernelStatus(name, len(k.signatures), _on_disk(k)) for name, k in sorted(cached_kernels().items()))
    return WarmupReport(kernels, time.perf_counter() - t0)


_KERNEL_DEF = re.compile(r"^@numba\.njit\(cache=True\)\s*\ndef (\w+)\(", re.MULTILINE)


def kernel_cache_ready() -> bool:
    """Whether numba's cache holds every kernel of ``KERNEL_MODULES`` at its current source, read from the files
    alone (nothing heavy is imported: the backend asks this before it launches a worker). False when unsure: a
    cache elsewhere (``NUMBA_CACHE_DIR``), a source newer than its index (numba would rebuild), a kernel never built.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    root = Path(__file__).resolve().parent.parent
    for module_name in KERNEL_MODULES:
        source = root.joinpath(*module_name.split(".")).with_suffix(".py")
        try:
            text = source.read_text()
            mtime = source.stat().st_mtime
        except OSError:
            return False
        for match in _KERNEL_DEF.finditer(text):
            line = text.count("\n", 0, match.start()) + 1  # numba names the index by the decorator's line
            index = source.parent / "__pycache__" / f"{source.stem}.{match.group(1)}-{line}.py{_PY}.nbi"
            if not index.is_file() or index.stat().st_mtime < mtime:
                return False
    return True


_PY = f"{sys.version_info.major}{sys.version_info.minor}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controller.warmup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    report = warm_up()
    if args.json:
        print(json.dumps({**asdict(report), "missing": report.missing}, indent=1))
    else:
        print(
            f"numba kernels compiled and cached: {len(report.kernels) - len(report.missing)} of "
            f"{len(report.kernels)} in {report.elapsed_s:.1f} s"
        )
    if report.missing:
        print(
            f"not reached by the warm-up (add them to controller/warmup.py): {', '.join(report.missing)}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
