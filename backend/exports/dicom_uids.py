"""DICOM UIDs under the organisation root the deployment configures (``SONOSPINE_DICOM__UID_ROOT``).

The default root ``2.25`` makes UUID-derived UIDs (PS3.5 §B.2: ``2.25.`` followed by the decimal value of a random
128-bit UUID). Under an organisation's own root, the suffix is a random decimal number as long as the 64-character
limit allows (at least 23 digits, i.e. > 2^76 values, since the root is at most 40 characters). UIDs are random,
not derived from content: what must stay the same (a study, a series, an unchanged instance) is kept in the
database, and changed content gets a new UID (:mod:`backend.exports.dicom_instances`).
"""

from __future__ import annotations

import hashlib
import secrets
import uuid

MAX_UID_LENGTH = 64
UUID_ROOT = "2.25"


def new_uid(root: str) -> str:
    """A new UID under ``root`` (validated by :class:`backend.settings.DicomSettings`)."""
    if root == UUID_ROOT:
        return f"{UUID_ROOT}.{uuid.uuid4().int}"
    digits = MAX_UID_LENGTH - len(root) - 1
    if digits < 20:
        raise ValueError(f"uid_root={root!r} is {len(root)} characters; at most 40 leave room for a unique suffix")
    suffix = 10 ** (digits - 1) + secrets.randbelow(9 * 10 ** (digits - 1))  # no leading zero
    return f"{root}.{suffix}"


def derived_uid(root: str, name: str) -> str:
    """The same UID for the same ``name`` under ``root`` (for identifiers inside an object, such as an SR's
    tracking UIDs, which must not change an unchanged object's content): a name-based UUID under ``2.25``, the
    digits of its SHA-256 under an organisation's root."""
    if root == UUID_ROOT:
        return f"{UUID_ROOT}.{uuid.uuid5(uuid.NAMESPACE_OID, name).int}"
    digits = MAX_UID_LENGTH - len(root) - 1
    value = int.from_bytes(hashlib.sha256(name.encode()).digest(), "big")
    return f"{root}.{10 ** (digits - 1) + value % (9 * 10 ** (digits - 1))}"
