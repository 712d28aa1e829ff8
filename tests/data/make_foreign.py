"""Writes the foreign fixtures `foreign.gsf` and `foreign.x3p` that tests/foreign_files.rs
reads with oneshot-brdf's own readers, so those readers (which the exporter tests use)
are checked against files another tool wrote.

Made with: Python 3.11, gsffile 0.5.5 (GSF) and surfalize 0.19.2 (X3P), in a venv:
  python3 -m venv /tmp/venv && /tmp/venv/bin/pip install gsffile==0.5.5 surfalize==0.19.2
  /tmp/venv/bin/python tests/data/make_foreign.py
The grid: 7 columns x 5 rows, 2.5 um pixels, z(i, j) = 0.5 i - 0.25 j + 0.1 i j um; the GSF
also holds one NaN at column 3, row 2.
"""
from pathlib import Path

import numpy as np
from gsffile import write_gsf
from surfalize import Surface

here = Path(__file__).parent
nx, ny, step_um = 7, 5, 2.5
j, i = np.mgrid[0:ny, 0:nx]
z_um = 0.5 * i - 0.25 * j + 0.1 * i * j

g = (z_um * 1e-6).astype(np.float32)
g[2, 3] = np.nan
write_gsf(
    here / "foreign.gsf",
    g,
    {
        "Title": "foreign fixture",
        "XReal": nx * step_um * 1e-6,
        "YReal": ny * step_um * 1e-6,
        "XYUnits": "m",
        "ZUnits": "m",
    },
)

Surface(z_um.astype(np.float64), step_um, step_um).save(here / "foreign.x3p")
print("wrote", here / "foreign.gsf", here / "foreign.x3p")
