"""Every cell of a grid (``sb3-br reproduce``, ``sb3-br study``): on this machine's processes or as Ray tasks.

:func:`run_grid` skips each cell whose record exists, so a grid resumes in a fresh checkout from
the committed records alone, and records a finished run folder that has none yet. The cells train
through :func:`~sb3_br.zoo.lab.runs.run_one`: in this process, in worker processes that end with
it (:func:`~sb3_br.zoo.workers.worker_pool`), or as Ray tasks (``backend="ray"``,
:mod:`sb3_br.zoo.lab.ray_backend`) whose results this process writes, as the local backend does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from concurrent.futures import FIRST_COMPLETED, wait

from sb3_br.common.provenance import numerics_fingerprint
from sb3_br.zoo.lab.ray_backend import RayGrid, check_backend
from sb3_br.zoo.lab.runs import Record, RunSpec, read_done, read_record, run_one, write_record
from sb3_br.zoo.workers import worker_pool


def run_grid(specs: list[RunSpec], n_jobs: int = 1, device: str = "auto", report_only: bool = False,
             name: str = "reproduce", detail: str = "", backend: str = "local",
             ray_address: str | None = None, retrain_other_fingerprint: bool = False) -> dict[int, Record]:
    """Run every cell of ``specs`` without a record; return the records by cell index.

    A cell whose run folder finished (``done.json``) but has no record yet is recorded without
    training again. With ``report_only`` nothing trains: the cells without a record stay missing.
    With ``retrain_other_fingerprint`` a cell whose record was made with another numerics
    fingerprint than this machine's, or with none, trains again; its old record stays in place
    until the new run's record replaces it, so a run stopped halfway loses nothing.

    :param n_jobs: local worker processes (``backend="local"``), or the CPUs of the local Ray
        that ``backend="ray"`` starts without ``ray_address``
    :param name: the command, for the progress lines
    :param detail: appended to the first progress line (budget, output folder)
    :param backend: ``"local"`` (this machine's processes) or ``"ray"`` (one Ray task per cell,
        :mod:`sb3_br.zoo.lab.ray_backend`; the driver writes every file, as the local backend does)
    :param ray_address: ``HOST:PORT`` of a Ray cluster (``backend="ray"``); ``None``: a local Ray
    """
    from tqdm.auto import tqdm

    check_backend(backend, ray_address, need_ray=not report_only)
    records: dict[int, Record] = {}
    adopted = 0
    today = numerics_fingerprint() if retrain_other_fingerprint and not report_only else None
    foreign = 0  # cells whose record another fingerprint made: to be replaced by this machine's runs
    for i, spec in enumerate(specs):
        record = read_record(spec)
        if record is not None and today is not None and record.summary.fingerprint != today:
            foreign += 1
            continue
        if record is None and not report_only and read_done(spec) is not None:
            record, adopted = write_record(spec), adopted + 1
        if record is not None:
            records[i] = record
    pending = [] if report_only else [i for i in range(len(specs)) if i not in records]
    if report_only:
        print(f"{name}: report only: {len(records)} of {len(specs)} runs recorded in {specs[0].records}{detail}")
        return records
    with contextlib.ExitStack() as stack:
        ray_grid = stack.enter_context(RayGrid(ray_address, n_jobs)) if backend == "ray" and pending else None
        if ray_grid is not None:
            where = f"as Ray tasks on {ray_grid.where}"
        elif backend == "ray":
            where = "as Ray tasks"
        else:
            where = f"on {min(n_jobs, max(len(pending), 1))} process(es)"
        print(f"{name}: {len(specs)} runs ({len(records)} finished, skipped; {len(pending)} to run {where}), "
              f"records {specs[0].records}{detail}" + (f"; {adopted} finished run folder(s) recorded" if adopted else "")
              + (f"; {foreign} of them to replace a record of another fingerprint" if foreign else ""))
        # The bar only where someone watches; a log file gets the one line per run below.
        bar = tqdm(total=len(specs), initial=len(records), desc=name, unit="run", disable=not sys.stderr.isatty())
        start = time.time()

        def finished(i: int, record: Record) -> None:
            records[i] = record
            bar.update(1)
            s = record.summary
            bar.write(f"[{len(records)}/{len(specs)}] {specs[i].name}: d_ev {s.d_ev}, d_ex {s.d_ex}, "
                      f"{s.n_evaluations} evaluations, {s.wall_time_s or 0.0:.1f} s")

        try:
            if ray_grid is not None:
                # Each task trains on whatever machine it lands; this process writes its files.
                for i, record in ray_grid.run({i: specs[i] for i in pending}, device):
                    finished(i, record)
            elif n_jobs == 1 or len(pending) <= 1:
                for i in pending:
                    finished(i, run_one(specs[i], device))
            else:
                # The workers run on this machine: they store this process's fingerprint, computed once
                # here, instead of each spending the seconds of its own.
                fingerprint = numerics_fingerprint()
                # Spawned workers that end with this process (SIGTERM or kill -9): no run trains on unwatched.
                with worker_pool(min(n_jobs, len(pending))) as pool:
                    futures = {pool.submit(run_one, dataclasses.replace(specs[i], fingerprint=fingerprint), device,
                                           True): i for i in pending}
                    while futures:
                        done, _ = wait(futures, return_when=FIRST_COMPLETED)
                        for future in done:
                            finished(futures.pop(future), future.result())
        finally:
            bar.close()
    print(f"{name}: grid finished in {time.time() - start:.1f} s")
    return records
