# Example GitHub Actions workflow: certify every spec on each push and pull request.
# Copy to .github/workflows/certgen.yml. Spec errors and regressions show up as annotations on the
# spec file and line (--format github); the JUnit report feeds any test-report action.
#
# Baseline: commit the certificates of the main branch under baselines/ (made with
#   certgen analyze specs/<spec>.yaml -o baselines --format json
# for each spec); validate then fails (exit 1) when a spec's tau_a bound grows by more than
# --tolerance (relative) or a certified spec stops being certified.
name: certgen

on:
  push:
    paths: ["specs/**", "baselines/**", ".github/workflows/certgen.yml"]
  pull_request:
    paths: ["specs/**", "baselines/**", ".github/workflows/certgen.yml"]

permissions:
  contents: read

env:
  # certgen is installed from its repository (no package index serves it): set this to the repository (and
  # a tag or commit) you trust, e.g. git+https://github.com/<org>/certgen@v0.1.0
  CERTGEN_SOURCE: git+https://github.com/<org>/certgen@main

jobs:
  validate:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
      - name: Install certgen
        run: python -m pip install "certgen @ ${CERTGEN_SOURCE}"
      - name: Restore certgen's caches
        # the result cache (a spec unchanged since the cached run takes its certificate from here, re-verified
        # without a solver) and the compiled grid kernels. A pull request's run restores the default branch's
        # cache but saves into its own scope (GitHub's cache isolation), so no untrusted branch writes main's
        uses: actions/cache@v4
        with:
          path: ~/.cache/certgen
          key: certgen-${{ runner.os }}-${{ hashFiles('specs/**') }}
          restore-keys: certgen-${{ runner.os }}-
      - name: Validate specs
        # exit code: the worst outcome, 2 (spec error) over 3 (failure) over 1 (not certified) over 0
        run: |
          baseline=""
          if [ -d baselines ]; then baseline="--baseline baselines --tolerance 1e-6"; fi
          certgen validate specs/ --format github --junit reports/certgen.xml $baseline
      - name: Upload JUnit report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: certgen-junit
          path: reports/certgen.xml
