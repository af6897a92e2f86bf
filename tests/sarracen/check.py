"""Checks a dump written by spmhd's Phantom writer with sarracen 1.4.1, and `nimhd render` against
sarracen's own interpolation of the same dump. Run by tests/sarracen/run.sh, which writes the dump
(spmhd example `phantom_sphere`) and its truth table first.

1. `sarracen.read_phantom` reads the dump: columns, dtypes (h real*4), header values; positions,
   velocities, B, psi, the eta's and ne/n equal the written f64 values bit for bit; h equals the f32
   rounding of the written h.
2. `calc_density()` gives rho = m (hfact/h)^3 with h the stored f32: against the f64 truth the
   relative difference is at most 3 * 2^-24 (the f32 rounding of h, cubed) plus f64 rounding.
3. Pictures: `nimhd render --data` (column density face-on and edge-on, slices of rho and Bz)
   against `interpolate_3d_proj` / `interpolate_3d_cross` (cubic kernel, pixel centres) on the same
   pixels: the median and maximum |log10 ratio| over pixels with signal (> 1e-3 of the maximum).
   Both evaluate the same sum; they differ by the tabulation of the column kernel (sarracen: 1000
   samples, ours: 4000) and summation order, so agreement is expected at ~1e-4 dex.
4. The same dump written back by `sarracen.write_phantom` is read by `nimhd render` (our reader on
   a third-party writer's file) and gives the same column density as our original.
5. A dump the run loop writes for the sphere-in-box collapse (`[output] phantom = true`; spmhd
   example `collapse_dump`, non-ideal, 1 539 particles after two steps): sarracen reads the columns
   and header values a collapse needs (x..vz, h, Bx..Bz, psi, eta_{OR/HE/AD}, ne/n, divB, curlB,
   pressure, alpha, poten; udist, umass, utime, umagfd, hfact, massoftype, time, ieos = 8,
   Bextz = +B0); positions, v, B, psi and the eta's equal the run's f64 state bit for bit, h its f32
   rounding, and calc_density() the run's m (hfact/h)^3 to the bound of check 2.
Exits non-zero on any failed check.
"""
import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import sarracen

FAILED = []
PASSED = []


def check(name, ok, detail):
    print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}")
    (PASSED if ok else FAILED).append(name)


def render(nimhd, dump, out_dir, tag, extra):
    png = out_dir / f"{tag}.png"
    csv = out_dir / f"{tag}.csv"
    cmd = [str(nimhd), "render", str(dump), "-o", str(png), "--data", str(csv)] + extra
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        print(" ".join(cmd), r.stderr, file=sys.stderr)
        raise SystemExit(f"nimhd render failed ({tag})")
    return np.loadtxt(csv, delimiter=",", comments="#", ndmin=2)


def compare(name, ours, theirs, max_median_dex, max_dex):
    sig = (theirs > 1e-3 * theirs.max()) & (ours > 0)
    d = np.abs(np.log10(ours[sig] / theirs[sig]))
    med, mx = float(np.median(d)), float(d.max())
    check(name, med <= max_median_dex and mx <= max_dex,
          f"{sig.sum()} pixels with signal, median |log10 ratio| = {med:.2e} (bound {max_median_dex:g}), "
          f"max = {mx:.2e} (bound {max_dex:g})")


def compare_linear(name, ours, theirs, bound):
    scale = np.abs(theirs).max()
    sig = np.abs(theirs) > 1e-3 * scale
    d = np.abs(ours[sig] - theirs[sig]) / scale
    check(name, float(d.max()) <= bound,
          f"{sig.sum()} pixels, max |difference| / max |value| = {d.max():.2e} (bound {bound:g})")


