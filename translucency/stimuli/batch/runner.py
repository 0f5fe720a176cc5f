"""``_Runner``: renders (or fetches from the render cache) batches of parts, in this process, on
local worker processes or on dask workers, and stores each part as soon as it arrives."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..._dask import EXTRA_MISSING, dask_client
from ..._progress import progress
from ...errors import StimulusError, TranslucencyError
from ..cache import RenderCache, description_key
from ..parts import PARTS, StimulusParts
from ..render import part_seed
from ..workers import render_part, render_pool, result_of

__all__: list[str] = []  # private to the batch (tests make one to check its errors)


class _Runner:
    """Renders (or fetches from the cache) batches of parts, in-process or on dask workers."""

    def __init__(
        self, cache: RenderCache, variant: str, scheduler: Any, show_progress: bool | None, workers: int = 1
    ) -> None:
        self.cache = cache
        self.variant = variant
        self.workers = workers
        self.show_progress = show_progress
        self.parts_rendered = 0
        self.render_seconds = 0.0
        self.client = None
        self._own_client = False
        if scheduler is not None:
            try:
                from distributed import Client
            except ImportError:  # pragma: no cover
                raise StimulusError(EXTRA_MISSING) from None
            if isinstance(scheduler, Client):
                self.client = scheduler
            else:
                self.client = dask_client(scheduler, StimulusError)
                self._own_client = True

    def close(self) -> None:
        if self._own_client and self.client is not None:
            self.client.close()

    def run(self, work: list[tuple[StimulusParts, int]]) -> None:
        """Add one batch of ``part_spp`` samples to every part of each listed stimulus."""
        jobs = []  # (stimulus, part index, key, spp, seed)
        for s, part_spp in work:
            batch = len(s.batches)
            s.batches.append(int(part_spp))
            for h in range(PARTS):
                part = PARTS * batch + h
                seed = part_seed(s.seed, part)
                key = description_key({**s.base, "spp": int(part_spp), "seed": seed, "part": part})
                jobs.append((s, h, key, int(part_spp), seed))
        results: dict[int, np.ndarray] = {}
        missing = []
        for i, (s, _h, key, _n, _seed) in enumerate(jobs):
            hit = self.cache.get(key)
            if hit is None:
                missing.append(i)
            else:
                results[i] = hit[0]
                s.cached_parts += 1
                s.seconds += float(hit[1].get("seconds", 0.0))
        if missing:
            self._render(jobs, missing, results)
        for i, (s, h, *_rest) in enumerate(jobs):
            s.parts[h].append(results[i])

    def _store(self, job, image: np.ndarray, seconds: float) -> None:
        s, h, key, n, seed = job
        self.cache.put(key, image, {**s.base, "spp": n, "seed": seed, "seconds": seconds, "stimulus_id": s.stimulus_id})
        s.seconds += seconds
        s.rendered_parts += 1
        self.parts_rendered += 1
        self.render_seconds += seconds

    def _render(self, jobs, missing, results) -> None:
        bar = progress(range(len(missing)), total=len(missing), desc="rendering", enabled=self.show_progress)
        ticks = iter(bar)
        if self.client is None and (self.workers == 1 or len(missing) == 1):
            for i in missing:
                s, _h, _key, n, seed = jobs[i]
                image, seconds, _ = render_part(s.scene, n, seed, self.variant)
                self._store(jobs[i], image, seconds)
                results[i] = image
                next(ticks, None)
        elif self.client is None:
            from concurrent.futures import as_completed

            pool = render_pool(self.workers, self.variant)
            futures = {pool.submit(jobs[i][0].scene, jobs[i][3], jobs[i][4]): i for i in missing}
            self._gather(
                jobs, futures, as_completed, lambda future, job: result_of(future), results, ticks, stop=pool.abandon
            )
        else:
            from distributed import as_completed

            futures = {
                self.client.submit(render_part, jobs[i][0].scene, jobs[i][3], jobs[i][4], self.variant, pure=False): i
                for i in missing
            }
            self._gather(jobs, futures, as_completed, self._dask_result, results, ticks)
        close = getattr(bar, "close", None)
        if close:
            close()

    def _gather(self, jobs, futures, as_completed, result, results, ticks, stop=None) -> None:
        """Store each render as it arrives (in this process only: a worker that dies writes nothing);
        the renders not yet started are cancelled when one fails or the command is stopped (by
        ``stop()``, the local pool's :meth:`~translucency.stimuli.workers.RenderPool.abandon`, which
        cancels them itself; else each future)."""
        try:
            for future in as_completed(list(futures)):
                i = futures[future]
                image, seconds, _ = result(future, jobs[i])
                self._store(jobs[i], image, seconds)
                results[i] = image
                next(ticks, None)
        except BaseException:
            if stop is not None:
                stop()
            raise
        finally:
            if stop is None:
                for future in futures:
                    future.cancel()

    def _dask_result(self, future, job) -> tuple[np.ndarray, float, str]:
        try:
            image, seconds, used = future.result()
        except TranslucencyError:
            raise
        except Exception as exc:
            raise StimulusError(f"render of {job[0].stimulus_id} failed on a dask worker: {exc}") from None
        if used != self.variant:
            raise StimulusError(
                f"dask worker rendered with variant {used}, not {self.variant}: install libllvm19 on the workers "
                "or pass --variant scalar_rgb"
            )
        return image, seconds, used
