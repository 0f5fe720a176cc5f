"""The acceptance test's early look (or another sequential rule) replayed on kept runs' recorded replicates (issue 29).

Every row of a kept ``invert_tested.py`` JSON whose recipe ran an acceptance test records the
corrected difference of each replicate it drew (``acceptance.differences``). The sequential test
of ``--recipe`` (default: the shipped ``verified``, whose test stops for futility after one and
after two replicates, looks after two and after three at alpha 0.01 and tests the rest at 0.0375;
or a benchmark baseline's, by name) is replayed on those same draws: which rows it accepts, after how
many replicates, against the decision the run made. Replicates it would not draw are
priced at the row's own measured seconds per replicate (its ``acceptance`` phase / replicates),
in the row's units (its ``units`` / ``wall``). Nothing is rendered: the replay is exact for the
rows whose test drew at least as many replicates as the replayed test needs.

    .venv/bin/python benchmarks/early_look_replay.py FILE:RECIPE [FILE:RECIPE ...] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def replay(rows: list[dict], test) -> dict:
    from translucency.manifold.inverse.acceptance import sequential_acceptance

    out = {"rows": [], "tested": 0, "accepted_before": 0, "accepted_after": 0, "changed": 0, "units_saved": 0.0}
    for row in rows:
        acc = row.get("acceptance") or {}
        drawn = acc.get("differences") or []
        if len(drawn) < 2:
            continue  # the result was the start: nothing tested, nothing to replay
        decision, used = sequential_acceptance(test, lambda r, d=drawn: d[r])
        seconds_per = row["phase_seconds"]["acceptance"] / len(drawn)
        saved = (len(drawn) - len(used)) * seconds_per * row["units"] / row["wall"]
        out["tested"] += 1
        out["accepted_before"] += bool(acc["accepted"])
        out["accepted_after"] += bool(decision.accepted)
        out["changed"] += bool(acc["accepted"]) != bool(decision.accepted)
        out["units_saved"] += saved
        out["rows"].append(
            {
                "point": row["point"],
                "replicates_before": len(drawn),
                "replicates_after": len(used),
                "accepted_before": bool(acc["accepted"]),
                "accepted_after": bool(decision.accepted),
                "accepted_early": bool(decision.accepted_early),
                "p_before": acc["p_value"],
                "units_saved": saved,
            }
        )
    out["points"] = len(rows)
    out["units_saved_per_point"] = out["units_saved"] / max(1, len(rows))
    out["units_mean_before"] = sum(r["units"] for r in rows) / max(1, len(rows))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="FILE:RECIPE")
    parser.add_argument("--recipe", default="verified", help="the recipe whose acceptance test is replayed")
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)

    from translucency.manifold.inverse import get_recipe
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    test = get_recipe(BASELINE_RECIPES.get(args.recipe) or args.recipe).accept
    result = {
        "command": "python benchmarks/early_look_replay.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "test": {k: getattr(test, k) for k in test.__dataclass_fields__},
        "runs": {},
    }
    for spec in args.runs:
        path, _, recipe = spec.rpartition(":")
        rows = [r for r in json.loads(Path(path).read_text())["rows"] if r["recipe"] == recipe]
        r = replay(rows, test)
        result["runs"][spec] = r
        print(
            f"{spec}: {r['points']} points, {r['tested']} tested; accepted {r['accepted_before']} -> "
            f"{r['accepted_after']} ({r['changed']} changed); early at "
            f"{sum(x['accepted_early'] for x in r['rows'])}; saved {r['units_saved_per_point']:.2f} units per point "
            f"of {r['units_mean_before']:.1f}"
        )
    if args.json_out:
        args.json_out.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
