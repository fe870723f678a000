"""Password hashing with bounded concurrency, off the event loop and off the request thread pool.

One argon2id verification takes ~64 MiB and tens of milliseconds of a core (``argon2-cffi`` releases the GIL while
it runs, so it truly runs in parallel). Unbounded, a flood of sign-ins takes every core from the control workers
and every request thread from the other requests: 160 parallel wrong logins once pushed ``GET /scans`` to 2.1 s
and starved a running scan's heartbeat. Here at most ``concurrency`` hashes run at once, on their own threads, and
at most ``queue`` more wait; beyond that a request is refused at once with 429 and ``Retry-After``.
"""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures import ThreadPoolExecutor

from backend.errors import SignInBusy
from backend.security import hash_password, verify_password


class HashingPool:
    def __init__(self, concurrency: int, queue: int) -> None:
        self.concurrency, self.queue = concurrency, queue
        self._executor = ThreadPoolExecutor(max_workers=concurrency, thread_name_prefix="argon2")
        self._admitted = threading.BoundedSemaphore(concurrency + queue)
        self.refused = 0  # checks turned away because every slot was taken (for the bench)

    def _enter(self) -> None:
        if not self._admitted.acquire(blocking=False):
            self.refused += 1
            raise SignInBusy(
                f"sign-in is busy: {self.concurrency} password check(s) running and {self.queue} waiting "
                "(the limit); try again in a second",
                retry_after_s=1,
            )

    async def verify(self, password_hash: str, password: str) -> bool:
        self._enter()
        try:
            future = self._executor.submit(verify_password, password_hash, password)
            return await asyncio.wrap_future(future)
        finally:
            self._admitted.release()

    async def hash(self, password: str) -> str:
        self._enter()
        try:
            return await asyncio.wrap_future(self._executor.submit(hash_password, password))
        finally:
            self._admitted.release()

    def verify_blocking(self, password_hash: str, password: str) -> bool:
        """For code already on a worker thread (a sync handler): the same bound, waiting on the future."""
        self._enter()
        try:
            return self._executor.submit(verify_password, password_hash, password).result()
        finally:
            self._admitted.release()

    def hash_blocking(self, password: str) -> str:
        self._enter()
        try:
            return self._executor.submit(hash_password, password).result()
        finally:
            self._admitted.release()

    def shutdown(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)
