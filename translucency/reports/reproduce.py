"""``translucency reproduce``: the paper at its own count in one command and one folder.

A preset over :func:`translucency.reports.pipeline.run_pipeline`: 100 materials on Lucy (with
``--data``), Table 2 against the Armadillo, the Bunny, the sphere and the cube (thickness-matched),
128 px stimuli whose samples are chosen by a noise target, a 12 x 12 grid inverse-rendered at every
point inside the hull, known-material recovery, and Figure 3 judged again without render noise. It
runs the stimuli, manifold and reproduction steps (and, given ``metric_weights``, the metrics step:
every metric's matrix, the ``learned`` one's among them) and writes, beside the report, the run's summary
``DIR/paper-count.json`` (:data:`SUMMARY_NAME`), from which
:func:`translucency.reports.reproduction_page.write_reproduction_page` makes docs/reproduction.md.

A killed run resumes: the renders come from the render cache, the grid points, known materials
and judgements from their point files under ``DIR/work``. ``wall_s`` is the sum of every
invocation's wall seconds (``DIR/reproduce-runs.json``); an invocation that ended without running
its ``finally`` (SIGKILL, power loss) is counted in ``unrecorded_invocations``.
"""

from __future__ import annotations

import os
import platform
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Sequence

from .._io import atomic_write_json, ensure_writable_dir, mark_run_started
from .._signals import note_sigterm, sigterm_received
from ..errors import TranslucencyError
from .presets import REPRODUCE_DEFAULTS, RUNS_NAME, SUMMARY_NAME
from .ops import PIPELINE_OPS, PipelineOps
from .pipeline import (
    PAPER_CONFIG,
    PAPER_MESHES,
    PhaseClock,
    PipelineConfig,
    Step,
    check_config,
    configure,
    run_pipeline,
    select_steps,
)

__all__ = [
    "REPRODUCE_DEFAULTS",
    "NOISE_TARGET_REASON",
    "SUMMARY_NAME",
    "RUNS_NAME",
    "REPRODUCE_STEPS",
    "reproduce_config",
    "reproduce_steps",
    "run_reproduce",
]

#: The steps a reproduction runs (the metrics, studies, matching and analysis steps add nothing it reports).
REPRODUCE_STEPS = ("stimuli", "manifold", "reproduction")

#: Why that noise target (printed in the summary and on the page).
NOISE_TARGET_REASON = (
    "noise ratio sqrt(2 v) / D <= 0.5 (docs/noise.md): two renders of one stimulus at most half as far apart as the "
    "median distance between two of the set's materials under the same lighting. At 32 spp on Lucy at 128 px the "
    "median ratio was 0.64-1.35 by lighting (docs/reproduction-history.md), so the Eq. 3 targets carried as much noise "
    "as the differences Figure 3 compares; distances are debiased under the toolkit method, and Figure 3 is judged again "
    "by the debiased estimator, so the target only has to keep the targets' own noise well below a material step; "
    "256 spp bounds the cost of the stimuli that would need more (how many: the summary's spp_detail.above_target)"
)


