"""Section 4.4.4's sentences about Figure 4, tested on a built manifold (issue 30, item 6).

Takes a manifold folder's N x N grid points inside the hull, the parameters there (its grid.csv's
inverse-rendered rows where it has them, else Eq. 5's, as Figure 4 draws them) and the brightness of
its Eq. 3 images (mean linear luminance over the object's mask, mean over lightings), and prints
:func:`translucency.analysis.figure3.figure4_claims` of them. No render: seconds.

    .venv/bin/python benchmarks/figure4_claims.py MANIFOLD [--grid 12] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifold", type=Path)
    parser.add_argument("--grid", type=int, default=12)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)

    from translucency._io import atomic_write_json
    from translucency.analysis.figure3 import figure4_claims
    from translucency.manifold.grid import grid_points
    from translucency.manifold.io import read_grid
    from translucency.manifold.model import load_manifold
    from translucency.reports.steps.reproduction import figure4_points, point_brightness

    if (args.manifold / "grid.csv").is_file():
        points, source = figure4_points(read_grid(args.manifold)), "the folder's grid.csv (Figure 4's rows)"
    else:
        model = load_manifold(args.manifold)
        rows = [
            {"x": float(x), "y": float(y), **model.parameters_at((x, y), method="samples").to_dict()}
            for x, y in grid_points(model, args.grid)
        ]
        points, source = pd.DataFrame(rows), f"Eq. 5 at the {args.grid} x {args.grid} grid's points inside the hull"
    brightness, where = point_brightness(args.manifold, points)
    claims = figure4_claims(points.assign(brightness=brightness))
    result = {
        "command": "python benchmarks/figure4_claims.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "manifold": str(args.manifold),
        "points": int(len(points)),
        "source": source,
        "brightness": f"mean linear luminance of the Eq. 3 images ({where} pixels), mean over lightings",
        "claims": claims,
    }
    for key, claim in claims.items():
        numbers = {k: round(v, 3) for k, v in claim.items() if k.startswith(("rho_", "p_"))}
        print(f"{key:22s} supported={claim['supported']!s:5s} {numbers}")
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
