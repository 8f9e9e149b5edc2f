"""`python -m bench.timing STAMPS results`: how long `make bench` took, phase by phase, from the
Unix times the Makefile wrote to STAMPS (one line per phase end: `SECONDS NAME`, the first line
the start), into results/bench_time.json and a closing section of results/README.md."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from scara_qp.simulation.outputs import atomic_write


def phases(text: str) -> dict[str, float]:
    """{phase: seconds} from the stamp lines, plus 'total'."""
    stamps = [
        (float(t), name)
        for t, name in (line.split(maxsplit=1) for line in text.split("\n") if line.strip())
    ]
    out = {name: t - prev for (prev, _), (t, name) in zip(stamps, stamps[1:], strict=False)}
    return out | {"total": stamps[-1][0] - stamps[0][0]}


def main(argv: list[str] | None = None) -> int:
    stamps, out = (argv or sys.argv[1:])[:2]
    took = phases(Path(stamps).read_text(encoding="utf-8"))
    took_min = {k: round(v / 60, 2) for k, v in took.items()}
    atomic_write(
        Path(out) / "bench_time.json",
        json.dumps({"seconds": took, "minutes": took_min, "cores": os.cpu_count()}, indent=2)
        + "\n",
    )
    parts = ", ".join(f"{k} {v:.0f} s" for k, v in took.items() if k != "total")
    readme = Path(out) / "README.md"
    text = readme.read_text(encoding="utf-8")
    text += (
        f"\n## How long it took\n\n`make bench` took {took['total'] / 60:.1f} min here ({parts}).\n"
    )
    atomic_write(readme, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
