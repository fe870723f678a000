"""A DICOMweb archive through ``dicomweb-client``: store (STOW-RS), search (QIDO-RS) and retrieve (WADO-RS).

Errors become :class:`ArchiveUnavailable` (no answer, a timeout, a 5xx or 429: try again later) or
:class:`ArchiveRejected` (a 4xx, or instances listed in the STOW response's Failed SOP Sequence, with the
archive's failure reason).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import requests
from pydicom.dataset import Dataset

from backend.errors import ArchiveRejected, ArchiveUnavailable
from backend.settings import ArchiveSettings

RETRYABLE_STATUS = {408, 429, 500, 502, 503, 504}


@dataclass(frozen=True)
class StoreOutcome:
    stored: tuple[str, ...]  # SOP Instance UIDs the archive confirmed
    failed: dict[str, str]  # SOP Instance UID -> failure reason (0008,1197)


def _failure(exc: Exception, what: str, url: str) -> Exception:
    if isinstance(exc, requests.HTTPError) and exc.response is not None:
        status = exc.response.status_code
        text = (exc.response.text or "").strip().replace("\n", " ")[:300]
        message = f"the archive at {url} answered {what} with HTTP {status}{': ' + text if text else ''}"
        return ArchiveUnavailable(message) if status in RETRYABLE_STATUS else ArchiveRejected(message)
    return ArchiveUnavailable(f"the archive at {url} did not answer {what}: {type(exc).__name__}: {exc}")


class DicomWebArchive:
    def __init__(self, settings: ArchiveSettings, url: str | None = None) -> None:
        """The archive at ``url`` (default: the configured one) with the configured credentials and timeout."""
        from dicomweb_client.api import DICOMwebClient

        url = url or settings.dicomweb_url
        if url is None:
            raise ValueError("DicomWebArchive needs a URL (settings.dicomweb_url)")
        self.url = url.rstrip("/")
        session = requests.Session()
        if settings.username is not None and settings.password is not None:
            session.auth = (settings.username, settings.password.get_secret_value())
        self._timeout = settings.timeout_s
        session.request = _with_timeout(session.request, self._timeout)  # type: ignore[method-assign]
        self._client = DICOMwebClient(url=self.url, session=session)
        self._client.set_http_retry_params(retry=False)  # the export job retries, with its back-off, visibly

    def store(self, datasets: Sequence[Dataset]) -> StoreOutcome:
        try:
            response = self._client.store_instances(datasets=list(datasets))
        except (requests.RequestException, OSError) as exc:
            raise _failure(exc, "a STOW-RS store", self.url) from None
        stored = tuple(str(item.ReferencedSOPInstanceUID) for item in response.get("ReferencedSOPSequence", []))
        failed = {
            str(item.ReferencedSOPInstanceUID): f"failure reason {int(item.get('FailureReason', 0)):#06x}"
            for item in response.get("FailedSOPSequence", [])
        }
        return StoreOutcome(stored, failed)

    def search_instances(self, study_instance_uid: str) -> list[dict[str, Any]]:
        try:
            found: list[dict[str, Any]] = self._client.search_for_instances(study_instance_uid=study_instance_uid)
        except (requests.RequestException, OSError) as exc:
            raise _failure(exc, "a QIDO-RS search", self.url) from None
        return found

    def retrieve(self, study: str, series: str, instance: str) -> Dataset:
        try:
            return self._client.retrieve_instance(study, series, instance)
        except (requests.RequestException, OSError) as exc:
            raise _failure(exc, "a WADO-RS retrieve", self.url) from None


def _with_timeout(request: Any, timeout_s: float) -> Any:
    def call(method: str, url: str, **kwargs: Any) -> Any:
        kwargs.setdefault("timeout", timeout_s)
        return request(method, url, **kwargs)

    return call
