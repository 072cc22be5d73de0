"""Per-case comparison of two trees' noisy-curve outputs, in memory.

The inputs of ``bench_denoise.py`` (28 tuning, 10 held-out) and both noise levels of
``bench_network.py``'s 13-curve network, built once; every case faired by
``fair(wf, FairOptions(length="free", tolerance=3 sigma), workers=1)`` in one process per
tree; then, per output curve, whether it is bit-identical and, where not, pole counts,
rms / max distance to the clean curve (units of sigma), extra extrema, end errors, the
largest distance to the input (units of the tolerance) and the largest pole move, with
the run records compared.

    python benchmarks/compare_denoise.py build CASES.pkl            (from the base tree's root)
    python benchmarks/compare_denoise.py run ROOT CASES.pkl OUT.pkl (fair every case with ROOT's code)
    python benchmarks/compare_denoise.py diff CASES.pkl A.pkl B.pkl (from the base tree's root)
"""
import os, pickle, sys, time

def _use(root):
    sys.path[:0] = [root, root + "/benchmarks"]
    import wireframe_fair
    assert wireframe_fair.__file__.startswith(os.path.realpath(root)) or wireframe_fair.__file__.startswith(root), wireframe_fair.__file__

def build(out):
    import bench_denoise as B
    import bench_network as BN
    import numpy as np
    from wireframe_fair.curves.bspline import BSplineCurve
    from wireframe_fair.curves.nurbs import NurbsData
    def interp(pts):
        return NurbsData.from_bspline(BSplineCurve.interpolate(pts, degree=3))
    cases = []
    tuning = B.step_curves(B.STEP_FILES) + B.analytic_curves()
    for lab, clean, n, frac, pts, sigma in B.seeded_inputs(tuning, B.SIZES, B.NOISE):
        cases.append(dict(set=f"N={n}", label=f"{lab} N={n} {frac}", clean=clean, sigma=sigma, curves=[interp(pts)]))
    held = B.holdout_curves(B.HOLDOUT_FILES, B.HOLDOUT_PER_FILE, B.HOLDOUT_SEED)
    for lab, clean, n, _, pts, sigma in B.seeded_inputs(held, (B.HOLDOUT_N,), (B.HOLDOUT_NOISE,)):
        cases.append(dict(set="held-out", label=f"{lab}", clean=clean, sigma=sigma, curves=[interp(pts)]))
    for k, frac in enumerate((0.005, 0.02)):
        names, clean, joins = BN.clean_network()
        pts = np.vstack([c.sample(400) for c in clean])
        sigma = frac * float(np.linalg.norm(pts.max(0) - pts.min(0)))
        rng = np.random.default_rng(7 + k)
        samples = [BN.noisy_samples(c, 200, sigma, rng) for c in clean]
        cases.append(dict(set="network", label=f"network {frac}", clean=clean, sigma=sigma,
                          curves=[BN.g1_input(p, c) for p, c in zip(samples, clean)], names=names))
    raw = [dict(c, clean=[_raw(x) for x in (c["clean"] if isinstance(c["clean"], list) else [c["clean"]])],
                curves=[_raw(x) for x in c["curves"]]) for c in cases]
    pickle.dump(raw, open(out, "wb"))
    print(len(raw), "cases")

def _raw(g):
    return (g.degree, g.knots, g.poles, g.weights, g.domain)

def _nd(r):
    from wireframe_fair.curves.nurbs import NurbsData
    return NurbsData(*r)

def run(cases_file, out, only=None):
    from wireframe_fair import fair
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe
    from wireframe_fair.pipeline.options import FairOptions
    cases = pickle.load(open(cases_file, "rb"))
    res = []
    for i, c in enumerate(cases):
        if only is not None and c["set"] not in only:
            res.append(None); continue
        names = c.get("names") or [f"c{j}" for j in range(len(c["curves"]))]
        wf = Wireframe(tuple(CurveRecord(nm, None, "bspline", _nd(g)) for nm, g in zip(names, c["curves"])))
        opts = FairOptions(length="free", tolerance=3 * c["sigma"])
        t0 = time.perf_counter()
        r = fair(wf, opts, workers=1)
        dt = time.perf_counter() - t0
        run = {k: v for k, v in r.run.items() if k not in ("seconds",)}
        res.append(dict(curves=[_raw(x.geometry) for x in r.wireframe.curves], seconds=dt,
                        denoised=r.run.get("denoised"), run=repr(sorted((k, str(v)) for k, v in run.items() if 'second' not in k and 'time' not in k))))
    pickle.dump(res, open(out, "wb"))

