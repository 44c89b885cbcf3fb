# SPDX-License-Identifier: BSD-3-Clause
"""Many bags at once: which bags the arguments name, and one function run over each of them.

:func:`expand_bags` turns command-line arguments into bags: a bag (a directory with
``metadata.yaml`` or ``.mcap`` files, or an ``.mcap`` file) is one bag; a directory that is not
a bag stands for the bags below it; a glob (``fleet/*/run_*``) for the bags it matches.

:func:`map_bags` runs one picklable function on each bag and gathers what it returns in the
order of the bags: in this process (``jobs=1``), in ``jobs`` worker processes
(:class:`concurrent.futures.ProcessPoolExecutor`), or on a Dask distributed cluster
(``scheduler=ADDRESS``; ``distributed`` is imported only then). Each bag is independent: one
that fails (unreadable, truncated, not a recording of the arm) gives an :class:`Outcome` with
its one-line error and the others go on. The function runs on the same inputs in every mode,
so the figures do not depend on where it ran.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
import concurrent.futures
import contextlib
from dataclasses import dataclass
import glob
import multiprocessing
import os
from pathlib import Path
from typing import Any

from .exceptions import InvalidValue, NullspaceCollisionError
from .progress import Progress
from .values import is_number

__all__ = [
    'WORKER_ENVIRON',
    'Outcome',
    'check_jobs',
    'default_jobs',
    'expand_bags',
    'is_bag',
    'map_bags',
    'names_one_bag',
    'run_guarded',
]

_GLOB = frozenset('*?[')

#: The environment of the worker processes, set before they import numpy: one BLAS thread
#: each, as Dask's nanny gives its workers (``distributed.nanny.pre-spawn-environ``). Two
#: forked workers keep the BLAS threads numpy started in the parent, and their threads wait
#: for work on the cores the other worker needs: over 20 bags of 5 minutes on 2 cores, two
#: fresh workers with one BLAS thread each took 18.4 s and 36.4 s of CPU, two forked ones
#: 19.9 s and 39.5 s (``bench/fleet.py``, ``two_workers_in_process``), the imports each fresh
#: interpreter makes again included.
WORKER_ENVIRON: Mapping[str, str] = {'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
                                     'OPENBLAS_NUM_THREADS': '1'}


# -- which bags --------------------------------------------------------------------------------
def is_bag(path: Path) -> bool:
    """Return whether ``path`` is a bag as the reader opens it (a directory that is one too)."""
    if path.is_file():
        return path.suffix == '.mcap' or path.name == 'metadata.yaml'
    if path.is_dir():
        return (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))
    return False


def _bags_below(folder: Path) -> Iterator[Path]:
    """Yield the bags below ``folder`` (not itself a bag), sorted, without entering a bag."""
    for entry in sorted(folder.iterdir()):
        if entry.is_dir():
            if is_bag(entry):
                yield entry
            else:
                yield from _bags_below(entry)


def expand_bags(arguments: Sequence[str]) -> list[str]:
    """Return the bags that ``arguments`` name, each once, in the order given.

    Args:
        arguments: bag paths, directories holding bags, or globs.

    Returns:
        The bags. An argument that names nothing that exists and is no glob is returned as it
        is (reading it reports the missing bag, as with one bag); so is a directory without
        a bag below it (reading it says it is not a bag).

    Raises:
        InvalidValue: no bag matches a glob.
    """
    found: list[str] = []
    for argument in arguments:
        if _GLOB.intersection(argument) and not Path(argument).exists():
            matches = [Path(m) for m in sorted(glob.glob(argument))]
            bags = [str(m) for m in matches if is_bag(m)]
            bags += [str(b) for m in matches if m.is_dir() and not is_bag(m)
                     for b in _bags_below(m)]
            if not bags:
                raise InvalidValue('BAG', repr(argument), 'a glob that matches at least one bag')
            found += bags
        elif Path(argument).is_dir() and not is_bag(Path(argument)):
            found += [str(b) for b in _bags_below(Path(argument))] or [argument]
        else:
            found.append(argument)
    seen: set[str] = set()
    unique = []
    for bag in found:
        key = os.path.realpath(bag)
        if key not in seen:
            seen.add(key)
            unique.append(bag)
    return unique


def names_one_bag(arguments: Sequence[str], bags: Sequence[str]) -> bool:
    """Return whether the arguments are one path that stands for itself (one bag as before).

    A glob or a directory of bags names a set, even when it holds one bag.
    """
    return len(arguments) == 1 and list(bags) == list(arguments)


# -- running over them -------------------------------------------------------------------------
@dataclass(frozen=True)
class Outcome:
    """What the per-bag function gave for one bag.

    Attributes:
        bag: the bag, as the arguments named it.
        value: what the function returned (None when it failed).
        error: the one-line reason it failed, or None.
    """

    bag: str
    value: Any = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the function returned."""
        return self.error is None