def check_collapse(d):
    truth = pd.read_csv(d / "collapse_truth.csv")
    dump = d / "phantom_0000002"
    sdf = sarracen.read_phantom(str(dump))
    if isinstance(sdf, list):
        sdf = sdf[0]
    print(f"collapse dump {dump}: {len(sdf)} particles, {len(sdf.columns)} columns")
    want = ["x", "y", "z", "vx", "vy", "vz", "pressure", "h", "alpha", "divv", "poten", "Bx", "By",
            "Bz", "psi", "eta_{OR}", "eta_{HE}", "eta_{AD}", "ne/n", "divB", "curlBx", "curlBy",
            "curlBz"]
    missing = [c for c in want if c not in sdf.columns]
    check("collapse: columns", not missing, f"missing {missing}" if missing else "all present")
    check("collapse: rows", len(sdf) == len(truth), f"{len(sdf)} read, {len(truth)} written")
    exact = {c: c for c in ["x", "y", "z", "vx", "vy", "vz", "Bx", "By", "Bz", "psi"]}
    exact.update({"eta_{OR}": "eta_OR", "eta_{HE}": "eta_HE", "eta_{AD}": "eta_AD"})
    for col, t in exact.items():
        same = col in sdf.columns and np.array_equal(sdf[col].to_numpy(), truth[t].to_numpy())
        check(f"collapse: {col} bit for bit", same, "identical" if same else "differs")
    h32 = truth["h"].to_numpy().astype(np.float32)
    check("collapse: h = f32(h)", np.array_equal(sdf["h"].to_numpy(), h32), "identical")
    ne = sdf["ne/n"].to_numpy()
    check("collapse: ne/n in (0, 1)", bool(np.all((ne > 0) & (ne < 1))),
          f"range {ne.min():.3e} .. {ne.max():.3e}")
    p = sdf.params
    udist, umass = 1e16, 1.9891e33
    utime = np.sqrt(udist**3 / (6.672041e-8 * umass))
    umagfd = umass / (utime * np.sqrt(umass * udist / (4 * 3.1415926536)))
    m, hfact, t = truth["m"][0], truth["hfact"][0], truth["time"][0]
    for k, v in {"massoftype": m, "hfact": hfact, "time": t, "udist": udist, "umass": umass,
                 "ieos": 8, "npartoftype": len(truth)}.items():
        check(f"collapse: params[{k}]", k in p and p[k] == v, f"{p.get(k)!r} (want {v!r})")
    # utime: the same formula, f64 rounding only. umagfd: the writer (io::phantom::Units) takes the
    # f64 pi, the set-up and Phantom 3.1415926536: 1.6e-12 relative apart, hence 1e-11. Bextz = +B0
    # of spec collapse.md section 1.2 (8.92617638e-3, given to 9 digits).
    tols = {"utime": 1e-14, "umagfd": 1e-11, "Bextz": 1e-8}
    for k, v in {"utime": utime, "umagfd": umagfd, "Bextz": 8.92617638e-3}.items():
        tol = tols[k]
        check(f"collapse: params[{k}]", k in p and abs(p[k] / v - 1) < tol,
              f"{p.get(k)!r} (want {v!r}, rel. tol {tol:g})")
    fid = p.get("file_identifier", "")
    check("collapse: file_identifier", fid.startswith("FT:Phantom:"), repr(fid))
    sdf.calc_density()
    rho = sdf["rho"].to_numpy()
    rho_true = m * (hfact / truth["h"].to_numpy()) ** 3
    eps32 = 2.0**-24
    b_true = (10 if rho.dtype == np.float32 else 3 + 1e-8) * eps32
    dr = np.abs(rho / rho_true - 1).max()
    check("collapse: calc_density vs the run's m (hfact/h)^3", dr <= b_true,
          f"max rel. diff {dr:.2e} (bound {b_true:.2e})")
    return sdf, dump


