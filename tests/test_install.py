"""The lowest versions we claim are the ones CI tests: constraints/lowest.txt
pins exactly the lower bounds of pyproject.toml."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bounds(requirements) -> dict[str, str]:
    out = {}
    for req in requirements:
        m = re.fullmatch(r"\s*([A-Za-z0-9_.\-]+)\s*>=\s*([^,;\s]+)\s*(?:,.*)?(?:;.*)?", req)
        assert m, f"{req!r}: every dependency needs a lower bound (name>=version)"
        out[m.group(1).lower()] = m.group(2)
    return out


def test_constraints_pin_every_lower_bound_of_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    claimed = _bounds(project["dependencies"] + project["optional-dependencies"]["test"])
    pins = {}
    for line in (ROOT / "constraints" / "lowest.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[name.strip().lower()] = version.strip()
    assert set(pins) == set(claimed), set(pins) ^ set(claimed)
    for name, bound in claimed.items():
        # a bound 1.2 is pinned as 1.2 or 1.2.0: the same release
        assert re.sub(r"(\.0)+$", "", pins[name]) == re.sub(r"(\.0)+$", "", bound), (name, pins[name], bound)


def test_ci_runs_the_readme_tests_on_the_newest_and_the_lowest_versions():
    import yaml

    ci = yaml.safe_load((ROOT / ".github" / "workflows" / "ci.yml").read_text())
    (job,) = ci["jobs"].values()
    assert set(job["strategy"]["matrix"]["deps"]) == {"newest", "lowest"}
    tests = {s["if"]: s["run"] for s in job["steps"] if "python -m pytest" in s.get("run", "")}
    assert tests == {"matrix.deps == 'newest'": 'pip install -e ".[test]" && python -m pytest',
                     "matrix.deps == 'lowest'": 'pip install -c constraints/lowest.txt -e ".[test]" && python -m pytest'}
    ci_run = (ROOT / ".ci" / "run").read_text()
    assert 'python -m pip install -q -e ".[test]" && python -m pytest' in ci_run and "constraints" not in ci_run
