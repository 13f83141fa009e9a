# Pushes and pull requests: the README's test command on the newest and on the
# lowest dependency versions we claim (constraints/lowest.txt pins every lower
# bound of pyproject.toml), then, on the newest, the perf smoke of .ci/run (a tiny
# sweep tracked against the committed results/perf/baseline_ci.json:
# deterministic, accuracy and iteration figures; no timing thresholds).
name: ci

on:
  push:
  pull_request:

jobs:
  test:
    name: test (${{ matrix.deps }})
    runs-on: ubuntu-latest
    timeout-minutes: 30
    strategy:
      fail-fast: false
      matrix:
        deps: [newest, lowest]
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Test (README, newest versions)
        if: matrix.deps == 'newest'
        run: pip install -e ".[test]" && python -m pytest

      - name: Test (README, lowest versions, constraints/lowest.txt)
        if: matrix.deps == 'lowest'
        run: pip install -c constraints/lowest.txt -e ".[test]" && python -m pytest

      - name: Versions tested
        if: ${{ !cancelled() }}
        run: pip list

      - name: Perf smoke (bench.track, as in .ci/run)
        if: matrix.deps == 'newest'
        run: |
          smoke="$(mktemp -d)"
          python -m bench +experiment=ci_smoke hydra.sweep.dir="$smoke/sweep"
          python -m bench.track "$smoke/sweep" --baseline results/perf/baseline_ci.json --out "$smoke/perf" --no-timing
