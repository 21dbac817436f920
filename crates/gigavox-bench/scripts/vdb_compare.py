"""Compares vdb_render's image with gigavox's (scripts/vdb_render.sh calls this).

    python3 vdb_compare.py VDB.ppm GIGAVOX.png [GIGAVOX2.png ...] [--side OUT.png] [--json OUT.json]

Both are linear (vdb_render's PPM is 255·radiance truncated, no gamma; gigavox's PNG is linear RGBA8,
rendered over an opaque black background so its RGB is already composited like vdb_render's). Reports,
per gigavox image, the mean absolute difference over RGB in 8-bit levels (all pixels, and over the
pixels either image covers), the mean signed difference (gigavox − vdb_render: > 0, gigavox brighter),
the fraction of covered pixels within 4 levels and the PSNR. `--side` writes vdb_render | gigavox … |
|difference|×4 (of the first gigavox image) side by side, gamma-encoded (sRGB-ish 1/2.2) for viewing
only.
"""

import argparse
import json
import math

import numpy as np
from PIL import Image


def load_rgb(path):
    img = Image.open(path)
    if img.mode == "RGBA":
        a = np.asarray(img, dtype=np.float64)
        # Straight alpha over black, should any pixel be translucent (gigavox renders with an opaque
        # black background here, so alpha is 255 everywhere).
        return a[..., :3] * (a[..., 3:4] / 255.0)
    return np.asarray(img.convert("RGB"), dtype=np.float64)


def metrics(ref, img):
    d = img - ref
    covered = (ref.max(axis=2) > 0) | (img.max(axis=2) > 0)
    ad = np.abs(d)
    mse = float((d**2).mean())
    return {
        "mad_all": float(ad.mean()),
        "mad_covered": float(ad[covered].mean()) if covered.any() else 0.0,
        "mean_signed": float(d[covered].mean()) if covered.any() else 0.0,
        "within_4_levels": float((ad.max(axis=2)[covered] <= 4).mean()) if covered.any() else 1.0,
        "psnr_db": 10 * math.log10(255.0**2 / mse) if mse > 0 else float("inf"),
        "covered_fraction": float(covered.mean()),
        "mean_level_vdb": float(ref[covered].mean()) if covered.any() else 0.0,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("vdb")
    p.add_argument("gigavox", nargs="+")
    p.add_argument("--side")
    p.add_argument("--json")
    a = p.parse_args()
    ref = load_rgb(a.vdb)
    out = {}
    imgs = []
    for path in a.gigavox:
        img = load_rgb(path)
        if img.shape != ref.shape:
            raise SystemExit(f"{path}: size {img.shape[1]}x{img.shape[0]} differs from {a.vdb}'s")
        out[path] = metrics(ref, img)
        imgs.append(img)
        m = out[path]
        print(
            f"{path}: MAD {m['mad_all']:.2f}/255 (covered pixels {m['mad_covered']:.2f}), mean signed "
            f"{m['mean_signed']:+.2f}, {100 * m['within_4_levels']:.1f} % within 4 levels, PSNR "
            f"{m['psnr_db']:.1f} dB (vdb_render's mean level {m['mean_level_vdb']:.1f})"
        )
    if a.side:
        diff = np.clip(np.abs(imgs[0] - ref) * 4, 0, 255)
        panels = [ref] + imgs
        gamma = [255.0 * (np.clip(x, 0, 255) / 255.0) ** (1 / 2.2) for x in panels] + [diff]
        gap = np.full((ref.shape[0], 4, 3), 255.0)
        row = np.concatenate([x for g in gamma for x in (g, gap)][:-1], axis=1)
        Image.fromarray(row.round().astype(np.uint8)).save(a.side, optimize=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
