"""Run every benchmark and write ``bench/results.json``.

Each ``bench/bench_*.py`` module exposes ``run(quick: bool) -> dict`` of measured figures. They
run one at a time, each in its own process (bpy, mitsuba and torch never share one), and the
collected figures are written atomically with the machine they were measured on.

    python -m bench.run_all [--quick] [--only studio sensors ...] [--out bench/results.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
from frameio import write_json  # noqa: E402


def discover() -> list[str]:
    return sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py"))


def run_one(name: str, quick: bool) -> dict:
    code = (
        "import json, sys\n"
        f"import bench.bench_{name} as m\n"
        f"result = m.run(quick={quick!r})\n"
        "sys.stdout.write('\\n@@RESULT@@' + json.dumps(result) + '\\n')\n"
    )
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    marker = [line for line in proc.stdout.splitlines() if line.startswith("@@RESULT@@")]
    if proc.returncode != 0 or not marker:
        tail = (proc.stderr or proc.stdout)[-2000:]
        return {"error": f"exit code {proc.returncode}", "log_tail": tail, "wall_s": elapsed}
    result = json.loads(marker[-1].removeprefix("@@RESULT@@"))
    result["wall_s"] = round(elapsed, 2)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--quick", action="store_true", help="smaller problem sizes where a benchmark has them"
    )
    parser.add_argument("--only", nargs="+", metavar="NAME", help=f"subset of: {', '.join(discover())}")
    parser.add_argument("--out", type=Path, default=HERE / "results.json")
    args = parser.parse_args(argv)
    names = discover()
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            parser.error(f"unknown benchmark(s) {', '.join(unknown)}; valid: {', '.join(names)}")
        names = [n for n in names if n in args.only]
    previous = json.loads(args.out.read_text()) if args.out.is_file() else {}
    results = dict(previous.get("benchmarks", {}))
    for name in names:
        print(f"[bench] {name} ...", flush=True)
        results[name] = run_one(name, args.quick)
        print(json.dumps({name: results[name]}, indent=1), flush=True)
    doc = {
        "measured_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "quick": args.quick,
        },
        "benchmarks": results,
    }
    write_json(args.out, doc)  # atomic: an interrupted bench leaves the previous results
    print(f"[bench] wrote {args.out}")
    failed = [n for n in names if "error" in results[n]]
    if failed:
        print(f"[bench] failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
