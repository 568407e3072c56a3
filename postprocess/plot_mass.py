#!/usr/bin/env python3
"""Mass drift and interface position of a pmflow run from OUTDIR/diagnostics.csv.

    python postprocess/plot_mass.py OUTDIR [--size WxH]

Writes OUTDIR/png/mass_drift.png (|mass_rel_change| and, if logged, local_mass_residual
against time, log scale) and OUTDIR/png/interface.png (bubble_y and spike_y against time;
only for runs that log them). Works on a run in progress (a partial last row is ignored).
Exit code 2 with a one-line message for a missing, empty or malformed diagnostics.csv.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

from common import Fail, parse_size, run_main


def read_diagnostics(path: Path) -> dict[str, list[float]]:
    """Columns of diagnostics.csv as float lists; rows with the wrong field count are dropped."""
    if not path.is_file():
        raise Fail(f"{path} not found (is this the output folder of `pmflow run`?)")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or not rows[0]:
        raise Fail(f"{path} is empty")
    header = [h.strip() for h in rows[0]]
    data = {h: [] for h in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            continue  # a row being written, or a truncated one
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise Fail(f"{path}:{line}: non-numeric value in {row}") from None
        for h, v in zip(header, values):
            data[h].append(v)
    if not data[header[0]]:
        raise Fail(f"{path} has a header but no complete data rows yet")
    for needed in ("time", "mass_rel_change"):
        if needed not in data:
            raise Fail(f"{path} has no `{needed}` column (header: {','.join(header)})")
    return data


def positive(values):
    """|v| with zeros and non-finite values as NaN, for a log axis."""
    return [abs(v) if v != 0 and math.isfinite(v) else math.nan for v in values]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("outdir", type=Path, help="output folder of `pmflow run`")
    p.add_argument("--size", default="800x500", help="PNG size WxH (default 800x500)")
    args = p.parse_args(argv)
    w, h = parse_size(args.size)
    data = read_diagnostics(args.outdir / "diagnostics.csv")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    png = args.outdir / "png"
    png.mkdir(exist_ok=True)
    t = data["time"]

    fig, ax = plt.subplots(figsize=(w / 100, h / 100), dpi=100)
    drift = positive(data["mass_rel_change"])
    plotted = False
    if any(not math.isnan(v) for v in drift):
        ax.semilogy(t, drift, lw=1.2, label="|M(t) − M(0)| / M(0)")
        plotted = True
    if "local_mass_residual" in data:
        residual = positive(data["local_mass_residual"])
        if any(not math.isnan(v) for v in residual):
            ax.semilogy(t, residual, lw=1.0, alpha=0.8, label="local mass residual (seed eq. 14)")
            plotted = True
    if plotted:
        ax.axhline(2.220446049250313e-16, color="0.5", ls=":", lw=1, label="machine ε")
        ax.legend(loc="best", fontsize=9)
    else:
        ax.plot(t, data["mass_rel_change"], lw=1.2, label="(M(t) − M(0)) / M(0)")
        ax.legend(loc="best", fontsize=9)
        ax.text(0.5, 0.5, "mass change is exactly zero", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    worst = max((abs(v) for v in data["mass_rel_change"] if math.isfinite(v)), default=math.nan)
    ax.set_title(f"mass conservation (max |relative change| = {worst:.2e})", fontsize=11)
    ax.set_xlabel("time")
    ax.set_ylabel("relative mass change")
    ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    out = png / "mass_drift.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(out)

    if "bubble_y" in data and "spike_y" in data:
        fig, ax = plt.subplots(figsize=(w / 100, h / 100), dpi=100)
        ax.plot(t, data["bubble_y"], lw=1.5, label="bubble (highest light fluid)")
        ax.plot(t, data["spike_y"], lw=1.5, label="spike (lowest heavy fluid)")
        ax.set_title("interface position", fontsize=11)
        ax.set_xlabel("time")
        ax.set_ylabel("y")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=9)
        fig.tight_layout()
        out = png / "interface.png"
        fig.savefig(out, dpi=100)
        plt.close(fig)
        print(out)
    else:
        print("no bubble_y/spike_y columns (not an interface case): interface.png not written")
    return 0


if __name__ == "__main__":
    run_main(lambda: main(sys.argv[1:]))
