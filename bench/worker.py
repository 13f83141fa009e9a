"""One background thread for the record's slow work that lets go of the GIL: steps.parquet's
blocks (pyarrow's writer) and the rerun log's horizons (NumPy's loops).

On a second core a block is written while the loop steps on. Work that holds the GIL
(rerun's own conversions) stays on the loop's thread: on this one it took the GIL from
the controller (at 1024 members the steps a rerun batch overlapped took 5-11 ms longer).
One task is in flight at a time: :meth:`Worker.submit` first waits for the one before
it (and raises its error), so memory holds at most the block being written and the one
being filled.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor


class Worker:
    """A thread (made on the first task) running ``submit``'s tasks one after the other."""

    def __init__(self, name: str):
        self.name = name
        self._pool: ThreadPoolExecutor | None = None
        self._job: Future | None = None

    def submit(self, fn, *args) -> Future:
        """Run ``fn(*args)`` on the thread once the task before it has ended; its future."""
        self.wait()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix=f"hoverform-{self.name}")
        self._job = self._pool.submit(fn, *args)
        return self._job

    def wait(self) -> None:
        """Until the task in flight has ended; its error, if it raised, is raised here."""
        job, self._job = self._job, None
        if job is not None:
            job.result()

    def close(self) -> None:
        """Wait for the task in flight (raising its error), then end the thread."""
        try:
            self.wait()
        finally:
            if self._pool is not None:
                self._pool.shutdown()
                self._pool = None
