"""The power of Figure 3's per-point judge, from a kept run's judgements (issue 30: the judge's
samples are a choice with a stated power).

A kept ``invert_tested.py`` JSON holds, per point and recipe, each judge seed's errors of the
returned (or the optimiser's) parameters and of Eq. 5 under common seeds. Their per-seed
differences' standard deviation, over the points where the two parameters differ, is the noise
the paired t-test has to see through. With its median, :class:`statsmodels.stats.power.TTestPower`
gives the two-sided paired t-test's power at ``--alpha`` for each number of seeds and true
difference asked, and the smallest difference it detects with 80 % power. Other numbers of
seeds use the same standard deviation; other sample counts scale it by sqrt(judge spp / spp)
(render noise falls as one over the square root of the samples): both projections, only the
run's own seeds and spp are "as run".

    .venv/bin/python benchmarks/judge_power.py FILE [--seeds 4,8] [--deltas 0.02,0.05,0.1]
        [--spp 128,256] [--alpha 0.05] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


def spreads(rows: list[dict], key: str) -> list[float]:
    """Per row, the standard deviation of its seeds' differences (first minus second error of each
    pair), where the two parameters differ (not all differences 0)."""
    out = []
    for row in rows:
        pairs = row.get(key) or []
        d = np.array([a - b for a, b in pairs], dtype=float)
        if len(d) >= 2 and np.any(d != 0):
            out.append(float(np.std(d, ddof=1)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--seeds", default="4,8")
    parser.add_argument("--deltas", default="0.02,0.05,0.1")
    parser.add_argument("--spp", default="128,256")
    parser.add_argument("--alpha", type=float, default=0.05)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)
    from statsmodels.stats.power import TTestPower

    data = json.loads(args.run.read_text())
    judge_spp = int(data["scale"]["judge_spp"])
    seeds = [int(s) for s in args.seeds.split(",")]
    deltas = [float(d) for d in args.deltas.split(",")]
    spps = [int(s) for s in args.spp.split(",")]
    rows = data["rows"]
    power = TTestPower()
    out = {
        "command": "python benchmarks/judge_power.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "run": str(args.run),
        "judge_spp": judge_spp,
        "alpha": args.alpha,
        "judges": {},
    }
    for judge, suffix in (("debiased", ""), ("extrapolated", "_x")):
        sd = spreads(rows, f"judge_returned{suffix}") + spreads(rows, f"judge_optimizer{suffix}")
        if not sd:
            continue
        median = float(np.median(sd))
        entry = {"pairs": len(sd), "sd_median": median, "sd_quartiles": [float(q) for q in np.percentile(sd, [25, 75])]}
        table = []
        for spp in spps:
            scaled = median * math.sqrt(judge_spp / spp)
            for n in seeds:
                measured = spp == judge_spp and n == int(data["scale"]["judge_seeds"])
                row = {"spp": spp, "seeds": n, "sd": scaled, "measured": measured}
                for delta in deltas:
                    value = float(power.power(delta / scaled, n, args.alpha, alternative="two-sided"))
                    # statsmodels' noncentral t gives nan far in the tail, where the power is 1
                    row[f"power_{delta:g}"] = 1.0 if math.isnan(value) and delta / scaled * math.sqrt(n) > 8 else value
                row["detectable_80"] = float(
                    power.solve_power(effect_size=None, nobs=n, alpha=args.alpha, power=0.8) * scaled
                )
                table.append(row)
        entry["table"] = table
        out["judges"][judge] = entry
        print(f"{judge}: {len(sd)} judged pairs, median sd of a seed's difference {median:.4f} at {judge_spp} spp")
        for row in table:
            cells = "  ".join(f"power at {d:g}: {row[f'power_{d:g}']:.2f}" for d in deltas)
            tag = "as run" if row["measured"] else "projected"
            print(f"  {row['spp']:4d} spp x {row['seeds']} seeds ({tag}): {cells}; 80 % at {row['detectable_80']:.3f}")
    if args.json_out:
        args.json_out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
