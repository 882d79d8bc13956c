"""A sky's frames rendered on a Dask cluster: a local one, or an existing one at a scheduler's address.

The frames that are not up to date are cut into contiguous chunks; a chunk is one Dask task that renders its
frames in order, so each genre's bake is reused from frame to frame as in a serial run.  Every image is written
atomically with the job's stamp (see ``addon/frames.py``), so a chunk that Dask re-runs after its worker died
skips the frames that worker finished.  Frames that fail are tried once more, each as a task of its own; a frame
that fails twice is reported with its error, after every other frame is done.

Workers need the project's environment and the sky's files at the same paths (a shared file system); the
repository root must be on their ``PYTHONPATH``.  Each task sets its numba threads to the cores of its machine
divided among the Dask threads there, so that workers sharing a machine do not oversubscribe it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import shutil
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

from . import frames as frames_mod
from .frames import FrameJob, FrameRecord

EVENTS = "multigenre-frames"
_RECORD_FIELDS = [f.name for f in dataclasses.fields(FrameRecord)]
# Worker processes as plain as the command line: Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in them (glibc
# then hands every freed array back to the system and takes it again page by page: 15 to 25 % of a bake here),
# and its profiler samples each worker thread every 10 ms.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1,
                                                         "OPENBLAS_NUM_THREADS": 1}}


@dataclass
class Summary:
    """What a run did: frames rendered, found up to date, and failed (frame: error), and its wall time."""
    rendered: list = field(default_factory=list)
    up_to_date: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    bakes_reused: int = 0
    retried: list = field(default_factory=list)
    seconds: float = 0.0
    workers: int = 0

    def line(self) -> str:
        text = (f"{len(self.rendered)} frames rendered, {len(self.up_to_date)} up to date (not rendered again), "
                f"{len(self.failed)} failed, {self.bakes_reused} genre bakes reused, on {self.workers} workers in "
                f"{self.seconds:.1f} s")
        return text + (f"; tried again: {frames_mod.frame_ranges(self.retried)}" if self.retried else "")


def default_chunk_size(frame_count: int, slots: int) -> int:
    """One chunk per Dask thread: the longest runs, so the most genre bakes reused.  (On the cold front, which
    reuses none, chunks of 1, 7 and 13 frames differed by less than the run-to-run noise: benchmarks/farm.py.)"""
    return max(1, math.ceil(frame_count / max(1, slots)))


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _numba_threads() -> int:
    """This worker's share of its machine's cores: the cores divided by the Dask threads on the same host."""
    import numba
    from distributed import get_client, get_worker
    worker = get_worker()
    try:
        hosts = get_client().scheduler_info(n_workers=-1)["workers"].values()
        here = sum(w["nthreads"] for w in hosts if w.get("host") == worker.ip) or worker.state.nthreads
    except Exception:                    # the share is an optimisation; never fail a frame over it
        here = worker.state.nthreads
    return max(1, min(cores() // max(1, here), numba.config.NUMBA_NUM_THREADS))


def render_task(job: FrameJob, frames: list[int], stamp: str, run_id: str) -> list[FrameRecord]:
    """One Dask task: render a chunk of frames on this worker, announcing each finished frame."""
    import numba
    from distributed import get_worker

    from .core import bundled
    bundled.load_blender_libraries()            # before numba starts its threads
    numba.set_num_threads(_numba_threads())
    worker = get_worker()

    def announce(record: FrameRecord) -> None:
        worker.log_event(EVENTS, {"run": run_id, **dataclasses.asdict(record)})
    return frames_mod.render_chunk(job, frames, stamp, on_frame=announce)


@contextlib.contextmanager
def local_cluster(workers: int):
    """A cluster of ``workers`` processes on this machine, one Dask thread each, without a dashboard; its scratch
    folder is removed when it closes."""
    import dask
    from distributed import LocalCluster
    folder = tempfile.mkdtemp(prefix="multigenre-dask-")
    try:
        # The scheduler and the nannies keep their lock files in the temporary folder unless told otherwise, and
        # Blender makes its session folder in the workers' TMPDIR, which a stopped worker does not remove.
        with dask.config.set({**WORKER_CONFIG, "temporary-directory": folder}), LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                local_directory=folder, silence_logs=logging.ERROR, env={"TMPDIR": folder}) as cluster:
            yield cluster
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run(job: FrameJob, client, chunk_size: int | None = None, stream=sys.stderr,
        on_record: Callable | None = None) -> Summary:
    """Render the job's frames with a Dask ``client``; prints a progress line to ``stream`` (None: silent)."""
    from distributed import wait
    t0 = time.perf_counter()
    frames_mod.check_outputs(job)
    stamp = job.stamp()
    todo = frames_mod.frames_to_render(job, stamp)
    summary = Summary(up_to_date=[f for f in job.frames if f not in todo])
    workers = client.scheduler_info(n_workers=-1)["workers"].values()
    slots, summary.workers = sum(w["nthreads"] for w in workers), len(workers)
    run_id = uuid.uuid4().hex
    progress = _Progress(stream, len(todo), run_id)
    size = chunk_size or default_chunk_size(len(todo), slots)
    final: dict[int, FrameRecord] = {}
    pending = set()

    def submit(chunk: list[int], attempt: int):
        future = client.submit(render_task, job, chunk, stamp, run_id, pure=False,
                               key=f"multigenre-frames-{chunk[0]}-{chunk[-1]}-try{attempt}-{run_id[:8]}")
        pending.add(future)
        return future

    def collect(futures: dict) -> list[int]:
        """Wait for the tasks; returns the frames that have to be tried again."""
        again = []
        while futures:
            try:
                done, _ = wait(list(futures), timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = ()
            progress.update(client)
            for fut in done:
                chunk = futures.pop(fut)
                pending.discard(fut)
                if fut.status == "finished":
                    for record in fut.result():
                        final[record.frame] = record
                        if record.status == "failed":
                            again.append(record.frame)
                else:                        # the task itself was lost (its workers kept dying)
                    error = _one_line(fut.exception())
                    for f in chunk:
                        final[f] = FrameRecord(f, str(job.path(f)), "failed", error=error)
                    again.extend(chunk)
        return again

    try:
        again = collect({submit(c, 1): c for c in frames_mod.chunks(todo, size)})
        summary.retried = sorted(again)
        collect({submit([f], 2): [f] for f in summary.retried})
    except KeyboardInterrupt:
        client.cancel(list(pending))
        raise
    progress.update(client)
    progress.close()
    rendered_here = progress.rendered
    for f in todo:
        record = final.get(f)
        if record is None or record.status == "failed":
            summary.failed[f] = record.error if record else "no result"
        else:
            summary.rendered.append(f)
            if f not in rendered_here:       # rendered by a chunk whose worker died after writing it
                rendered_here[f] = record
        if on_record is not None and record is not None:
            on_record(record)
    summary.bakes_reused = sum(len(r.bakes_reused) for r in rendered_here.values())
    summary.seconds = time.perf_counter() - t0
    return summary


class _Progress:
    """A progress line over frames, from the frames the workers announce."""

    def __init__(self, stream, total: int, run_id: str) -> None:
        self.stream, self.total, self.run_id = stream, total, run_id
        self.rendered: dict[int, FrameRecord] = {}
        self.failed: set[int] = set()
        self.seen = 0

    def update(self, client) -> None:
        events = client.get_events(EVENTS)
        for _, msg in list(events)[self.seen:]:
            if msg.get("run") != self.run_id:
                continue
            record = FrameRecord(**{k: msg[k] for k in _RECORD_FIELDS if k in msg})
            if record.status == "rendered":
                self.rendered[record.frame] = record
                self.failed.discard(record.frame)
            elif record.status == "failed":
                self.failed.add(record.frame)
        self.seen = len(events)
        state = (len(self.rendered), len(self.failed))
        if self.stream is not None and self.total and state != getattr(self, "shown", None):
            self.shown = state
            done = len(self.rendered)
            bar = "#" * round(30 * done / self.total)
            self.stream.write(f"\rrendering [{bar:<30}] {done}/{self.total} frames"
                              f"{f', {len(self.failed)} failing' if self.failed else ''}   ")
            self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self.total:
            self.stream.write("\n")


def _one_line(exc: BaseException | None) -> str:
    if exc is None:
        return "the task was lost"
    return " ".join(str(exc).split()) or type(exc).__name__