def reproduce_config(
    *, data_dir: str | os.PathLike | None = None, geometry: str | None = None, **overrides: Any
) -> PipelineConfig:
    """The configuration of a reproduction: :data:`REPRODUCE_DEFAULTS` at the paper scale, then
    ``overrides`` (None values ignored).

    Raises
    ------
    TranslucencyError
        Neither ``data_dir`` with ``meshes/lucy.obj`` (the paper's reference geometry) nor ``geometry``.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    if geometry is None:
        lucy = Path(data_dir) / "meshes" / PAPER_MESHES["reference"] if data_dir is not None else None
        if lucy is None or not lucy.is_file():
            raise TranslucencyError(
                f"reproduce needs the paper's reference geometry: --data DIR with meshes/{PAPER_MESHES['reference']}"
                + (f" ({lucy} not found)" if lucy is not None else "")
                + ", or --geometry NAME|PATH"
            )
    else:
        given["geometry"] = geometry
    settings = {**REPRODUCE_DEFAULTS, **given}
    if "known_hires" not in given:  # the default's 2 again at 512 px are of the known ones: fewer when --known is
        settings["known_hires"] = min(int(settings["known_hires"]), int(settings["known"]))
    # The 2AFC study is not run here, but the configuration must stay valid for a small --count.
    settings.setdefault("study_materials", min(PAPER_CONFIG.study_materials, int(settings["materials"])))
    return configure("paper", data_dir=data_dir, invert=True, label="reproduce", **settings)


def _runs(out: Path) -> list[dict[str, Any]]:
    import json

    path = out / RUNS_NAME
    if not path.is_file():
        return []
    try:
        runs = json.loads(path.read_text())
    except ValueError as exc:
        raise TranslucencyError(f"{path} is not JSON ({exc}): move it away to restart the wall-time count") from None
    return runs if isinstance(runs, list) else []


def _summed(runs: Sequence[dict[str, Any]], field: str) -> dict[str, float]:
    """``field`` (a name -> seconds mapping) summed over the invocations that recorded it."""
    totals: dict[str, float] = {}
    for run in runs:
        for name, seconds in (run.get(field) or {}).items():
            totals[name] = round(totals.get(name, 0.0) + float(seconds), 2)
    return totals


def _noise_reason(config: PipelineConfig) -> str:
    """Why the run has the samples it has (the defaults' reason, or what the command line changed)."""
    if config.noise_target is None:
        return "no noise target: the fixed spp given on the command line"
    if (config.noise_target, config.max_spp) == (REPRODUCE_DEFAULTS["noise_target"], REPRODUCE_DEFAULTS["max_spp"]):
        return NOISE_TARGET_REASON
    return (
        f"noise target {config.noise_target:g} with at most {config.max_spp} spp, given on the command line "
        f"(the default, {REPRODUCE_DEFAULTS['noise_target']:g} up to {REPRODUCE_DEFAULTS['max_spp']} spp, and why: "
        "docs/noise.md)"
    )


def _terminate(signum: int, frame: Any) -> None:
    note_sigterm(signum)
    raise SystemExit(128 + signum)


def _stop_reason(exc: BaseException) -> str:
    """How an invocation ended early: SIGTERM, whatever a library made of its exception, or the error's type."""
    if sigterm_received():
        return "stopped: SIGTERM"
    return f"stopped: {type(exc).__name__}"


def reproduce_steps(config: PipelineConfig) -> tuple[Step, ...]:
    """The steps a reproduction runs: :data:`REPRODUCE_STEPS`, and with ``metric_weights`` the
    metrics step too (every metric's matrix, the ``learned`` one's among them), in pipeline order."""
    return select_steps(REPRODUCE_STEPS + (("metrics",) if config.metric_weights is not None else ()))


def run_reproduce(
    config: PipelineConfig,
    out_dir: str | os.PathLike,
    *,
    command: Sequence[str] | None = None,
    show_progress: bool | None = None,
    log: Any = None,
    ops: PipelineOps = PIPELINE_OPS,
) -> dict[str, Any]:
    """Run the reproduction into ``out_dir`` (resuming what is there) and write ``paper-count.json``
    (``ops``: what the steps render, fit and recover with, :func:`~translucency.reports.pipeline.run_pipeline`'s).

    Returns
    -------
    dict
        ``out``, ``summary`` (the path of paper-count.json), ``report``, ``wall_s`` (all
        invocations), ``seconds`` (per step, this invocation) and the summary's main fields.
    """
    import json

    steps = reproduce_steps(config)
    check_config(config, steps)  # before the marker and the runs file: a refused run writes nothing
    out = ensure_writable_dir(out_dir)
    runs = _runs(out)
    this = {
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "finished": None,
        "wall_s": None,
        "command": list(command) if command is not None else None,
    }
    runs.append(this)
    mark_run_started(
        out, default="reproduce"
    )  # before the runs file: a folder with it and no marker is not a reproduction's
    atomic_write_json(out / RUNS_NAME, runs)
    t0 = time.perf_counter()
    # `kill PID` (SIGTERM) ends the run through the finally below, so its wall time is kept too; the
    # command line has its own handler (one "terminated" line), a Python caller gets this one.
    previous = (
        signal.signal(signal.SIGTERM, _terminate)
        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
        else None
    )
    # this invocation's records, read here even when it is stopped: a resumed run's breakdown keeps them
    clock, timings = PhaseClock(), {}
    try:
        result = run_pipeline(
            config, out, steps=steps, show_progress=show_progress, log=log, phases=clock, timings=timings, ops=ops
        )
        this["finished"] = "ok"
    except BaseException as exc:  # Ctrl-C and SIGTERM-as-SystemExit too: the time spent is kept
        this["finished"] = _stop_reason(exc)
        raise
    finally:
        # the steps it finished and the parts so far (of a stopped one too; a SIGKILL records nothing)
        this["step_seconds"], this["phase_seconds"] = dict(timings), dict(clock.totals)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        this["wall_s"] = round(time.perf_counter() - t0, 1)
        this["ended"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        atomic_write_json(out / RUNS_NAME, runs)
    from .steps.reproduction import SUMMARY_FILE

    step_summary = json.loads((out / "work" / SUMMARY_FILE).read_text())
    summary = {
        **{k: step_summary[k] for k in ("materials", "resolution", "spp")},
        "wall_s": round(sum(float(r["wall_s"]) for r in runs if r.get("wall_s") is not None), 1),
        "method": step_summary["method"],
        **{k: v for k, v in step_summary.items() if k not in ("materials", "resolution", "spp", "method")},
        "noise_target_reason": _noise_reason(config),
        "invocations": len(runs),
        "unrecorded_invocations": sum(1 for r in runs if r.get("wall_s") is None),
        "seconds_last_invocation": dict(timings),
        # what the time went to, summed over the invocations that recorded it (all but a SIGKILLed one)
        "step_seconds": _summed(runs, "step_seconds"),
        "phase_seconds": _summed(runs, "phase_seconds"),
        "timed_invocations": sum(1 for r in runs if r.get("phase_seconds") is not None),
        "command": list(command) if command is not None else None,
        "finished": this["ended"],
        "host": {"cpus": os.cpu_count(), "python": sys.version.split()[0], "platform": platform.platform()},
    }
    path = atomic_write_json(out / SUMMARY_NAME, summary)
    return {
        "out": str(out),
        "summary": str(path),
        "report": result["report"],
        "wall_s": summary["wall_s"],
        "seconds": result["seconds"],
        "materials": summary["materials"],
        "d_p": summary["d_p"],
        "table2": summary["table2"],
        "figure3": summary["figure3"],
        "known": summary["known"],
        "known_hires": summary["known_hires"],
    }
