"""A worker started while numba's kernel cache is not built gets the cold-start allowance on its start-up limit
(it compiles the kernels in its set-up); once the cache is built, the ordinary limit applies again."""

from __future__ import annotations

import pytest

from backend.api.state import AppState
from backend.services import supervisor as supervisor_module


@pytest.mark.sqlite_only
def test_start_up_limit_knows_about_a_cold_kernel_cache(state: AppState, monkeypatch: pytest.MonkeyPatch) -> None:
    settings = state.settings.worker
    monkeypatch.setattr(supervisor_module.warmup, "kernel_cache_ready", lambda: False)
    cold = state.supervisor.launch_settings()
    assert cold.startup_timeout_s == pytest.approx(settings.startup_timeout_s + settings.cold_start_allowance_s)
    assert cold.worker_timeout_s == settings.worker_timeout_s, "only the start-up limit changes"
    monkeypatch.setattr(supervisor_module.warmup, "kernel_cache_ready", lambda: True)
    assert state.supervisor.launch_settings().startup_timeout_s == settings.startup_timeout_s
    monkeypatch.setattr(supervisor_module.warmup, "kernel_cache_ready", lambda: False)
    assert state.supervisor.launch_settings().startup_timeout_s == settings.startup_timeout_s, "seen built: stays"
