# Example GitHub Actions job: gate a robot repository on its logs' figures with `impplan check`.
# Copy to .github/workflows/impedance.yml and adapt the paths.
name: impedance regression
on: [push, pull_request]
jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
        with:
          lfs: true                  # logs are usually stored with git LFS
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install impplan
        run: python -m pip install "impplan @ git+https://github.com/<your-org>/impplan.git"
      - name: Regression on the stored logs
        run: impplan check impedance/check.json
      - name: Verify the current schedule on the latest run
        # --min-fit: an axis the replay reproduces below 80 % fails rather than passing on the model's word
        run: |
          impplan replay logs/latest_push.mcap --schedule impedance/schedule.json \
              --compare low --compare high --min-fit 80 -o replay_report
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: replay-report
          path: replay_report/
