"""``sonospine bench faults``: inject each fault into a running simulated scan and print the stop latencies (JSON).

The numbers of docs/safety.md's "Stop latency by fault" table. One scan runs to half a second into its sweep; each
fault then plays in a forked copy of it (``controller.faults.ScanCheckpoint``). Latencies are on the simulated
clock, so they do not depend on this machine's load; only the wall time does.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from cli.progress import progress_bar
from controller.world.config import DEFAULT_PHANTOM_SPEC

bench = typer.Typer()


@bench.command("faults")
def bench_faults(
    fault: list[str] = typer.Option(
        [], "--fault", help="Only these faults (repeatable); default: every fault of the docs' table."
    ),
    observations: bool = typer.Option(
        False, "--observations", help="Also the faults kept only to measure what happens (no rule stops them)."
    ),
    until: str = typer.Option("ended", help="ended: run each to the end of the scan; stop: just past the STOP."),
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec (sonospine.phantom/1 JSON)."),
    force: float = typer.Option(10.0, help="Target contact force of the scan [N]."),
    sweep_mm: float = typer.Option(20.0, help="Length of the sweep in mm (the faults start 0.5 s into it)."),
    out: Path | None = typer.Option(None, help="Also write the JSON here."),
) -> None:
    """Stop latency (ticks, ms) and reaction of each injected fault, as JSON rows."""
    from controller.faults import FAULTS, OBSERVATIONS, ScanCheckpoint
    from controller.scan.plan import ScanPlan
    from controller.world import WorldConfig
    from controller.world.parts import sim_scan_parts
    from controller.world.sim_world import SimWorld
    from models.phantom import build_phantom, load_spec

    known = {**FAULTS, **OBSERVATIONS}
    names = list(fault) or [*FAULTS, *(OBSERVATIONS if observations else {})]
    unknown = [name for name in names if name not in known]
    if unknown:
        raise typer.BadParameter(f"unknown fault(s) {', '.join(unknown)}; allowed: {', '.join(known)}")
    if until not in ("ended", "stop"):
        raise typer.BadParameter(f"--until={until!r}; allowed: ended, stop")
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory(prefix="sonospine-faults-") as tmp:
        build_phantom(load_spec(phantom)).save(Path(tmp))
        plan = ScanPlan(target_force_n=force, sweep_limit_mm=sweep_mm, imaging="inline")
        checkpoint = ScanCheckpoint(
            plan, lambda: sim_scan_parts(SimWorld(WorldConfig(phantom_dir=Path(tmp), rendering="inline")))
        )
        with progress_bar(
            TextColumn("{task.description:>22}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()
        ) as bar:
            task = bar.add_task("scan to its sweep", total=len(names))
            checkpoint.start()
            for name in names:
                bar.update(task, description=name)
                outcome = checkpoint.run(known[name](), until=until)
                rows.append({**outcome.row(), "stop_detail": outcome.stop_detail, "wall_s": round(outcome.wall_s, 1)})
                bar.advance(task)
        checkpoint.close()
    result = {
        "plan": {"target_force_n": force, "sweep_mm": sweep_mm, "faults_from_s_into_sweep": checkpoint.settle_s},
        "to_sweep_wall_s": round(checkpoint.reach_wall_s, 1),
        "faults": rows,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    text = json.dumps(result, indent=2)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
    typer.echo(text)
