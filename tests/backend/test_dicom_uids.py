"""DICOM UIDs under the configured organisation root: valid, unique, within 64 characters; bad roots refused."""

from __future__ import annotations

import re

import pytest
from pydantic import ValidationError

from backend.exports.dicom_uids import derived_uid, new_uid
from backend.settings import DicomSettings

UID = re.compile(r"^[0-2](\.(0|[1-9][0-9]*))*$")


@pytest.mark.parametrize("root", ["2.25", "1.2.826.0.1.3680043.10.1234", "1.3.6.1.4.1.99999.123456789.1234567890"])
def test_new_uids_are_valid_unique_and_under_the_root(root: str) -> None:
    uids = {new_uid(root) for _ in range(2000)}
    assert len(uids) == 2000
    for uid in uids:
        assert UID.match(uid) and len(uid) <= 64 and uid.startswith(root + ".")
    if root == "2.25":
        assert all(int(u.split(".")[2]) < 2**128 for u in uids)  # a UUID's value (PS3.5 B.2)


def test_derived_uids_are_stable_per_name() -> None:
    for root in ("2.25", "1.2.826.0.1.3680043.10.1234"):
        a, b = derived_uid(root, "study/curve/1"), derived_uid(root, "study/curve/2")
        assert a == derived_uid(root, "study/curve/1") and a != b and UID.match(a) and len(a) <= 64


@pytest.mark.parametrize("root", ["2.25.", "1.02.3", "abc", "1." + "1" * 45])
def test_a_root_that_is_not_a_uid_prefix_is_refused(root: str) -> None:
    with pytest.raises(ValidationError, match="uid_root"):
        DicomSettings(uid_root=root)