def check_collapse_pictures(sdf, dump, nimhd, out_dir, half=5.0, tag="collapse"):
    """nimhd render of the collapse dump (the sphere of radius 4 and its medium, 30x less dense,
    in a periodic box of half-width ~7.5) against sarracen's interpolation of the same dump, over a
    square inside the box (neither tool adds periodic images there: no support crosses its edges
    from outside the box). Same bounds as for the sphere dump (kernel tables, f32 rho)."""
    npix = 96
    lim = (-half, half)
    ext = ["--extent", str(-half), str(half), str(-half), str(half), "--npix", str(npix)]
    kw = dict(x_pixels=npix, y_pixels=npix, xlim=lim, ylim=lim)
    for axis, (xc, yc) in {"z": ("x", "y"), "x": ("y", "z")}.items():
        ours = render(nimhd, dump, out_dir, f"{tag}_column_{axis}", ext + ["--axis", axis])
        theirs = sarracen.interpolate_3d_proj(sdf, "rho", x=xc, y=yc, normalize=False,
                                              dens_weight=False, **kw)
        compare(f"{tag}: column density along {axis} vs interpolate_3d_proj", ours, theirs,
                1e-5, 1e-4)
    ours = render(nimhd, dump, out_dir, f"{tag}_slice_rho", ext + ["--slice", "rho", "--at", "0.0"])
    theirs = sarracen.interpolate_3d_cross(sdf, "rho", x="x", y="y", z="z", z_slice=0.0,
                                           normalize=True, dens_weight=False, **kw)
    compare(f"{tag}: slice of rho vs interpolate_3d_cross", ours, theirs, 2.6e-7, 2.6e-7)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", type=Path, required=True)
    ap.add_argument("--nimhd", type=Path, required=True)
    ap.add_argument("--collapsed", type=Path, help="also compare the pictures of this Phantom dump "
                    "of a collapsed cloud (e.g. an 8k scene's last phantom_* at rho_max = 1e-11), "
                    "over +-0.2 code units about the origin, and nothing else")
    a = ap.parse_args()
    if a.collapsed:
        sdf = sarracen.read_phantom(str(a.collapsed))
        sdf = sdf[0] if isinstance(sdf, list) else sdf
        sdf.calc_density()
        print(f"{a.collapsed}: {len(sdf)} particles, rho max {sdf['rho'].max():.3e} (code units)")
        check_collapse_pictures(sdf, a.collapsed, a.nimhd, a.dir, half=0.2, tag="collapsed")
        print(f"sarracen: {len(PASSED)} passed, {len(FAILED)} failed")
        return 1 if FAILED else 0
    dump = a.dir / "sphere_00000"
    truth = pd.read_csv(a.dir / "sphere_truth.csv")
    print(f"sarracen {sarracen.__version__}, {len(truth)} particles in {dump}")

    # 1. Reading.
    frames = sarracen.read_phantom(str(dump))
    check("gas and sink frames", isinstance(frames, list) and len(frames) == 2,
          f"{type(frames).__name__} of {len(frames) if isinstance(frames, list) else 1}")
    sdf, sinks = frames
    sink_want = {"x": 0.0, "y": 0.0, "z": 0.5, "m": 0.01, "h": 0.05, "vx": 0.0, "vy": 0.1, "vz": 0.0}
    got = {k: (float(sinks[k].iloc[0]) if k in sinks.columns else None) for k in sink_want}
    check("sink particle", len(sinks) == 1 and got == sink_want, f"{len(sinks)} sink(s): {got}")
    check("params[nptmass]", sdf.params.get("nptmass") == 1, repr(sdf.params.get("nptmass")))
    want = ["iorig", "x", "y", "z", "vx", "vy", "vz", "h", "h8", "Bx", "By", "Bz", "psi",
            "eta_{OR}", "eta_{HE}", "eta_{AD}", "ne/n", "divB", "curlBx", "curlBy", "curlBz"]
    missing = [c for c in want if c not in sdf.columns]
    check("columns", not missing, f"missing {missing}" if missing else f"{len(sdf.columns)} columns")
    check("dtypes", sdf["h"].dtype == np.float32 and sdf["x"].dtype == np.float64
          and sdf["iorig"].dtype == np.int64,
          f"h {sdf['h'].dtype}, x {sdf['x'].dtype}, iorig {sdf['iorig'].dtype}")
    check("rows", len(sdf) == len(truth), f"{len(sdf)} read, {len(truth)} written")
    exact = {"x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz", "Bx": "Bx", "By": "By",
             "Bz": "Bz", "psi": "psi", "eta_{OR}": "eta_OR", "eta_{HE}": "eta_HE",
             "eta_{AD}": "eta_AD", "ne/n": "ne_n", "h8": "h"}
    for col, t in exact.items():
        same = np.array_equal(sdf[col].to_numpy(), truth[t].to_numpy())
        check(f"{col} bit for bit", same, "identical" if same else
              f"max |diff| {np.abs(sdf[col].to_numpy() - truth[t].to_numpy()).max():.3e}")
    h32 = truth["h"].to_numpy().astype(np.float32)
    check("h = f32(h written)", np.array_equal(sdf["h"].to_numpy(), h32), "identical")
    p = sdf.params
    m, hfact = truth["m"][0], truth["hfact"][0]
    udist, umass = 1e16, 1.9891e33
    utime = np.sqrt(udist**3 / (6.672041e-8 * umass))
    umagfd = umass / (utime * np.sqrt(umass * udist / (4 * np.pi)))
    header = {"massoftype": m, "hfact": hfact, "time": 0.125, "udist": udist, "umass": umass,
              "nparttot": len(truth), "npartoftype": len(truth), "npartoftype_9": len(truth)}
    for k, v in header.items():
        check(f"params[{k}]", k in p and p[k] == v, f"{p.get(k)!r} (want {v!r})")
    for k, v in {"utime": utime, "umagfd": umagfd}.items():
        check(f"params[{k}]", k in p and abs(p[k] / v - 1) < 1e-14, f"{p.get(k)!r} (want {v!r})")
    fid = p.get("file_identifier", "")
    check("file_identifier", fid.startswith("FT:Phantom:"), repr(fid))

    # 2. Density. sarracen evaluates m (hfact/h)^3 on the float32 h column; with pandas 3 the
    # result stays float32, so besides the f32 rounding of h (3 * 2^-24 after the cube) it carries
    # f32 roundings of its own, each <= 2^-24 relative: hfact/h (x3 by the cube), pow (up to 1 ulp
    # = 2 * 2^-24), mass to f32, the product: bound 7 * 2^-24 against the same formula in f64,
    # 10 * 2^-24 against the f64 truth.
    sdf.calc_density()
    rho = sdf["rho"].to_numpy()
    eps32 = 2.0**-24
    own = m * (hfact / h32.astype(np.float64)) ** 3
    d_own = np.abs(rho / own - 1).max()
    b_own = (7 if rho.dtype == np.float32 else 1e-8) * eps32
    check("calc_density = m (hfact/h32)^3", d_own <= b_own,
          f"rho {rho.dtype}, max rel. diff {d_own:.2e} (bound {b_own:.2e})")
    rho_true = m * (hfact / truth["h"].to_numpy()) ** 3
    d_true = np.abs(rho / rho_true - 1).max()
    b_true = 3 * eps32 + b_own
    check("calc_density vs f64 truth", d_true <= b_true,
          f"max rel. diff {d_true:.2e} (bound {b_true:.2e}: f32 rounding of h, cubed, + the above)")

    # 3. Pictures against sarracen's interpolation (cubic kernel, pixel centres).
    npix = 96
    lim = (-1.2, 1.2)
    ext = ["--extent", "-1.2", "1.2", "-1.2", "1.2", "--npix", str(npix)]
    kw = dict(x_pixels=npix, y_pixels=npix, xlim=lim, ylim=lim)
    for axis, (xc, yc) in {"z": ("x", "y"), "y": ("x", "z")}.items():
        ours = render(a.nimhd, dump, a.dir, f"column_{axis}", ext + ["--axis", axis])
        theirs = sarracen.interpolate_3d_proj(sdf, "rho", x=xc, y=yc, normalize=False,
                                              dens_weight=False, **kw)
        # The same sum; the column kernels differ by their tables (sarracen: 1000 samples on [0, 2],
        # ours: 4000, both linear): |ΔF| <= |F''| Δq²/8 ~ 1e-6 F(0) inside the support, relatively
        # larger near q = 2 where F -> 0 as (2 - q)^4. Bounds 1e-5 dex (median), 1e-4 dex (worst).
        compare(f"column density along {axis} vs interpolate_3d_proj", ours, theirs, 1e-5, 1e-4)
    for tag, target in {"rho": "rho", "Bz": "Bz"}.items():
        ours = render(a.nimhd, dump, a.dir, f"slice_{tag}",
                      ext + ["--slice", target, "--at", "0.05"])
        with np.errstate(invalid="ignore"):  # sarracen divides 0/0 outside the sphere
            theirs = sarracen.interpolate_3d_cross(sdf, target, x="x", y="y", z="z", z_slice=0.05,
                                                   normalize=True, dens_weight=False, **kw)
        # The same normalised sum with the same kernel formula; sarracen's rho is the float32
        # column above (|error| <= 10 * 2^-24 = 6e-7 relative, 2.6e-7 dex) where it enters.
        compare(f"slice of {tag} vs interpolate_3d_cross", ours, theirs, 2.6e-7, 2.6e-7)
    ours = render(a.nimhd, dump, a.dir, "slice_By", ext + ["--slice", "By", "--at", "0.05"])
    with np.errstate(invalid="ignore"):
        theirs = sarracen.interpolate_3d_cross(sdf, "By", x="x", y="y", z="z", z_slice=0.05,
                                               normalize=True, dens_weight=False, **kw)
    compare_linear("slice of By (signed) vs interpolate_3d_cross", ours, theirs, 1e-8)

    # 4. Our reader on sarracen's writer.
    back = a.dir / "sphere_sarracen_00000"
    sdf_w, sinks_w = sarracen.read_phantom(str(dump))
    sarracen.write_phantom(str(back), sdf_w, sinks_w)
    ours_back = render(a.nimhd, back, a.dir, "column_back", ext + ["--axis", "z"])
    ours = np.loadtxt(a.dir / "column_z.csv", delimiter=",", comments="#", ndmin=2)
    # nimhd's sum is deterministic (fixed particle chunks), so the same particles give the same bits.
    same = np.array_equal(ours, ours_back)
    check("nimhd render reads sarracen.write_phantom's file", same,
          "identical column density" if same else
          f"max |diff| / max {np.abs(ours_back - ours).max() / ours.max():.2e}")

    # 5. A collapse dump written by the run loop.
    if (a.dir / "collapse" / "collapse_truth.csv").exists():
        csdf, cdump = check_collapse(a.dir / "collapse")
        check_collapse_pictures(csdf, cdump, a.nimhd, a.dir)

    if FAILED:
        print(f"{len(FAILED)} check(s) failed: {', '.join(FAILED)}")
    # The plain closing line CI reads, counting every check above.
    print(f"sarracen: {len(PASSED)} passed, {len(FAILED)} failed")
    return 1 if FAILED else 0


if __name__ == "__main__":
    sys.exit(main())
