"""``sonospine demo``: the README's main job — the paper's board experiment on both references."""

from __future__ import annotations

from pathlib import Path

import typer

from backend.cli.app import app


@app.command()
def demo(out: Path = typer.Option(Path("out/demo"), help="Folder for the figures and metrics.")) -> None:
    """Run the board experiment (sine and step references, μ = 0.1) and say where its figures are."""
    from backend.cli.sim import run_board

    lines = []
    for reference in ("sine", "step"):
        result = run_board(reference, 0.1, None, "normal", out / f"board-{reference}")
        m = result["metrics"]
        assert isinstance(m, dict)
        lines.append(
            f"  {reference}: max force error {1e3 * m['force_error_contact_max_n']:.2f} mN (contact witness), "
            f"position RMS {m['position_rms_mm']:.4f} mm, QP failures {m['qp_failures']}\n"
            f"    figure:  {result['figure']}\n    metrics: {result['metrics_file']}"
        )
    typer.echo("Board experiment (paper Section IV-A) done:\n" + "\n".join(lines))
