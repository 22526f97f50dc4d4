"""A study's chunks on disk: one Parquet file per chunk, assembled into one table.

Chunks are written atomically, checked before a resume trusts them, and assembled
into the finished table, which records the study's manifest so that a resume of a
finished study runs nothing.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from sheetsteer.files import atomic_path


def chunk_path(parts_dir: str | Path, chunk_id: int) -> Path:
    return Path(parts_dir) / f"chunk-{chunk_id:06d}.parquet"


def remove_parts(parts: Path) -> None:
    """Remove the chunks, then the manifest: a removal cut short still resumes."""
    for p in parts.glob("chunk-*.parquet"):
        p.unlink(missing_ok=True)
    shutil.rmtree(parts, ignore_errors=True)


def chunk_ok(path: Path, n_rows: int) -> bool:
    if not path.exists():
        return False
    try:
        import pyarrow.parquet as pq

        return pq.read_metadata(path).num_rows == n_rows
    except Exception:
        return False  # a torn or foreign file is recomputed


def assemble(parts: Path, n_chunks: int, n_runs: int):
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(chunk_path(parts, c)) for c in range(n_chunks)]
    table = pa.concat_tables(tables)
    if table.num_rows != n_runs:  # pragma: no cover - guarded by chunk_ok
        raise RuntimeError(f"assembled {table.num_rows} rows, expected {n_runs}")
    return table


#: the key of a Parquet table's metadata that holds its sweep's manifest (for ``resume``)
MANIFEST_KEY = b"sheetsteer.sweep.manifest"


def write_table(table, out: Path, fmt: str, manifest: dict | None = None) -> None:
    """Write the table atomically; a Parquet one carries ``manifest`` in its metadata."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        if fmt == "parquet":
            if manifest is not None:
                meta = {**(table.schema.metadata or {}), MANIFEST_KEY: json.dumps(manifest)}
                table = table.replace_schema_metadata(meta)
            pq.write_table(table, tmp)
        else:
            pacsv.write_csv(table, tmp)


def finished_table(out: Path, manifest: dict):
    """The Parquet table at ``out`` if this very sweep (same manifest) wrote it, else None.

    So ``resume`` after a sweep that finished (its chunks removed) but whose plots were
    cut short, or a robustness study's level that finished, runs nothing again.
    """
    if not out.is_file():
        return None
    try:
        import pyarrow.parquet as pq

        meta = pq.read_schema(out).metadata or {}
        if json.loads(meta.get(MANIFEST_KEY, b"null")) != manifest:
            return None
        table = pq.read_table(out)
    except Exception:
        return None  # not a table of ours, or torn: run it again
    if table.num_rows != manifest["n_runs"]:
        return None
    return table.replace_schema_metadata(
        {k: v for k, v in (table.schema.metadata or {}).items() if k != MANIFEST_KEY} or None)


__all__ = ["MANIFEST_KEY", "assemble", "chunk_ok", "chunk_path", "finished_table", "remove_parts",
           "write_table"]
