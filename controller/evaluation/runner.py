"""The population evaluation on Ray: every phantom's closed-loop scan a Ray task, results written as they finish.

A local Ray on this machine by default (one task per core, or ``workers``); ``address`` points it at a running
cluster instead (``ray start --head`` on one machine, ``ray start --address=HEAD:6379`` on the others; then
``--address HEAD:6379``) and nothing else changes: each task scans in a temporary folder on its node and sends
back its result and the scan's small files, which the driver writes.

``OUT/`` after a run::

    population.json                 the request (count, seed) and the sampler's documentation
    phantoms/NAME/result.json       one phantom's scored result (sonospine.population-result/1), written as it ends
    phantoms/NAME/report.json ...   its scan's report, curvature.json and images
    summary.json, table.md          the agreement statistics (controller.evaluation.statistics)
    bland_altman.png, measured_vs_true.png

A rerun with the same ``OUT`` resumes: phantoms whose ``result.json`` holds the same spec are not scanned again
(a larger ``count`` with the same seed extends the run, because phantom *i* does not depend on the count).
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from controller.evaluation import population as population_module
from controller.evaluation.errors import ClusterUnreachable, EvaluationError, PopulationRequestError
from controller.evaluation.phantom_scan import ScanSettings, evaluate_member, scan_files
from controller.evaluation.population import PopulationPhantom, check_request, sample_population
from controller.evaluation.summary import PopulationReport, summarise_results, write_report

RESULT_FILE = "result.json"


@dataclass(frozen=True)
class PopulationRequest:
    count: int
    seed: int
    out: Path
    address: str | None = None  # None: a local Ray on this machine
    workers: int | None = None  # local Ray only: parallel scans (default: the machine's cores)
    scan: ScanSettings = field(default_factory=ScanSettings)

    def __post_init__(self) -> None:
        check_request(self.count, self.seed)
        if self.workers is not None and not 1 <= self.workers <= 512:
            raise PopulationRequestError(f"workers={self.workers} is not allowed; use 1–512 parallel scans")
        if self.address is not None and self.workers is not None:
            raise PopulationRequestError("workers applies to the local Ray only; a cluster (address) has its own")


def check_address(address: str, timeout_s: float = 3.0) -> None:
    """Refuse a Ray address that does not answer, before Ray's own (minutes-long) connection retries."""
    if address == "auto":
        return
    parsed = urlparse(address if "://" in address else f"ray://{address}")
    if parsed.hostname is None or parsed.port is None:
        raise PopulationRequestError(f"address={address!r} is not a Ray address; use HOST:PORT, e.g. 10.0.0.5:6379")
    try:
        with socket.create_connection((parsed.hostname, parsed.port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ClusterUnreachable(
            f"the Ray cluster at {address} does not answer ({exc.strerror or exc}); start it with "
            "`ray start --head` there, or leave out --address to run on a local Ray"
        ) from None


def _done_result(folder: Path, member: PopulationPhantom) -> dict[str, Any] | None:
    path = folder / RESULT_FILE
    if not path.is_file():
        return None
    try:
        result: dict[str, Any] = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None  # torn by a kill mid-write of an older version: scan again
    return result if result.get("spec") == member.spec else None


def _scan_task(spec: dict[str, Any], index: int, pattern: str, settings: dict[str, Any]) -> tuple[dict, dict]:
    """What one Ray task runs: the phantom's scan in a temporary folder of its node."""
    member = PopulationPhantom(index, pattern, spec)
    if settings.get("niceness"):
        os.nice(int(settings["niceness"]))  # the worker process runs only scan tasks
    with tempfile.TemporaryDirectory(prefix=f"sonospine-{member.name}-") as tmp:
        result = evaluate_member(member, Path(tmp), ScanSettings(**settings))
        return result, scan_files(Path(tmp))


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _store(out: Path, result: dict[str, Any], files: dict[str, bytes]) -> None:
    folder = out / "phantoms" / result["phantom"]
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        _write_atomic(folder / name, data)
    _write_atomic(folder / RESULT_FILE, (json.dumps(result, indent=2) + "\n").encode())  # last: marks it done


RAY_START_TRIES = 6


def _init_ray(request: PopulationRequest) -> Any:
    import ray

    env = {"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}}
    if request.address is not None:
        ray.init(address=request.address, runtime_env=env, log_to_driver=False)
        return ray
    # Ray waits a fixed 30 s for its local node to register; on a loaded machine that is not always enough.
    for attempt in range(1, RAY_START_TRIES + 1):
        try:
            ray.init(
                num_cpus=request.workers or os.cpu_count() or 1,
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=256 * 1024 * 1024,
                runtime_env=env,
            )
            return ray
        except Exception as exc:
            ray.shutdown()
            if "timed out during startup" not in str(exc) or attempt == RAY_START_TRIES:
                raise EvaluationError(
                    f"the local Ray did not start ({type(exc).__name__}: {exc}); tried {attempt} time(s)"
                ) from exc
    raise AssertionError("unreachable")  # pragma: no cover


def run_population(
    request: PopulationRequest,
    on_progress: Callable[[int, int, dict[str, Any] | None], None] | None = None,
) -> PopulationReport:
    """Scan every phantom not yet done, write each result as it ends, then the summary, table and plots.

    ``on_progress(done, total, result)`` is called once with the phantoms already done (``result`` None) and then
    after each scan."""
    out = request.out
    if request.address is not None:
        check_address(request.address)  # before anything is written or started
    members = sample_population(request.count, request.seed)
    out.mkdir(parents=True, exist_ok=True)
    (out / "population.json").write_text(
        json.dumps(
            {
                "count": request.count,
                "seed": request.seed,
                "address": request.address,
                "scan": asdict(request.scan),
                "sampler": population_module.__doc__,
            },
            indent=2,
        )
        + "\n"
    )
    results: dict[str, dict[str, Any]] = {}
    pending = []
    for member in members:
        done = _done_result(out / "phantoms" / member.name, member)
        if done is not None:
            results[member.name] = done
        else:
            pending.append(member)
    if on_progress is not None:
        on_progress(len(results), len(members), None)
    if pending:
        ray = _init_ray(request)
        try:
            task = ray.remote(num_cpus=1, max_retries=1)(_scan_task)
            settings = asdict(request.scan)
            waiting = [task.remote(m.spec, m.index, m.pattern, settings) for m in pending]
            while waiting:
                ready, waiting = ray.wait(waiting, num_returns=1)
                result, files = ray.get(ready[0])
                _store(out, result, files)
                results[result["phantom"]] = result
                if on_progress is not None:
                    on_progress(len(results), len(members), result)
        finally:
            ray.shutdown()
    ordered = [results[m.name] for m in members]
    report = summarise_results(ordered)
    write_report(out, report, ordered)
    return report
