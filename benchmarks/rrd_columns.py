"""Compare two .rrd files column by column: what a change to the writer must leave as it was.

For every entity path, static or not, and every column of its chunks (the sim_time index, each component), the
values in the order they were sent, concatenated over the entity's chunks (chunk boundaries, chunk ids, row ids and
the log_time / log_tick columns are not compared: they differ from run to run). Prints each entity/column that
differs, and a summary; exit 0 if they all agree, 1 if not.

Usage: python benchmarks/rrd_columns.py A.rrd B.rrd
"""

from __future__ import annotations

import hashlib
import sys
from collections import defaultdict

from rerun.chunk import RrdReader

SKIP = ("log_time", "log_tick", "RecordingInfo:start_time")  # the SDK sets them from the wall clock


def columns(path: str) -> dict[tuple[str, bool, str], str]:
    """(entity path, static, column name): a digest of its values over the entity's chunks, in order, and its type."""
    parts: dict[tuple[str, bool, str], list] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for name, col in zip(batch.schema.names, batch.columns):
            if name in SKIP or name.startswith("rerun.controls") or "RowId" in name or name == "rerun.row_id":
                continue
            parts[(chunk.entity_path, chunk.is_static, name)].append(col)
    out = {}
    for key, cols in parts.items():
        h = hashlib.sha256()
        for col in cols:
            h.update(str(col.type).encode())
            h.update(repr(col.to_pylist()).encode())
        out[key] = h.hexdigest()
    return out


def main(argv: list[str]) -> int:
    a, b = columns(argv[0]), columns(argv[1])
    differ = sorted(k for k in a.keys() & b.keys() if a[k] != b[k])
    only_a, only_b = sorted(a.keys() - b.keys()), sorted(b.keys() - a.keys())
    for k in differ:
        print(f"differs: {k}")
    for k in only_a:
        print(f"only in {argv[0]}: {k}")
    for k in only_b:
        print(f"only in {argv[1]}: {k}")
    same = len(a.keys() & b.keys()) - len(differ)
    print(f"{same} columns identical, {len(differ)} differ, {len(only_a)} + {len(only_b)} in one file only "
          f"({len({k[0] for k in a})} entities)")
    return 0 if not (differ or only_a or only_b) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
