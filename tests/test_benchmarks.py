"""Every script in benchmarks/ has its --smoke run in .ci/run, so that a benchmark that no longer runs fails CI."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_benchmark_smoke_runs_in_ci():
    script = (ROOT / ".ci" / "run").read_text()
    loop = re.search(r"^for bench in ([\w ]+); do$", script, re.MULTILINE)
    assert loop, ".ci/run has no loop over the benchmarks' smokes"
    assert '"benchmarks/$bench.py" --smoke' in script
    listed = sorted(loop.group(1).split())
    assert listed == sorted(path.stem for path in (ROOT / "benchmarks").glob("*.py"))
    # before the README's test command, which stays the last line
    assert script.index("for bench in") < script.rstrip().rindex("\n")
