"""The sonospine.demo/1 format: round trip, and bad input refused with a clear error and nothing written."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from controller.impedance.demonstration import (
    DEMO_SCHEMA,
    Demonstration,
    FrameNames,
    load_demonstration,
    load_demonstrations,
    save_demonstrations,
    to_document,
    validate_set,
)
from controller.impedance.errors import DemonstrationError, DemoSchemaError
from controller.impedance.expert import SimulatedExpert


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return SimulatedExpert(seed=5).demonstrations(5)


def test_round_trip_keeps_every_sample(tmp_path: Path, demos: list[Demonstration]) -> None:
    paths = save_demonstrations(demos, tmp_path)
    assert [p.name for p in paths] == [f"demo-{m:03d}.demo.json" for m in range(5)]
    loaded = load_demonstrations(tmp_path)
    for original, back in zip(demos, loaded, strict=True):
        assert back.digest() == original.digest()
        assert back.provenance == original.provenance and back.frames == original.frames
    doc = json.loads(paths[0].read_text())
    assert doc["schema"] == DEMO_SCHEMA and doc["sample_rate_hz"] == 20.0
    assert set(doc["samples"]) == {
        "time_s",
        "p_world_probe_m",
        "R_world_probe",
        "v_world_probe_m_s",
        "w_world_probe_rad_s",
        "wrench_world",
    }


def _with_nan(demo: Demonstration) -> Demonstration:
    p = demo.p_world_probe_m.copy()
    p[17, 1] = np.nan
    return replace(demo, p_world_probe_m=p)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda ds: ds[:3], "3 demonstrations given; fitting needs at least 4"),
        (lambda ds: [_with_nan(ds[0]), *ds[1:]], "p_world_probe_m has NaN .* sample 17"),
        (
            lambda ds: [*ds[:2], replace(ds[2], sample_rate_hz=100.0, time_s=ds[2].time_s / 5), *ds[3:]],
            "sample_rate_hz=100.0; demonstrations must be sampled at 20.0 Hz",
        ),
        (
            lambda ds: [*ds[:4], replace(ds[4], frames=FrameNames(world="link_base", probe="probe"))],
            "all demonstrations must share the same world and probe frames",
        ),
        (
            lambda ds: [*ds[:1], replace(ds[1], time_s=ds[1].time_s * 1.5), *ds[2:]],
            "time_s steps by 0.075 s",
        ),
        (
            lambda ds: [replace(ds[0], R_world_probe=ds[0].R_world_probe * 1.01), *ds[1:]],
            "R_world_probe at sample 0 is not a rotation",
        ),
    ],
    ids=["too-few", "nan", "other-rate", "mismatched-frames", "irregular-timing", "not-a-rotation"],
)
def test_bad_input_is_refused_and_nothing_is_written(
    tmp_path: Path,
    demos: list[Demonstration],
    mutate: Callable[[list[Demonstration]], list[Demonstration]],
    message: str,
) -> None:
    out = tmp_path / "out"
    with pytest.raises(DemonstrationError, match=message):
        save_demonstrations(mutate(demos), out)
    assert not out.exists()


def test_too_few_samples_for_k_components(demos: list[Demonstration]) -> None:
    with pytest.raises(DemonstrationError, match="too few for K=40"):
        validate_set(demos, n_components=40, n_points=20)


def test_loading_checks_schema_version_and_rate(tmp_path: Path, demos: list[Demonstration]) -> None:
    doc = to_document(demos[0])
    doc["schema"] = "sonospine.demo/2"
    path = tmp_path / "x.demo.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DemoSchemaError, match=r"'sonospine.demo/2'; this version reads 'sonospine.demo/1'"):
        load_demonstration(path)
    doc = to_document(demos[0])
    del doc["samples"]["wrench_world"]
    path.write_text(json.dumps(doc))
    with pytest.raises(DemoSchemaError, match="'wrench_world' is missing"):
        load_demonstration(path)
    doc = to_document(demos[0])
    path.write_text(json.dumps(doc))
    with pytest.raises(DemonstrationError, match=r"must be sampled at 10\.0 Hz"):
        load_demonstration(path, expected_rate_hz=10.0)
    with pytest.raises(DemonstrationError, match="no demonstration files"):
        load_demonstrations(tmp_path / "empty")
