#!/bin/sh
# Regenerates docs/krauss-frf.svg (and prints the resonance table) from the ten Krauss swept
# sines in ../shared/realdata/krauss-slfr/, read through the committed source profile.
# Run from the repository root: sh scripts/krauss-frf.sh [path/to/flexarm]
set -eu
FLEXARM=${1:-target/release/flexarm}
DATA=${KRAUSS_DATA:-../shared/realdata/krauss-slfr}
"$FLEXARM" spectrum "$DATA"/swept*-0-10hz.txt --profile ingest/profiles/krauss-slfr.toml \
  --input tau_cmd --output tip_accel_counts --reference command_requested_counts \
  --segment-len 2000 --min-hz 1 --max-hz 12 --freq-axis linear \
  --title "Krauss SLFR, ten 0-10 Hz swept sines: motor command -> tip accelerometer" \
  --svg docs/krauss-frf.svg
