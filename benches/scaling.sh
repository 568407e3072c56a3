#!/usr/bin/env bash
# Scaling study of the two-phase step (issue: performance): `pmflow bench` on the seed's
# Rayleigh–Taylor case at 15×60, 30×120 and 60×240 crossed cells (20 particles per cell), and
# at 30×120 and 60×240 with 10, 20 and 40 particles per cell. Prints one table row per run; each run
# also leaves its bench.json in target/bench/<tag>/.
#   bash benches/scaling.sh [STEPS]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
STEPS=${1:-5}
cargo build --release --quiet
BIN=target/release/pmflow
printf "%-10s %7s %9s %8s %8s %8s %8s %8s %8s %8s %9s\n" tag cells particles advect rho_proj mom_proj st_asm st_solve p_update step peak_MiB
run() {
    local tag=$1; shift
    "$BIN" bench cases/rayleigh_taylor.toml --steps "$STEPS" --out "target/bench/$tag" "$@" >/dev/null
    python3 - "$tag" "target/bench/$tag/bench.json" <<'PY'
import json, sys
tag, path = sys.argv[1], sys.argv[2]
b = json.load(open(path)); p = b["phases"]
print("%-10s %7d %9d %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %9.0f" % (tag, b["cells"], b["particles"],
      p["advect"], p["project_density"], p["project_momentum"], p["stokes_assemble"], p["stokes_solve"],
      p["particle_update"], b["step_total"], b["peak_rss_bytes"] / 2**20))
PY
}
run 15x60 --set 'mesh.cells=[15,60]'
run 30x120 --set 'mesh.cells=[30,120]'
run 60x240
run 30x120p10 --set 'mesh.cells=[30,120]' --set particles.per_cell=10
run 30x120p40 --set 'mesh.cells=[30,120]' --set particles.per_cell=40
run 60x240p10 --set particles.per_cell=10
run 60x240p40 --set particles.per_cell=40
