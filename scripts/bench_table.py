"""Print a bench JSON (``scripts/bench.py --out``) as the README's Markdown speed table.

Usage: ``python scripts/bench_table.py [docs/bench.json]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _ms(x) -> str:
    return "" if x is None else (f"{x:.3g}" if x < 10 else f"{x:.0f}")


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0] if argv else "docs/bench.json")
    rows = json.loads(path.read_text())["rows"]
    print("| measurement | flesh (ms) | baseline (ms) | value | target | |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        verdict = {True: "met", False: "**missed**", None: ""}[r.get("ok")]
        value = r.get("value")
        v = "" if value is None else f"{value:.3g}"
        print(f"| {r['name']} | {_ms(r.get('flesh_ms'))} | {_ms(r.get('baseline_ms'))} | {v} | "
              f"{r.get('target') or ''} | {verdict} |")


if __name__ == "__main__":
    main()
