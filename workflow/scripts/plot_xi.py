"""Figure: the cooperativity length xi/d of every point of the direct extraction (xi.csv)
against |mu - mu_s|, with xi = A d / sqrt|mu - mu_s| for the A of each method
(continuum.plots.xi_figure), and the inverse fit's objective against A when it ran. Without
xi data (A fixed, or not measured) the figure says so. Run by Snakemake's `script:` (rule
plot_xi), or `python plot_xi.py calibration.json OUT.png`."""

import json
import sys
from pathlib import Path

import pandas as pd
from _helpers import logged

from continuum.plots import message_figure, xi_figure


def xi_table_path(calibration: dict, calibration_path: Path) -> Path | None:
    """The xi.csv that calibration.json names (``xi_csv``; relative paths from the working
    directory, else beside the JSON), or None."""
    name = calibration.get("xi_csv")
    if not name:
        return None
    for path in (Path(name), calibration_path.parent / Path(name).name):
        if path.is_file():
            return path
    return None


def plot(calibration_path, out_path) -> None:
    calibration_path = Path(calibration_path)
    calibration = json.loads(calibration_path.read_text())
    path = xi_table_path(calibration, calibration_path)
    mu_s = calibration.get("mu_s")
    if path is None or not isinstance(mu_s, int | float):
        reason = calibration.get("A_note") or "calibration.json names no xi.csv"
        if calibration.get("xi_csv") and path is None:
            reason = f"calibration.json names xi.csv {calibration['xi_csv']!r}: no such file"
        fig = message_figure("No ξ data: the collapse cannot be drawn",
                             f"{reason}\n(A = {calibration.get('A', 'absent')}, method "
                             f"{calibration.get('A_method', 'none')})")
        fig.savefig(out_path, dpi=110)
        return
    xi = pd.read_csv(path)
    amplitudes = []
    direct = calibration.get("A_direct")
    corrected = isinstance(direct, dict) and (direct.get("kernel_bias") or {}).get("applied")
    if isinstance(direct, dict):
        noise = (direct.get("noise_bias") or {}).get("applied")
        label = ("direct" if not corrected else "direct, kernel- and noise-bias corrected"
                 if noise else "direct, kernel-bias corrected")
        amplitudes.append((label, direct["value"], direct.get("error")))
    if isinstance(calibration.get("A_inverse"), dict):
        amplitudes.append(("inverse", calibration["A_inverse"]["value"],
                           calibration["A_inverse"].get("error")))
    if corrected:  # the points are the tables' own xi: they follow the uncorrected fit
        amplitudes.append(("direct, as read (no correction)", direct["value_uncorrected"],
                           None))
    if not amplitudes and isinstance(calibration.get("A"), int | float):
        amplitudes.append((calibration.get("A_method", "used"), calibration["A"],
                           calibration.get("A_err")))
    inverse = calibration.get("A_inverse") or {}
    d = float((calibration.get("material") or {}).get("d", 1.0))
    fig = xi_figure(xi, float(mu_s), d, amplitudes, inverse.get("objective_scan"),
                    inverse.get("value"))
    fig.savefig(out_path, dpi=130)


if "snakemake" in globals():
    snakemake = globals()["snakemake"]  # injected by Snakemake's script directive
    with logged(snakemake):
        plot(snakemake.input.calibration, snakemake.output[0])
        print(f"wrote {snakemake.output[0]}")
elif __name__ == "__main__":
    plot(*sys.argv[1:3])