def diff(cases_file, a_file, b_file):
    import numpy as np
    from _peers import curve_errors
    from wireframe_fair.curves import distance as D
    cases = pickle.load(open(cases_file, "rb"))
    A, B = pickle.load(open(a_file, "rb")), pickle.load(open(b_file, "rb"))
    ident = total = 0
    worst = {}
    rows = []
    for c, a, b in zip(cases, A, B):
        if a is None or b is None:
            continue
        for j, (ga, gb, cl) in enumerate(zip(a["curves"], b["curves"], c["clean"])):
            total += 1
            same = (ga[0] == gb[0] and np.array_equal(ga[1], gb[1]) and np.array_equal(ga[2], gb[2]))
            if same:
                ident += 1
                continue
            na, nb, ncl = _nd(ga), _nd(gb), _nd(cl)
            ea, eb = curve_errors(na, ncl, c["sigma"]), curve_errors(nb, ncl, c["sigma"])
            inp = _nd(c["curves"][j])
            p = na.sample(20000); q = nb.sample(20000)
            tol = 3 * c["sigma"]
            da, db = D.project(p, inp).max() / tol, D.project(q, inp).max() / tol
            dpole = float(np.max(np.abs(ga[2] - gb[2]))) if ga[2].shape == gb[2].shape else float("nan")
            rows.append((c["label"] + (f" #{j}" if len(c["curves"]) > 1 else ""), len(ga[2]), len(gb[2]), ea, eb, da, db, dpole))
    print(f"identical curves: {ident}/{total}")
    keys = ("rms", "max", "extrema", "end", "tangent", "length")
    agg = {k: 0.0 for k in keys}
    for lab, pa, pb, ea, eb, da, db, dp in rows:
        flags = []
        if pa != pb: flags.append(f"POLES {pa}->{pb}")
        if ea["extrema"] != eb["extrema"]: flags.append(f"EXTREMA {ea['extrema']}->{eb['extrema']}")
        if abs(ea["end"] - eb["end"]) > 1e-9: flags.append(f"END {ea['end']:.3g}->{eb['end']:.3g}")
        for k in ("rms", "max"):
            agg[k] = max(agg[k], abs(eb[k] - ea[k]))
        agg["tangent"] = max(agg["tangent"], abs(eb["tangent"] - ea["tangent"]))
        agg["length"] = max(agg["length"], abs(eb["length"] - ea["length"]))
        print(f"{lab[:46]:46} poles {pa:3d}/{pb:3d} rms {ea['rms']:.6f}->{eb['rms']:.6f} ({eb['rms']-ea['rms']:+.2e}) "
              f"max {ea['max']:.5f}->{eb['max']:.5f} ({eb['max']-ea['max']:+.2e}) ext {ea['extrema']:+d}/{eb['extrema']:+d} "
              f"dev/tol {da:.4f}/{db:.4f} dpole {dp:.1e} {' '.join(flags)}")
    print("max |diff|:", {k: f"{v:.2e}" for k, v in agg.items()})
    for lab, a, b in ((c["label"], x, y) for c, x, y in zip(cases, A, B) if x is not None and y is not None):
        if a["run"] != b["run"] or a["denoised"] != b["denoised"]:
            print("RUN RECORD DIFFERS:", lab)

if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "build":
        _use(os.getcwd()); build(sys.argv[2])
    elif cmd == "run":
        _use(sys.argv[2]); run(sys.argv[3], sys.argv[4], sys.argv[5].split(",") if len(sys.argv) > 5 else None)
    elif cmd == "diff":
        _use(os.getcwd()); diff(sys.argv[2], sys.argv[3], sys.argv[4])
