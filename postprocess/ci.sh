#!/usr/bin/env bash
# Postprocess smoke test: render an output folder and check the PNGs.
#
#   bash postprocess/ci.sh OUTDIR
#
# 1. apt-installs the headless GL packages (libegl1 libgl1-mesa-dri) and python3-venv if
#    apt-get exists and they are missing;
# 2. creates postprocess/.venv and installs requirements.txt (skipped when unchanged);
# 3. runs render_density.py (with --gif) and plot_mass.py on OUTDIR;
# 4. runs check_png.py on every PNG they wrote (sizes, not blank, both fluid colours; the
#    isosurface images of a 3D run are coloured by height: sizes and not blank only);
# 5. runs the unit tests (test_postprocess.py, synthetic run folders in a temporary directory)
#    and prints "postprocess-tests: N passed, M failed" as its last line.
# Exits non-zero on the first failure (for the tests: after the summary line).
set -euo pipefail

if [ $# -ne 1 ]; then
    echo "usage: bash postprocess/ci.sh OUTDIR" >&2
    exit 2
fi
OUTDIR=$1
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
VENV="$HERE/.venv"
PYTHON3=${PYTHON3:-python3}
SNAPSHOT_SIZE=600x1000
MONTAGE_SIZE=1400x1000
PLOT_SIZE=800x500

step() { echo "== postprocess: $*"; }

# --- system packages -------------------------------------------------------------------
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
    for pkg in libegl1 libgl1-mesa-dri; do
        if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
            missing+=("$pkg")
        fi
    done
fi
if ! "$PYTHON3" -c "import ensurepip, venv" >/dev/null 2>&1; then
    missing+=(python3-venv)
fi
if [ ${#missing[@]} -gt 0 ]; then
    if command -v apt-get >/dev/null 2>&1; then
        step "apt-get install ${missing[*]}"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
        echo "postprocess: missing ${missing[*]} and no apt-get; install them by hand" >&2
    fi
fi

# --- Python environment ----------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    step "creating $VENV"
    "$PYTHON3" -m venv "$VENV"
fi
if ! cmp -s "$HERE/requirements.txt" "$VENV/.installed-requirements.txt"; then
    step "pip install -r requirements.txt"
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$HERE/requirements.txt"
    cp "$HERE/requirements.txt" "$VENV/.installed-requirements.txt"
fi
PY="$VENV/bin/python"

# --- render and check ------------------------------------------------------------------
step "render_density.py $OUTDIR"
start=$(date +%s)
"$PY" "$HERE/render_density.py" "$OUTDIR" --size "$SNAPSHOT_SIZE" --montage-size "$MONTAGE_SIZE" --gif
step "render_density.py took $(( $(date +%s) - start )) s"
step "plot_mass.py $OUTDIR"
"$PY" "$HERE/plot_mass.py" "$OUTDIR" --size "$PLOT_SIZE"

PNG="$OUTDIR/png"
shopt -s nullglob
snapshots=() montages=() iso_snapshots=() iso_montages=()
for f in "$PNG"/density_*.png; do
    case $f in */density_iso_*) iso_snapshots+=("$f") ;; *) snapshots+=("$f") ;; esac
done
for f in "$PNG"/montage*.png; do
    case $f in */montage_iso.png) iso_montages+=("$f") ;; *) montages+=("$f") ;; esac
done
plots=("$PNG/mass_drift.png")
if [ -f "$PNG/interface.png" ]; then plots+=("$PNG/interface.png"); fi
if [ ${#snapshots[@]} -eq 0 ] || [ ${#montages[@]} -eq 0 ]; then
    echo "postprocess: render_density.py wrote no density PNGs into $PNG" >&2
    exit 1
fi
gifs=("$PNG"/density_*.gif)
if [ ${#gifs[@]} -eq 0 ]; then
    echo "postprocess: render_density.py --gif wrote no GIF into $PNG" >&2
    exit 1
fi
step "check_png.py (${#snapshots[@]} snapshots, ${#montages[@]} montages, ${#plots[@]} plots)"
"$PY" "$HERE/check_png.py" --size "$SNAPSHOT_SIZE" --density "${snapshots[@]}"
"$PY" "$HERE/check_png.py" --size "$MONTAGE_SIZE" --density "${montages[@]}"
if [ ${#iso_snapshots[@]} -gt 0 ]; then
    step "check_png.py (${#iso_snapshots[@]} isosurface snapshots, ${#iso_montages[@]} montages)"
    "$PY" "$HERE/check_png.py" --size "$SNAPSHOT_SIZE" "${iso_snapshots[@]}"
    if [ ${#iso_montages[@]} -gt 0 ]; then
        "$PY" "$HERE/check_png.py" --size "$MONTAGE_SIZE" "${iso_montages[@]}"
    fi
fi
"$PY" "$HERE/check_png.py" --size "$PLOT_SIZE" "${plots[@]}"

# --- unit tests ------------------------------------------------------------------------
step "unit tests (test_postprocess.py)"
TEST_LOG=$(mktemp)
trap 'rm -f "$TEST_LOG"' EXIT
set +e
"$PY" -m unittest discover -s "$HERE" -p 'test_*.py' -v 2>&1 | tee "$TEST_LOG"
test_rc=${PIPESTATUS[0]}
set -e
ran=$(sed -n 's/^Ran \([0-9][0-9]*\) tests\? in .*/\1/p' "$TEST_LOG" | tail -1)
bad=$(grep -cE '^(FAIL|ERROR): ' "$TEST_LOG" || true)
ran=${ran:-0}
if [ "$test_rc" -ne 0 ] && [ "$bad" -eq 0 ]; then bad=1; fi  # the runner itself failed
if [ "$test_rc" -eq 0 ]; then step "ok"; else step "unit tests FAILED (exit $test_rc)"; fi
echo "postprocess-tests: $(( ran > bad ? ran - bad : 0 )) passed, ${bad} failed"
exit "$test_rc"
