"""`python -m bench.export BENCHMARKS.json OUT.csv`: one CSV row per pytest-benchmark result.

Columns: name, group, min, median, iqr, max, mean, stddev [s] (per round), rounds, items (the
QPs, states or steps one round covers), median_per_item_us, extra (the rest of the benchmark's
extra_info as JSON), then the machine info.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

from scara_qp.simulation.outputs import atomic_write

STATS = ("min", "median", "iqr", "max", "mean", "stddev", "rounds")
COLUMNS = (
    "name",
    "group",
    *STATS,
    "items",
    "median_per_item_us",
    "extra",
    "machine",
    "processor",
    "cpu",
    "cpu_count",
    "python",
    "datetime",
)


def rows(data: dict) -> list[dict]:
    info = data.get("machine_info", {})
    cpu = info.get("cpu", {}) or {}
    machine = {
        "machine": " ".join(
            str(info.get(k, "")) for k in ("system", "release", "machine") if info.get(k)
        ),
        "processor": info.get("processor", ""),
        "cpu": cpu.get("brand_raw", ""),
        "cpu_count": cpu.get("count", ""),
        "python": info.get("python_version", ""),
        "datetime": data.get("datetime", ""),
    }
    out = []
    for b in data.get("benchmarks", []):
        stats = b.get("stats", {})
        extra = dict(b.get("extra_info") or {})
        items = extra.pop("items", None)
        row = {"name": b.get("fullname") or b.get("name"), "group": b.get("group") or ""}
        row |= {k: stats.get(k, "") for k in STATS}
        row["items"] = items if items is not None else ""
        row["median_per_item_us"] = (
            f"{stats['median'] / items * 1e6:.6g}" if items and "median" in stats else ""
        )
        row["extra"] = json.dumps(extra, sort_keys=True) if extra else ""
        out.append(row | machine)
    return out


def to_csv(data: dict) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows(data))
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.export", description=__doc__.split("\n")[0])
    p.add_argument("json", help="pytest-benchmark's --benchmark-json file")
    p.add_argument("csv", help="the CSV to write")
    args = p.parse_args(argv)
    data = json.loads(Path(args.json).read_text(encoding="utf-8"))
    atomic_write(Path(args.csv), to_csv(data))
    print(f"{len(data.get('benchmarks', []))} benchmarks -> {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
