"""Many (trial, controller) pairs of a campaign in one dask task.

A compiled trial (generated C on the DEM plant) takes a few milliseconds, about what dask
spends handing one task to a worker and its result back; a campaign on the compiled path
therefore sends up to :func:`batch_size` consecutive pairs per task (:func:`batches`: one
pair per task at first, doubling). The task runs them one after
the other in one process (:func:`run_batch`): the structure's compiled function, loaded
once per worker process, serves every trial of the batch with that trial's own numbers, and
each row is exactly the row :func:`~sim.campaign.trial.run_trial` gives for its pair alone
(the batch calls it), with its verdict from :func:`sim.evaluation.outcome.classify_log`.

A batch is one task to the cluster: when its worker dies, the runner resubmits its pairs,
each as a task of its own (:mod:`.runner`), so a lost batch is rerun or left missing, never
recorded as failures. The Python loop (about a second per trial) keeps one pair per task.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from itertools import islice
from typing import Any

from pin_dem.sim.campaign.spec import CampaignSpec

#: the most pairs in one task (a batch of compiled 4 s runs takes about 0.2 s)
MAX_BATCH = 16
#: backends whose trials are slow enough for one pair per task
SLOW_BACKENDS = ("python", "reference")


def compiled_campaign(spec: CampaignSpec) -> bool:
    """Whether ``spec``'s trials run on the compiled path: a compiled backend (or ``auto``)
    with the ``[fast]`` extra installed and a base scenario the compiled period runs (a
    trial's draw changes its numbers, never its structure)."""
    if spec.backend in SLOW_BACKENDS:
        return False
    from pin_dem.sim.loop.compiled import available

    if available() is not None:
        return False
    from pin_dem.sim.loop.compiled.period import unsupported
    from pin_dem.sim.setup.build import build

    try:
        return unsupported(build(spec.base)) is None
    except Exception:  # a base that does not build: each trial says why in its row
        return False


def batch_size(compiled: bool, to_run: int, window: int) -> int:
    """Pairs per task: one for the Python loop; on the compiled path enough to keep dask's
    share small, at most :data:`MAX_BATCH`, and few enough that the ``window`` of tasks in
    flight is filled about twice over (both workers busy to the end of the campaign)."""
    if not compiled:
        return 1
    return max(1, min(MAX_BATCH, math.ceil(to_run / (2 * max(window, 1)))))


def batches(pairs: Iterator[tuple[int, str]], size: int, window: int = 1
            ) -> Iterator[list[tuple[int, str]]]:
    """Consecutive runs of pairs, lazily: the first ``window`` tasks one pair each (the
    first rows come as soon as without batches, whatever ``--trials``), the next ``window``
    two, then four..., up to ``size`` (the last one shorter)."""
    k = 0
    while True:
        batch = list(islice(pairs, min(size, 2 ** min(k // max(window, 1), 30))))
        if not batch:
            return
        yield batch
        k += 1


def task_key(campaign_id: str, batch: Sequence[tuple[int, str]], attempt: int) -> str:
    """The dask key of a task: ``pin-dem-mc-ID-TRIAL-CONTROLLER`` for one pair, with
    ``-bN`` before the first pair's trial for a batch of N, ``-rK`` after a resubmission."""
    t, c = batch[0]
    size = f"b{len(batch)}-" if len(batch) > 1 else ""
    return f"pin-dem-mc-{campaign_id}-{size}{t:07d}-{c}" + (f"-r{attempt}" if attempt else "")


def run_batch(run_trial: Callable[..., dict[str, Any]], base: Any, seed: int,
              pairs: Sequence[tuple[int, str]], backend: str, n_links: int
              ) -> list[dict[str, Any]]:
    """The rows of ``pairs``, in order: ``run_trial(base, seed, trial, controller, backend,
    n_links)`` for each (:func:`~sim.campaign.trial.run_trial`, handed in by the runner).
    A trial's own failure is its row; an exception out of here is the cluster's."""
    return [run_trial(base, seed, t, c, backend, n_links) for t, c in pairs]
