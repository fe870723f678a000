"""The flat buffers' layouts tile them exactly, and ``References`` reads and writes its buffer through views."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.tasks import References
from controller.tasks.layout import CONTACT, CONTEXT, GAINS, REFERENCES, Block


def _blocks(layout: object) -> list[Block]:
    return sorted((v for v in vars(layout).values() if isinstance(v, Block)), key=lambda b: b.offset)


@pytest.mark.parametrize("layout", [REFERENCES, GAINS], ids=["references", "gains"])
def test_fixed_layouts_tile_their_buffer_without_gaps_or_overlaps(layout: object) -> None:
    blocks, offset = _blocks(layout), 0
    for block in blocks:
        assert block.offset == offset, block
        offset = block.stop
    assert offset == layout.size  # type: ignore[attr-defined]


@pytest.mark.parametrize("layout", [CONTACT, CONTEXT], ids=["contact", "context"])
def test_sized_layouts_end_their_fixed_blocks_where_the_matrix_starts(layout: object) -> None:
    blocks, offset = _blocks(layout), 0
    for block in blocks:
        assert block.offset == offset, block
        offset = block.stop
    start = getattr(layout, "B_u_linear_offset", None) or layout.U_world_offset  # type: ignore[attr-defined]
    assert start == offset
    assert layout.size(2) == offset + 6  # type: ignore[attr-defined]


def test_reference_fields_are_views_of_the_buffer() -> None:
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    ref = References(p_m=[0.6, 0.0, 0.6], R=R, force_n=[10.0])
    np.testing.assert_array_equal(ref.buffer[REFERENCES.p_m.offset : REFERENCES.p_m.stop], [0.6, 0.0, 0.6])
    np.testing.assert_array_equal(REFERENCES.R.of(ref.buffer), R)  # row-major
    ref.p_m[2] += 0.1  # in place
    ref.sliding_dir_world = (0.0, 0.0, 1.0)  # assigned: copied into the buffer
    assert ref.buffer[REFERENCES.p_m.offset + 2] == pytest.approx(0.7)
    np.testing.assert_array_equal(REFERENCES.sliding_dir_world.of(ref.buffer), [0.0, 0.0, 1.0])
    assert ref.buffer[REFERENCES.force_count.offset] == 1.0
    assert ref.force_n.base is not None and ref.force_n.shape == (1,)
    ref.force_n[0] = 12.0
    assert ref.buffer[REFERENCES.force_n.offset] == 12.0
    ref.force_n = np.zeros(0)
    assert ref.buffer[REFERENCES.force_count.offset] == 0.0 and ref.force_n.shape == (0,)


def test_defaults_hold_still_with_no_force() -> None:
    ref = References()
    np.testing.assert_array_equal(ref.R, np.eye(3))
    assert ref.force_n.shape == (0,)
    np.testing.assert_array_equal(np.delete(ref.buffer, np.arange(REFERENCES.R.offset, REFERENCES.R.stop)), 0.0)


def test_a_copy_owns_its_buffer() -> None:
    ref = References(force_n=[10.0])
    for other in (copy.copy(ref), copy.deepcopy(ref)):
        other.force_n = np.zeros(0)
        other.p_m[:] = 1.0
        assert ref.force_n.tolist() == [10.0] and ref.p_m.tolist() == [0.0, 0.0, 0.0]
        assert other.buffer is not ref.buffer


def test_a_reference_of_the_wrong_shape_is_refused_and_changes_nothing() -> None:
    ref = References(p_m=[1.0, 2.0, 3.0])
    before = ref.buffer.copy()
    with pytest.raises(ConfigError, match=r"References.p_m has shape \(2,\); it must be \(3,\)"):
        ref.p_m = [1.0, 2.0]
    with pytest.raises(ConfigError, match=r"References.force_n has shape \(4,\)"):
        ref.force_n = np.ones(4)
    np.testing.assert_array_equal(ref.buffer, before)
