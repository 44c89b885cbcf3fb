# SPDX-License-Identifier: BSD-3-Clause
"""The per-bag function of :func:`~nullspace_collision.fleet.map_bags` on a Dask cluster.

Imported only when a scheduler is given, so that no other command pays for importing
``distributed``. The workers need this package installed (the function is sent by reference
to its module) and must see the bags at the paths sent: relative paths are made absolute here,
so a cluster whose workers share this file system (or mount the bags at the same place) reads
them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import os
from typing import Any

from .exceptions import ConfigError, InvalidValue
from .fleet import Outcome, run_guarded

__all__ = ['SCHEDULER_TIMEOUT', 'connect', 'map_on_cluster']

#: Seconds to wait for a Dask scheduler to answer before giving up.
SCHEDULER_TIMEOUT = 10.0


def connect(address: str, timeout: float | None = None) -> Any:
    """Return a ``distributed.Client`` of the scheduler at ``address``.

    Raises:
        ConfigError: ``distributed`` is not installed.
        InvalidValue: no scheduler answers there within ``timeout`` seconds (default
            :data:`SCHEDULER_TIMEOUT`), or the address is malformed.
    """
    try:
        import distributed
    except ImportError as err:
        raise ConfigError(f'--scheduler: the Dask distributed package is not installed '
                          f'({err}); pip install "dask[distributed]"') from err
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend

    wait = SCHEDULER_TIMEOUT if timeout is None else timeout
    try:
        # The address checked first: a Client that fails on one hangs in its finaliser.
        scheme, location = parse_address(address)
        get_backend(scheme).get_address_host_port(location)
        return distributed.Client(address, timeout=f'{wait}s', set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError, NotImplementedError) as err:
        reason = ' '.join(str(err).split()) or type(err).__name__
        raise InvalidValue('--scheduler', repr(address),
                           f'the address of a reachable Dask scheduler, e.g. '
                           f'tcp://127.0.0.1:8786 ({reason})') from err


def map_on_cluster(function: Callable[..., Any], bags: Sequence[str], address: str,
                   done: Callable[[Outcome], Outcome]) -> dict[str, Outcome]:
    """Run ``function`` on each bag on the cluster at ``address``; return the outcomes by bag.

    Each bag is one task (``pure=False``: run even when an identical one ran before); the
    outcomes are passed to ``done`` as they arrive.
    """
    import distributed

    client = connect(address)
    results: dict[str, Outcome] = {}
    try:
        futures = {client.submit(run_guarded, function, bag, os.path.abspath(bag),
                                 pure=False): bag for bag in bags}
        for future in distributed.as_completed(list(futures), loop=client.loop):
            bag = futures[future]
            try:
                outcome = future.result()
            except Exception as err:  # a lost worker fails its bag only
                outcome = Outcome(bag, error=' '.join(
                    f'the cluster lost the task ({type(err).__name__}: {err})'.split()))
            results[bag] = done(outcome)
    finally:
        client.close()
    return results
