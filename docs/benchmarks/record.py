"""Run a benchmark that writes JSON and keep its output for the benchmarks page.

Run (from the repository's root, in the project's venv)::

    python docs/benchmarks/record.py NAME -- python benchmarks/bench_faults.py

The benchmark is given ``--json TMPFILE``; its rows are written to
``docs/benchmarks/NAME.json`` with the date, the machine, the load average before and
after, the command and the commit it ran on, so that the page generated from it
(``.. sheetsteer-benchmark:: NAME``) states where each figure comes from.
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--":
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    name, cmd = argv[0], argv[2:]
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from timing import load, machine

    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    before = load()
    started = datetime.datetime.now().astimezone()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        proc = subprocess.run([*cmd, "--json", str(out)], cwd=ROOT)
        if proc.returncode != 0:
            print(f"record: {' '.join(cmd)} exited {proc.returncode}", file=sys.stderr)
            return proc.returncode
        rows = json.loads(out.read_text())
    record = {
        "command": " ".join(cmd),
        "date": started.strftime("%Y-%m-%d"),
        "wall_s": round((datetime.datetime.now().astimezone() - started).total_seconds(), 1),
        "machine": machine(),
        "load": f"{before} before; {load()} after",
        "commit": commit,
        "rows": rows,
    }
    dest = ROOT / "docs" / "benchmarks" / f"{name}.json"
    tmp_dest = dest.with_suffix(".json.tmp")
    tmp_dest.write_text(json.dumps(record, indent=1) + "\n")
    os.replace(tmp_dest, dest)
    print(f"record: wrote {dest.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
