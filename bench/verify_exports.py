"""Dev check (not part of the tests): the GSF and X3P files written by `reconstruct` read
back by independent readers with the same values, units and pixel size, and the ISO
25178-2 parameters in summary.json agree with surfalize's.

Run:
  pip install gsffile surfalize tifffile numpy
  cargo run --release --bin reconstruct -- --calib calib-data/calibration/fit.json \
      calib-data/samples/convex-37um.png -o out/convex
  python3 bench/verify_exports.py out/convex
"""
import json
import sys

import numpy as np
import tifffile
from gsffile import read_gsf
from surfalize import Surface

d = sys.argv[1] if len(sys.argv) > 1 else "out/convex"
h_um = tifffile.imread(f"{d}/height.tiff").astype(np.float64)
summary = json.load(open(f"{d}/summary.json"))
px_um = summary["pixel_um"]

data, meta = read_gsf(f"{d}/height.gsf")
assert data.shape == h_um.shape, (data.shape, h_um.shape)
assert meta["XYUnits"] == "m" and meta["ZUnits"] == "m", meta
assert abs(meta["XReal"] / data.shape[1] * 1e6 - px_um) < 1e-6 * px_um, meta
gsf_diff = np.nanmax(np.abs(data * 1e6 - h_um))
print(f"gsffile: {data.shape}, pixel {meta['XReal'] / data.shape[1] * 1e6:.4f} um, max |diff| vs TIFF {gsf_diff:.3e} um")
assert gsf_diff <= 1e-5 * np.nanmax(np.abs(h_um)) + 1e-9

for ext in ("x3p",):  # this surfalize reads X3P; GSF is checked with gsffile above
    s = Surface.load(f"{d}/height.{ext}")
    z = np.asarray(s.data, dtype=np.float64)
    # surfalize works in micrometres.
    diff = np.nanmax(np.abs(z - h_um))
    print(f"surfalize {ext}: {z.shape}, step_x {s.step_x:.4f} um, max |diff| vs TIFF {diff:.3e} um")
    assert z.shape == h_um.shape and abs(s.step_x - px_um) < 1e-4 * px_um
    assert diff <= 1e-5 * np.nanmax(np.abs(h_um)) + 1e-9

s = Surface.load(f"{d}/height.x3p").level()
ours = summary["iso"]
theirs = {"Sa": s.Sa(), "Sq": s.Sq(), "Sp": s.Sp(), "Sv": s.Sv(), "Sz": s.Sz(), "Ssk": s.Ssk(), "Sku": s.Sku()}
for k, v in theirs.items():
    print(f"{k}: ours {ours[k]:.6g}  surfalize {v:.6g}")
    assert abs(ours[k] - abs(v) if k == "Sv" else ours[k] - v) <= 1e-3 * max(abs(v), 1e-3), k
print("all checks passed")
