"""Two output folders of scripts/before_after.sh: every HDF5 dataset bit for bit (NaN equal to NaN), every PNG pixel
by pixel. Prints one line per file and the total number of differences; exits 1 when there is any.

    python scripts/compare_outputs.py OUT/before OUT/after
"""

import sys
from pathlib import Path

import h5py
import numpy as np
from matplotlib.image import imread


def datasets(path: Path) -> dict[str, np.ndarray]:
    found = {}
    with h5py.File(path) as fh:
        fh.visititems(lambda name, obj: found.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return found


def main(a: Path, b: Path) -> int:
    bad = 0
    for fa in sorted(a.rglob("*.h5")):
        fb = b / fa.relative_to(a)
        if not fb.exists():
            print(f"{fa.relative_to(a)}: missing in {b}")
            bad += 1
            continue
        da, db = datasets(fa), datasets(fb)
        diff = [k for k in da if k not in db or da[k].shape != db[k].shape or da[k].dtype != db[k].dtype
                or not np.array_equal(da[k], db[k], equal_nan=da[k].dtype.kind == "f")]
        extra = [k for k in db if k not in da]
        print(f"{fa.relative_to(a)}: {len(da)} datasets, {len(diff)} differ {diff[:5]}, {len(extra)} new {extra[:5]}")
        bad += len(diff) + len(extra)
    for pa in sorted(a.rglob("*.png")):
        pb = b / pa.relative_to(a)
        same = pb.exists() and np.array_equal(imread(pa), imread(pb))
        print(f"{pa.relative_to(a)}: {'same pixels' if same else 'DIFFERENT'}")
        bad += not same
    print(f"differences: {bad}")
    return int(bad > 0)


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
