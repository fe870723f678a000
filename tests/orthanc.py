"""A real Orthanc archive for the tests (Debian's ``orthanc`` with its DICOMweb and Modality Worklists plugins):
started on free ports in a temporary folder, stopped and removed afterwards. ``make orthanc`` installs it."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

ORTHANC = shutil.which("Orthanc") or "/usr/sbin/Orthanc"
PLUGINS = Path("/usr/share/orthanc/plugins")
DICOMWEB_PLUGIN = PLUGINS / "libOrthancDicomWeb.so"
WORKLIST_PLUGIN = PLUGINS / "libModalityWorklists.so"
AET = "ORTHANC"


def available() -> bool:
    return Path(ORTHANC).is_file() and DICOMWEB_PLUGIN.is_file() and WORKLIST_PLUGIN.is_file()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class OrthancServer:
    http_url: str  # http://127.0.0.1:PORT
    dicom_port: int
    worklists: Path  # drop .wl files here
    process: subprocess.Popen[bytes]

    @property
    def dicomweb_url(self) -> str:
        return f"{self.http_url}/dicom-web"

    def rest(self) -> httpx.Client:
        return httpx.Client(base_url=self.http_url, timeout=30.0)

    def refuse_larger_than(self, size_bytes: int | None) -> None:
        """From now on refuse (403) every DICOMweb store above ``size_bytes`` (None: accept everything again)."""
        script = "refuse_above = nil" if size_bytes is None else f"refuse_above = {int(size_bytes)}"
        response = httpx.post(f"{self.http_url}/tools/execute-script", content=script, timeout=10.0)
        response.raise_for_status()

    def stop(self) -> None:
        """Stop the archive (as when it goes down); the folder stays for a restart."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)


FILTER = """
refuse_above = nil  -- STOW requests larger than this many bytes are refused; set by OrthancServer.refuse_larger_than
function IncomingHttpRequestFilter(method, uri, ip, username, headers)
  if refuse_above == nil or method ~= 'POST' or string.find(uri, '/dicom-web/', 1, true) == nil then
    return true
  end
  local length = tonumber(headers['content-length'] or '0')
  return length <= refuse_above
end
"""


def _filter_script(folder: Path) -> Path:
    """Orthanc's request filter: refuse DICOMweb stores above a size when told to, as an archive refuses an object
    its rules do not accept (HTTP 403)."""
    path = folder / "filter.lua"
    path.write_text(FILTER)
    return path


def _config(folder: Path, http_port: int, dicom_port: int) -> Path:
    worklists = folder / "worklists"
    worklists.mkdir(parents=True, exist_ok=True)
    config = {
        "Name": "SONOSPINE-TEST-ARCHIVE",
        "StorageDirectory": str(folder / "db"),
        "IndexDirectory": str(folder / "db"),
        "HttpPort": http_port,
        "DicomPort": dicom_port,
        "DicomAet": AET,
        "RemoteAccessAllowed": False,
        "AuthenticationEnabled": False,
        "DicomCheckCalledAet": False,
        # the console is a known modality of this archive, allowed to query its worklist (as a hospital sets it up)
        "DicomModalities": {
            "sonospine": {"AET": "SONOSPINE", "Host": "127.0.0.1", "Port": 104, "AllowFindWorklist": True}
        },
        "HttpServerEnabled": True,
        "StableAge": 1,
        "HttpThreadsCount": 4,
        "Plugins": [str(DICOMWEB_PLUGIN), str(WORKLIST_PLUGIN)],
        "DicomWeb": {"Enable": True, "Root": "/dicom-web/", "EnableWado": True},
        "Worklists": {"Enable": True, "Database": str(worklists)},
        "LuaScripts": [str(_filter_script(folder))],
        "ExecuteLuaEnabled": True,  # the tests switch the filter (loopback only: RemoteAccessAllowed is off)
    }
    path = folder / "orthanc.json"
    path.write_text(json.dumps(config, indent=2))
    return path


def start(folder: Path, http_port: int | None = None, dicom_port: int | None = None) -> OrthancServer:
    """Start Orthanc with its store in ``folder``; returns once its REST API answers."""
    folder.mkdir(parents=True, exist_ok=True)
    http_port, dicom_port = http_port or free_port(), dicom_port or free_port()
    config = _config(folder, http_port, dicom_port)
    log = (folder / "orthanc.log").open("ab")
    process = subprocess.Popen([ORTHANC, str(config)], stdout=log, stderr=subprocess.STDOUT, cwd=folder)
    server = OrthancServer(f"http://127.0.0.1:{http_port}", dicom_port, folder / "worklists", process)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"Orthanc exited with {process.returncode}; see {folder / 'orthanc.log'}")
        try:
            if httpx.get(f"{server.http_url}/system", timeout=2.0).status_code == 200:
                return server
        except httpx.HTTPError:
            pass
        time.sleep(0.25)
    server.stop()
    raise RuntimeError(f"Orthanc did not answer on {server.http_url} within 60 s; see {folder / 'orthanc.log'}")


@contextmanager
def running(folder: Path) -> Iterator[OrthancServer]:
    server = start(folder)
    try:
        yield server
    finally:
        server.stop()
