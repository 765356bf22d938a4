# The stability gate in GitHub Actions.  Copy to .github/workflows/gate.yml.
#
# As shipped it runs in this repository: it gates examples/gains-retuned-ok.toml (passes)
# and checks that examples/gains-destabilising.toml is rejected.  In your repository,
# point GAIN_FILE at your gain file and drop the second gate step.
name: windrower gain gate

on:
  push:
    paths: ["**.toml", ".github/workflows/gate.yml"]
  pull_request:
    paths: ["**.toml", ".github/workflows/gate.yml"]

permissions:
  contents: read

env:
  GAIN_FILE: examples/gains-retuned-ok.toml

jobs:
  gate:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install windrower-verify
        # this project from the checkout; elsewhere:
        #   pip install "windrower-verify @ git+https://github.com/<owner>/windrower_verify@<tag>"
        run: python -m pip install .

      - name: Gate the gain file
        # The runner sets GITHUB_ACTIONS: every failing check becomes an ::error annotation
        # at the blamed gain's line of the TOML file; the Markdown summary is appended to
        # the job summary ($GITHUB_STEP_SUMMARY).  Exit 1 (a check failed) fails the job.
        run: >
          windrower-verify gate "$GAIN_FILE"
          --junit gate-junit.xml
          --summary gate-summary.md
          --json gate-results.json

      - name: The destabilising example is rejected (exit code 1)
        env:               # an expected failure: no annotations, no job-summary entry
          GITHUB_ACTIONS: ""
          GITHUB_STEP_SUMMARY: ""
        run: |
          set +e
          windrower-verify gate examples/gains-destabilising.toml --junit destabilising-junit.xml
          code=$?
          set -e
          test "$code" -eq 1 || { echo "expected exit code 1, got $code"; exit 1; }

      - name: Keep the gate outputs
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: windrower-gate
          path: |
            gate-junit.xml
            gate-summary.md
            gate-results.json
            destabilising-junit.xml
