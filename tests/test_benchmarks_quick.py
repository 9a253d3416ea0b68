"""The benchmark script runs end to end (``python benchmarks/run.py --quick``)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_quick_benchmark_runs_and_writes_its_outputs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick",
         "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr[-3000:]

    report = (tmp_path / "report.md").read_text()
    for heading in ("## Targets", "## Slab profiles, horizontal star",
                    "## Spectra", "## Response to a localised load",
                    "## Explorer latency"):
        assert heading in report
    assert "speed_vs_error.png" in report

    png = (tmp_path / "speed_vs_error.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000

    res = json.loads((tmp_path / "results.json").read_text())
    assert res["meta"]["mode"] == "quick"
    # The double-precision response reference agrees with the stored mpmath
    # values: the errors in the report are measured against something true.
    for row in res["response"]:
        assert row["ref_vs_mpmath"] < 1e-11, row["z"]
    # Every timed point carries a finite time; every dfcn error is finite.
    for row in res["slab"]:
        assert all(p["time"] > 0 for p in row["bvp"] + row["dfcn"])
        assert all(p["error"] < 1 for p in row["dfcn"])
    for row in res["spectrum"]:
        assert row["base"][0]["error"] < 1e-6
        assert all(p["error"] < 1e-6 for p in row["dfcn"])
    for row in res["response"]:
        assert all(p["error"] is not None and p["error"] < 1e-2 for p in row["dfcn"])