def run_guarded(function: Callable[..., Any], bag: str, where: str | None = None,
                progress: Progress | None = None) -> Outcome:
    """Return ``function(where or bag, progress)`` as an :class:`Outcome`, a failure included.

    Errors of this package and of the file system give their message; anything else (a
    defect, or a bag that breaks a library) its type and message, on one line.
    """
    try:
        return Outcome(bag, function(where or bag, progress))
    except (NullspaceCollisionError, OSError) as err:
        return Outcome(bag, error=' '.join(str(err).split()))
    except Exception as err:  # one bad bag must not stop the others
        return Outcome(bag, error=' '.join(f'{type(err).__name__}: {err}'.split()))


def default_jobs() -> int:
    """Return the number of CPUs this process may use (the default of ``--jobs``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_jobs(jobs: int | None) -> int:
    """Return the number of worker processes ``jobs`` asks for (None: :func:`default_jobs`).

    Raises:
        InvalidValue: not a whole number >= 1.
    """
    if jobs is None:
        return default_jobs()
    if not is_number(jobs, integer=True) or jobs < 1:
        raise InvalidValue('--jobs', jobs, 'a number of processes >= 1')
    return int(jobs)


def map_bags(function: Callable[..., Any], bags: Sequence[str], *, jobs: int | None = None,
             scheduler: str | None = None, progress: Progress | None = None,
             samples: Callable[[Any], int] | None = None) -> list[Outcome]:
    """Run ``function(bag, progress)`` on every bag; return the outcomes in the bags' order.

    Args:
        function: a picklable callable (a module-level function, or a
            :func:`functools.partial` of one with picklable arguments) taking the bag's path
            and a :class:`~nullspace_collision.progress.Progress` or None.
        bags: the bags.
        jobs: worker processes (>= 1; 1 runs in this process; None: :func:`default_jobs`).
        scheduler: a Dask scheduler's address (``tcp://host:8786``) to run on instead.
        progress: the progress line (bags done; the running bag's own lines with ``jobs=1``).
        samples: returns the samples of a value, for the progress line.

    Raises:
        InvalidValue: ``jobs`` < 1, or the scheduler cannot be reached.
        ConfigError: ``scheduler`` given and ``distributed`` is not installed.
    """
    jobs = check_jobs(jobs)
    bar = Progress(False) if progress is None else progress
    tally = _Tally(len(bags), bar, samples)
    if scheduler is not None:
        from .fleet_dask import map_on_cluster

        results = map_on_cluster(function, bags, scheduler, tally.add)
    elif jobs == 1 or len(bags) == 1:
        results = {}
        for bag in bags:
            results[bag] = tally.add(run_guarded(function, bag, progress=bar))
    else:
        results = _map_processes(function, bags, min(jobs, len(bags)), tally.add)
    bar.close()
    return [results[bag] for bag in bags]


class _Tally:
    """Counts the outcomes and shows them on the progress line."""

    def __init__(self, total: int, bar: Progress, samples: Callable[[Any], int] | None) -> None:
        self.total, self.bar, self.samples_of = total, bar, samples
        self.done = self.failed = self.samples = 0
        bar.bags(0, total)

    def add(self, outcome: Outcome) -> Outcome:
        self.done += 1
        if outcome.ok:
            self.samples += self.samples_of(outcome.value) if self.samples_of else 0
        else:
            self.failed += 1
        self.bar.bags(self.done, self.total, failed=self.failed, samples=self.samples)
        return outcome


def _map_processes(function: Callable[..., Any], bags: Sequence[str], jobs: int,
                   done: Callable[[Outcome], Outcome]) -> dict[str, Outcome]:
    """Run the bags in ``jobs`` worker processes; return the outcomes by bag.

    The workers are fresh interpreters (``spawn``) with :data:`WORKER_ENVIRON`; as with any
    such pool, a script that calls this needs the ``if __name__ == '__main__':`` guard.
    """
    results: dict[str, Outcome] = {}
    context = multiprocessing.get_context('spawn')
    with _environ(WORKER_ENVIRON), concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(run_guarded, function, bag): bag for bag in bags}
        for future in concurrent.futures.as_completed(futures):
            bag = futures[future]
            try:
                outcome = future.result()
            except Exception as err:  # a worker that died (killed, out of memory) fails its bag
                outcome = Outcome(bag, error=' '.join(
                    f'the worker process failed ({type(err).__name__}: {err})'.split()))
            results[bag] = done(outcome)
    return results


@contextlib.contextmanager
def _environ(values: Mapping[str, str]) -> Iterator[None]:
    """Set environment variables for the block (for the processes it starts), then restore."""
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
