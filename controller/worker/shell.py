"""The worker process shell: link, heartbeats both ways, pacing, telemetry and recording around a ``ControlJob``.

Life of a worker: send ``Hello``; wait for ``Start``; build and start the job; loop one ``step()`` per tick at the
job's ``dt_s`` until the job says ``done``; write the result and finish the artifacts; send ``Done``; exit.

While the loop runs, a reader thread takes commands off the link. ``Stop``/``Abort`` (and a backend silent for
more than ``backend_silence_s``, or a closed link) make the loop call ``job.request_stop`` at the next tick; the
job then lifts off and retracts by itself and still reports ``done``. The loop never writes to the link or the
disk itself: it hands ticks to the ``Outbox`` (drop-oldest telemetry) and the ``ArtifactWriter`` (queue).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.job import ControlJob, JobTick
from controller.worker.artifacts import ArtifactWriter
from controller.worker.lease import RobotLease, RobotLeaseHeld
from controller.worker.link import Link
from controller.worker.outbox import Outbox
from controller.worker.protocol import (
    Abort,
    Done,
    Error,
    Heartbeat,
    Hello,
    ProtocolError,
    SafetyNotice,
    Start,
    StateChanged,
    Stop,
    WorkerHeartbeat,
)
from controller.worker.scheduling import enter_realtime, leave_realtime
from controller.worker.watchdog import BackendWatchdog

log = logging.getLogger(__name__)

JobFactory = Callable[[str, dict[str, Any]], ControlJob]

EXIT_OK = 0
EXIT_JOB_FAILED = 1
EXIT_NO_START = 2
EXIT_ROBOT_BUSY = 3
HEARTBEAT_PERIOD_S = 0.05


@dataclass(frozen=True)
class StopOrder:
    """A stop asked of the job from outside it, by the backend or by the worker's own watchdog (the job's safety
    monitor plans its own stops: ``controller.safety.StopRequest``)."""

    reason: str
    abort: bool
    source: str  # "backend" or "watchdog"


class WorkerShell:
    def __init__(
        self,
        link: Link,
        make_job: JobFactory,
        start_timeout_s: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
        pulse: Link | None = None,
    ) -> None:
        self._link = link
        self._pulse = pulse  # the backend's heartbeat from its pulse process (controller.worker.pulse), if any
        self._make_job = make_job
        self._start_timeout_s = start_timeout_s
        self._clock = clock
        self._outbox = Outbox(link)
        self._started = threading.Event()
        self._start: Start | None = None
        self._stop: StopOrder | None = None  # set by the reader thread, read by the loop (one assignment)
        self._watchdog = BackendWatchdog(0.2, clock)
        self._records_frames = True
        self._lease: RobotLease | None = None  # held until the process ends (the kernel releases it then)
        self._progress: tuple[int, float] = (0, 0.0)  # ticks done and job time, written by the loop (one assignment)

    # reader thread -----------------------------------------------------------------------------------------------

    def _read_commands(self) -> None:
        try:
            for command in self._link.receive():
                self._watchdog.heard()
                if isinstance(command, Start) and self._start is None:
                    self._start = command
                    self._started.set()
                elif isinstance(command, Stop | Abort) and self._stop is None:
                    self._stop = StopOrder(command.reason, isinstance(command, Abort), "backend")
                elif isinstance(command, Heartbeat):
                    pass
        except ProtocolError as e:
            log.error("bad command from the backend: %s", e)
            self._outbox.put_event(Error("protocol", str(e)))
        finally:
            self._watchdog.link_closed()
            self._started.set()  # unblock a worker still waiting for Start

    def _read_pulse(self) -> None:
        """The pulse's heartbeats; its socket closing means the backend is gone (the pulse exits with it)."""
        assert self._pulse is not None
        try:
            for message in self._pulse.receive():
                if isinstance(message, Heartbeat):
                    self._watchdog.heard()
        except ProtocolError as e:
            log.error("bad message from the pulse: %s", e)
        finally:
            self._watchdog.link_closed()

    # main --------------------------------------------------------------------------------------------------------

    def run(self) -> int:
        self._outbox.start()
        self._outbox.put_event(Hello(pid=os.getpid()))
        threading.Thread(target=self._read_commands, name="worker-commands", daemon=True).start()
        if self._pulse is not None:
            threading.Thread(target=self._read_pulse, name="worker-pulse", daemon=True).start()
        try:
            if not self._started.wait(self._start_timeout_s) or self._start is None:
                log.error("no start command within %.0f s (or the link closed); exiting", self._start_timeout_s)
                return EXIT_NO_START
            return self._run_job(self._start)
        finally:
            self._outbox.close()
            self._link.close()
            if self._pulse is not None:
                self._pulse.close()

    def _fail(self, kind: str, error: BaseException) -> int:
        log.exception("control job failed (%s)", kind)
        self._outbox.put_event(Error(kind, f"{type(error).__name__}: {error}"))
        return EXIT_JOB_FAILED

    def _beat(self, ended: threading.Event) -> None:
        """Heartbeats to the backend from a thread of their own, for the whole life of the worker, each with the
        loop's progress (ticks, job time). The loop may wait for seconds on a busy machine (a simulated scan waits
        for its renderer and detector): the beat says the worker lives, the progress whether it moves on; the
        backend judges the two apart (``backend.services.worker_process``)."""
        seq = 0
        while not ended.wait(HEARTBEAT_PERIOD_S):
            seq += 1
            ticks, time_s = self._progress
            self._outbox.put_event(WorkerHeartbeat(seq, ticks, time_s))

    def _run_job(self, start: Start) -> int:
        self._watchdog.timeout_s = start.backend_silence_s
        ended = threading.Event()
        threading.Thread(target=self._beat, args=(ended,), name="worker-beat", daemon=True).start()
        try:
            return self._build_and_run(start)
        finally:
            ended.set()

    def _build_and_run(self, start: Start) -> int:
        if start.robot_lease is not None:  # before anything that can move the arm is built
            try:
                self._lease = RobotLease(Path(start.robot_lease))
                self._lease.acquire(start.lease_wait_s)
            except RobotLeaseHeld as e:
                log.error("%s", e)
                self._outbox.put_event(Error("robot_busy", str(e)))
                return EXIT_ROBOT_BUSY
        try:
            job = self._make_job(start.job, start.params)
        except Exception as e:
            return self._fail("job_config", e)
        writer = ArtifactWriter(Path(start.artifact_dir))
        bind = getattr(job, "bind_artifacts", None)
        if bind is not None:  # jobs that record into the scan's folder themselves (the scan's frames directory)
            bind(Path(start.artifact_dir))
        self._records_frames = not getattr(job, "records_own_frames", False)
        writer.start()
        try:
            job.start()
            scheduling = enter_realtime(start.rt_priority if start.realtime else 0)
            try:
                stats = self._loop(job, writer, start)
            finally:
                if scheduling.rt_priority:
                    leave_realtime()  # the imaging after the sweep is heavy and not time-critical: normal class
            stats["rt_priority"] = scheduling.rt_priority
            result = job.result()  # the beat goes on meanwhile (a scan reconstructs its images here)
        except Exception as e:
            writer.close()  # keep what was recorded (as .partial) for the backend to register
            return self._fail("job_failed", e)
        try:
            artifacts = writer.finish(result)
        except Exception as e:
            return self._fail("artifacts", e)
        stats["frames"] = writer.frames_written
        stats["samples"] = writer.samples_written
        stop = self._stop
        reason: str | None
        if stop is not None:
            reason, aborted = stop.reason, stop.abort
        else:  # nobody asked: the job may have stopped itself (its report says so)
            reason, aborted = result.get("stop_reason"), result.get("state") == "aborted"
        self._outbox.put_event(
            Done(result=result, artifacts=artifacts, stop_reason=reason, aborted=aborted, loop=stats)
        )
        return EXIT_OK

    def _backend_silent(self) -> bool:
        """The watchdog has expired and no message is waiting unread (after a pause of this whole process the
        reader thread may simply not have run yet; buffered heartbeats mean the backend did speak)."""
        if not self._watchdog.expired():
            return False
        if self._watchdog.closed:
            return True
        pending = self._link.has_pending_input() or (self._pulse is not None and self._pulse.has_pending_input())
        return not pending

    def _request_stop(self, job: ControlJob, tick: JobTick | None) -> None:
        """Forward the first stop request (from the backend or the watchdog) to the job, once."""
        stop = self._stop
        if stop is None and self._backend_silent():
            silent_ms = 1e3 * self._watchdog.silent_for_s()
            why = "the backend closed the link" if self._watchdog.closed else f"backend silent for {silent_ms:.0f} ms"
            stop = self._stop = StopOrder(
                f"{why} (limit {1e3 * self._watchdog.timeout_s:.0f} ms)",
                abort=True,
                source="watchdog",
            )
            self._outbox.put_event(
                SafetyNotice(
                    kind="backend_silent",
                    message=stop.reason + "; controlled stop and retract",
                    time_s=tick.time_s if tick else 0.0,
                    data={"silent_ms": silent_ms, "limit_ms": 1e3 * self._watchdog.timeout_s},
                )
            )
        if stop is not None:
            # The worker's own log says when and why it stopped (wall clock): the record that survives a backend
            # that died and never heard of it.
            log.warning("controlled stop asked by the %s: %s", stop.source, stop.reason)
            job.request_stop(stop.reason)

    def _loop(self, job: ControlJob, writer: ArtifactWriter, start: Start) -> dict[str, Any]:
        dt_s = job.dt_s
        publish_period_s = 1.0 / start.telemetry_hz
        step_us: list[float] = []
        late_us: list[float] = []  # how late each paced tick started after its slot [µs]
        overruns = deadline_misses = 0
        tick: JobTick | None = None
        state: str | None = None
        stop_forwarded = False
        next_publish_s = 0.0
        next_tick = self._clock()
        set_link_alive = getattr(job, "set_link_alive", None)
        while True:
            if not stop_forwarded and (self._stop is not None or self._backend_silent()):
                self._request_stop(job, tick)
                stop_forwarded = True
            if set_link_alive is not None:  # the job's safety monitor hears what the watchdog hears
                set_link_alive(not self._watchdog.expired())
            if start.realtime and step_us:
                late_us.append(max(0.0, 1e6 * (self._clock() - next_tick)))
            t0 = time.perf_counter()
            tick = job.step()
            step_us.append(1e6 * (time.perf_counter() - t0))
            self._progress = (len(step_us), tick.time_s)
            if len(step_us) == 1:  # the first tick may compile (numba) or warm caches: pace from after it
                next_tick = self._clock()
            if tick.state != state:
                state = tick.state
                self._outbox.put_event(StateChanged(state, tick.time_s))
            for event in tick.safety_events:
                self._outbox.put_event(SafetyNotice(event.kind, event.message, tick.time_s, dict(event.data)))
            if tick.frame is not None:
                if self._records_frames:
                    writer.record_frame(tick.frame)
                self._outbox.offer_frame(tick.frame)  # the live view's preview; newest only, never blocks
            if tick.time_s + 0.5 * dt_s >= next_publish_s or tick.done:
                self._outbox.offer_telemetry(tick)
                writer.record_sample(tick)
                next_publish_s = max(next_publish_s + publish_period_s, tick.time_s)
            if tick.done:
                break
            if start.realtime:
                if len(step_us) > 1 and self._clock() > next_tick + dt_s:  # the tick's work outlasted its period
                    deadline_misses += 1
                next_tick += dt_s
                delay = next_tick - self._clock()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -dt_s:  # fell behind by more than a tick: count it, don't try to catch up
                    overruns += 1
                    next_tick = self._clock()
        steps, late = np.asarray(step_us), np.asarray(late_us or [0.0])
        return {
            "ticks": len(step_us),
            "overruns": overruns,
            "deadline_misses": deadline_misses,
            "step_median_us": float(np.median(steps)),
            "step_p99_us": float(np.percentile(steps, 99)),
            "late_median_us": float(np.median(late)),
            "late_p99_us": float(np.percentile(late, 99)),
            "late_max_us": float(late.max()),
            "telemetry_dropped": self._outbox.dropped,
        }
