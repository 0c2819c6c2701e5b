"""Markdown tables (per category, per truncation) from `tactilekit eval-completion --out`."""

from __future__ import annotations

import json
import sys


def main() -> None:
    data = json.load(open(sys.argv[1]))
    res = data["results"]
    for by, title in (("by_category", "category"), ("by_truncation", "truncation")):
        groups = list(next(iter(res.values()))[by])
        print(f"\nChamfer (mm) / F-score@{data['threshold_mm']:g} mm by {title}\n")
        print("| completer | " + " | ".join(groups) + " |")
        print("|---" * (len(groups) + 1) + "|")
        for name, r in res.items():
            print(
                f"| {name} | "
                + " | ".join(
                    f"{r[by][g]['chamfer_mm']:.2f} / {r[by][g]['fscore']:.2f}" for g in groups
                )
                + " |"
            )
    print("\n| completer | s per completion |\n|---|---|")
    for name, r in res.items():
        print(f"| {name} | {r['by_category']['all']['time_s']:.2f} |")


if __name__ == "__main__":
    main()
