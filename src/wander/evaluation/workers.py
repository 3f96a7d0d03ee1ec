"""Worker processes for the evaluation's parallel jobs (the study, its
robustness sweep, the sensitivity sweep, the PBO benchmark).

Each worker computes on one core, so its linear algebra runs on one thread:
the BLAS library's own threads on top only contend for the same cores, and
on the optimizer's small matrices they cost more than they give (measured on
this project's 2-core machine: the robustness sweep of 4 subjects took 14.2 s
of CPU with them and 6.9 s without, for the same 7 s of wall time). The
limit must be in the environment before numpy loads, so the workers are
started fresh (spawn) with it.

A simulation job allocates a few small objects a step for hours of simulated
walking, and the cyclic garbage collector's passes would scan everything the
process holds each time (its imported modules are most of it): ``settled``,
at a job's start, freezes what is there, so the passes scan the job's own
objects, and lets the youngest generation grow to a few thousand objects
before a pass (Python's default is 700; the older two are passed over every
20 passes of the one younger, against 10). Measured by instruction count on
three tuning trials and 30 s of a recorded evaluation walk (5.70 G
instructions before this project's 2026-12-24 speed-up): the freeze, with
the collection before it, takes 1.2 % of that off; the threshold 2.5 % more
(5,000: 2.7 %, 20,000: 2.3 %, 100,000: 1.7 %, each against the same walk).
"""

from __future__ import annotations

import gc
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

YOUNG_OBJECTS = 5000  # allocations between the collector's passes over the youngest objects
SINGLE_THREAD = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}


def worker_pool(workers: int, **kwargs) -> ProcessPoolExecutor:
    """A process pool of ``workers`` (at least one), each single-threaded."""
    for name, value in SINGLE_THREAD.items():
        os.environ.setdefault(name, value)  # inherited by the spawned workers
    return ProcessPoolExecutor(max_workers=max(1, workers), mp_context=multiprocessing.get_context("spawn"),
                               **kwargs)


def settled() -> None:
    """At a long job's start in a worker: collect once, then keep what the
    process holds now (modules, the previous job's results that are still
    referenced) out of the collector's later passes. A process that runs a
    job itself (``study.run_subject``) is settled the same way: its
    collector passes over the young less often from then on, nothing else."""
    gc.collect()
    gc.freeze()
    gc.set_threshold(YOUNG_OBJECTS, 20, 20)
