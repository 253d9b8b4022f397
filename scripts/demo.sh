#!/usr/bin/env bash
# The main job on the embedded defaults: the facade case study of Coffey (2011), chapter 4.
# init -> solve (local processes chosen from cost, SQLite store, NetCDF table) -> queries.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=demo-output
LMPC=.venv/bin/lookupmpc
mkdir -p "$OUT"
echo "== 1. write the facade problem spec"
$LMPC init facade "$OUT" --force  # the demo rewrites its own output
echo "== 2. solve it over its 2880-point grid (resumable: $OUT/facade.sqlite)"
$LMPC solve "$OUT/facade.toml" --out "$OUT/facade.nc" --store "$OUT/facade.sqlite" --restart
$LMPC status "$OUT/facade.sqlite"
echo "== 3. query setpoints from the table"
echo "-- a cold winter morning, overcast: 4 degC, no beam, 100 W/m2 diffuse, 6 W/m2 gains"
$LMPC query "$OUT/facade.nc" temp_air=4 direct_solar=0 diffuse_solar=100 internal_gains=6
echo "-- a mild sunny afternoon: 19 degC, 500 W/m2 beam, 150 W/m2 diffuse, 12 W/m2 gains"
$LMPC query "$OUT/facade.nc" temp_air=19 direct_solar=500 diffuse_solar=150 internal_gains=12
echo "-- a hot afternoon beyond the grid: 34 degC (clipped to 30)"
$LMPC query "$OUT/facade.nc" temp_air=34 direct_solar=300 diffuse_solar=200 internal_gains=14
echo "== 4. closed-loop annual simulation (San Francisco TMY3, occupied hours 8-18 h)"
for c in baseline lookup mpc; do
  $LMPC simulate facade --table "$OUT/facade.nc" --controller $c --out "$OUT/$c.nc"
done
echo "-- full year"
$LMPC compare "$OUT/baseline.nc" "$OUT/lookup.nc" "$OUT/mpc.nc"
echo "-- March 1-14"
$LMPC compare "$OUT/baseline.nc" "$OUT/lookup.nc" "$OUT/mpc.nc" --period 2021-03-01:2021-03-14
echo "== 5. HTML report of the table and the simulations"
$LMPC report "$OUT/facade.nc" "$OUT/baseline.nc" "$OUT/lookup.nc" "$OUT/mpc.nc" --out "$OUT/report.html"
echo "report: $(pwd)/$OUT/report.html"
