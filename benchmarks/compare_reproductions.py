"""Compare two ``famsim reproduce`` output folders: did any number move?

Every file is compared byte for byte, except where a run's own timing or its order of
completion differs by nature: JSON files without the keys naming an elapsed time
(``elapsed*``), a sweep's journal (JSON lines) as a set of such lines, parquet tables sorted
by ``run_id``, and the report's lines that state a time with the seconds masked. Prints the
files that differ; exit status 1 when any does.

Run: ``.venv/bin/python benchmarks/compare_reproductions.py BEFORE AFTER``. Not a test.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

TIMED = re.compile(r"(\d+\.\d+) s\b")


def without_times(value: object) -> object:
    if isinstance(value, dict):
        return {k: without_times(v) for k, v in value.items() if "elapsed" not in k}
    if isinstance(value, list):
        return [without_times(v) for v in value]
    return value


def masked_lines(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    return [
        TIMED.sub("<t> s", line) if ("time" in line.lower() or "took" in line) else line for line in lines
    ]


def parquet_rows(path: Path) -> dict[str, list]:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    columns = {c: table[c].to_pylist() for c in table.column_names if "elapsed" not in c}
    if "run_id" in columns:
        order = sorted(range(len(columns["run_id"])), key=lambda i: columns["run_id"][i])
        columns = {c: [values[i] for i in order] for c, values in columns.items()}
    return columns


def same(a: Path, b: Path) -> bool:
    if a.read_bytes() == b.read_bytes():
        return True
    if a.suffix == ".json":
        return without_times(json.loads(a.read_text())) == without_times(json.loads(b.read_text()))
    if a.suffix == ".jsonl":

        def lines(path: Path) -> list[str]:
            return sorted(
                json.dumps(without_times(json.loads(line)), sort_keys=True)
                for line in path.read_text().splitlines()
            )

        return lines(a) == lines(b)
    if a.suffix in (".md", ".html"):
        return masked_lines(a) == masked_lines(b)
    if a.suffix == ".parquet":
        return parquet_rows(a) == parquet_rows(b)
    return False


def main(before: str, after: str) -> int:
    first, second = Path(before), Path(after)
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    others = sorted(p.relative_to(second) for p in second.rglob("*") if p.is_file())
    differ = [str(p) for p in sorted(set(files) ^ set(others))]
    for name in differ:
        print(f"only in one folder: {name}")
    for name in files:
        if (second / name).is_file() and not same(first / name, second / name):
            differ.append(str(name))
            print(f"differs: {name}")
    print(f"{len(files)} files compared, {len(differ)} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: compare_reproductions.py BEFORE AFTER")
    sys.exit(main(sys.argv[1], sys.argv[2]))
