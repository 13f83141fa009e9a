# Nightly performance tracking (README, "Performance tracking"), on the newest
# dependency versions: the nightly study, bench.track against the committed
# results/perf/baseline.json (the job fails on a regression), artifacts, and a
# github-action-benchmark chart of results/perf/latest.json on the gh-pages
# branch (create that branch once).
name: nightly

on:
  schedule:
    - cron: "23 3 * * *"
  workflow_dispatch:

permissions:
  contents: write          # github-action-benchmark pushes its chart data to gh-pages

concurrency:
  group: nightly
  cancel-in-progress: false

jobs:
  perf:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install (README; a fresh runner resolves the newest versions)
        run: pip install -e .

      - name: Versions
        run: pip list

      - name: Restore the tracking history
        uses: actions/cache/restore@v4
        with:
          path: results/perf/history.jsonl
          key: perf-history-${{ github.run_id }}
          restore-keys: perf-history-

      - name: Nightly study
        run: python -m bench +experiment=nightly hydra.sweep.dir=results/nightly

      - name: Track (exit 1 on a regression against results/perf/baseline.json)
        run: python -m bench.track results/nightly --plot

      - name: Report
        if: ${{ !cancelled() }}
        run: python -m bench.report results/nightly

      - name: Save the tracking history
        if: ${{ !cancelled() && hashFiles('results/perf/history.jsonl') != '' }}
        uses: actions/cache/save@v4
        with:
          path: results/perf/history.jsonl
          key: perf-history-${{ github.run_id }}

      - name: Upload the summary, report and perf files
        if: ${{ !cancelled() }}
        uses: actions/upload-artifact@v4
        with:
          name: nightly-${{ github.run_id }}
          if-no-files-found: warn
          path: |
            results/nightly/summary.csv
            results/nightly/summary.parquet
            results/nightly/REPORT.md
            results/nightly/figures/
            results/nightly/*/result.json
            results/nightly/*/config.yaml
            results/perf/

      - name: Chart results/perf/latest.json (github-action-benchmark)
        if: ${{ !cancelled() && hashFiles('results/perf/latest.json') != '' }}
        uses: benchmark-action/github-action-benchmark@v1
        with:
          name: hoverform nightly
          tool: customSmallerIsBetter
          output-file-path: results/perf/latest.json
          github-token: ${{ secrets.GITHUB_TOKEN }}
          auto-push: true
          gh-pages-branch: gh-pages
          benchmark-data-dir-path: dev/bench
          # bench.track is the gate (tolerances per kind of figure); the chart only charts
          alert-threshold: "200%"
          comment-on-alert: false
          fail-on-alert: false
          summary-always: true
