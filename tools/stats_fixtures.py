#!/usr/bin/env python3
"""Writes the SciPy reference fixtures for `dorsal_core::stats` (core/tests/fixtures/stats/).

    pip install scipy numpy
    python3 tools/stats_fixtures.py            # writes core/tests/fixtures/stats/*.json, *.csv

Every data set is generated from fixed seeds, so re-running with the same SciPy/NumPy gives the
same files. Each JSON file records the SciPy and NumPy versions. Undefined results are `null`
(the Rust side's `None`), following the conventions documented in `core/src/stats/`:
- Wilcoxon with no non-zero difference: statistic 0, p null (SciPy: 1 for n <= 13, NaN above);
- Shapiro-Wilk on constant data: W and p null (SciPy warns and returns 1, 1);
- Friedman with every row tied, Tukey with zero pooled variance: null (SciPy: NaN).

The analysis fixture (`analysis_trials.csv` -> `analysis_expected.json`) re-implements the
definitions of `core/src/stats/analysis.rs` with NumPy and SciPy: successful trials only,
per-subject medians, Friedman over complete subjects, Wilcoxon per block pair with Bonferroni,
Tukey HSD over objects, Wilcoxon per object between the two phases.
"""

import csv
import itertools
import json
import math
import os
import sys
import warnings

import numpy as np
import scipy
from scipy import special, stats

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "core", "tests", "fixtures", "stats")
TABLE1 = os.path.join(ROOT, "drivers", "data", "table1.json")

META = {
    "generator": "tools/stats_fixtures.py",
    "scipy": scipy.__version__,
    "numpy": np.__version__,
    "python": sys.version.split()[0],
}


def num(x):
    """A finite float, or None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def write(name, payload):
    path = os.path.join(OUT, name)
    with open(path, "w") as f:
        json.dump({"meta": META, **payload}, f, indent=1, allow_nan=False)
        f.write("\n")
    print("wrote", os.path.relpath(path, ROOT))


# ---------------------------------------------------------------- reference conventions


def ref_describe(values):
    v = np.asarray(values, dtype=float)
    q1, q3 = np.percentile(v, 25), np.percentile(v, 75)
    return {"median": float(np.median(v)), "q1": float(q1), "q3": float(q3), "iqr": float(q3 - q1)}


def ref_shapiro(values):
    v = np.asarray(values, dtype=float)
    if len(v) < 3 or np.ptp(v) == 0:
        return None, None
    r = stats.shapiro(v)
    return num(r.statistic), num(r.pvalue)


def ref_friedman(rows):
    """rows: subjects x conditions."""
    if len(rows) == 0 or len(rows[0]) < 3:
        return None, None
    cols = np.asarray(rows, dtype=float).T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = stats.friedmanchisquare(*cols)
    s = num(r.statistic)
    return s, (num(r.pvalue) if s is not None else None)


def ref_wilcoxon(x, y):
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(x) == 0:
        return None, None
    if np.all(x - y == 0):
        return 0.0, None
    r = stats.wilcoxon(x, y)
    return num(r.statistic), num(r.pvalue)


def wilcoxon_path(d):
    """Which branch SciPy 1.17's method='auto' takes (for reading the fixture, not checked)."""
    d = np.asarray(d, dtype=float)
    nz = np.abs(d[d != 0])
    ties = len(np.unique(nz)) < len(nz)
    if len(d) > 50:
        return "normal"
    if not ties and len(nz) == len(d):
        return "exact"
    return "permutation" if len(d) <= 13 else "normal"


def ref_tukey(groups):
    groups = [np.asarray(g, dtype=float) for g in groups]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.tukey_hsd(*groups)
    se = np.broadcast_to(np.asarray(res._stand_err, dtype=float), res.pvalue.shape)
    mse_zero = not np.all(se > 0)
    pairs = []
    for a, b in itertools.combinations(range(len(groups)), 2):
        diff = float(res.statistic[a, b])
        pairs.append({
            "a": a,
            "b": b,
            "mean_difference": diff,
            "statistic": None if mse_zero else float(abs(diff) / se[a, b]),
            "p": None if mse_zero else num(res.pvalue[a, b]),
        })
    return pairs


# ---------------------------------------------------------------- per-test fixtures


def distributions_fixture():
    zs = [-38.0, -12.0, -8.0, -5.0, -3.5, -2.0, -1.0, -0.3, 0.0, 0.4, 1.3, 1.96, 2.7, 3.6, 5.5, 9.0, 20.0]
    normal = [{"z": z, "cdf": float(special.ndtr(z)), "sf": float(stats.norm.sf(z))} for z in zs]
    chi2 = []
    for df in [1, 2, 3, 4, 5, 9, 15, 40]:
        for x in [0.01, 0.5, 1.0, 2.5, 6.0, 11.1, 25.0, 60.0, 150.0]:
            chi2.append({"x": x, "df": df, "sf": float(stats.chi2.sf(x, df))})
    srange = []
    for k in [2, 3, 5, 10, 16]:
        for df in [2, 5, 20, 90, 1000, 200000]:
            for q in [0.5, 1.5, 3.0, 4.5, 6.0]:
                srange.append({"q": q, "k": k, "df": df, "cdf": float(stats.studentized_range.cdf(q, k, df))})
    write("distributions.json", {"normal": normal, "chi2_sf": chi2, "studentized_range_cdf": srange})


def describe_fixture(rng):
    cases = []
    for n in [1, 2, 3, 4, 5, 7, 10, 11, 30]:
        v = np.round(rng.lognormal(2.0, 0.3, n), 2)
        cases.append({"name": f"lognormal n={n}", "values": v.tolist(), **ref_describe(v)})
    v = [5.0, 5.0, 5.0, 6.0, 6.0, 7.5, 7.5, 7.5, 7.5, 9.0]
    cases.append({"name": "ties n=10", "values": v, **ref_describe(v)})
    write("describe.json", {"cases": cases})


def shapiro_fixture(rng):
    cases = []
    def add(name, v):
        v = [float(x) for x in v]
        w, p = ref_shapiro(v)
        cases.append({"name": name, "values": v, "w": w, "p": p})
    for n in [3, 4, 5, 6, 7, 10, 11, 12, 20, 50, 100, 500]:
        add(f"normal n={n}", rng.normal(8.0, 1.5, n))
    for n in [3, 5, 10, 11, 12, 30]:
        add(f"skewed n={n}", rng.lognormal(2.0, 0.8, n))
    add("ties n=10", np.round(rng.normal(8.0, 1.5, 10)))
    add("ties n=30", np.round(rng.normal(8.0, 1.5, 30)))
    add("outlier n=8", [7.1, 7.3, 7.2, 7.4, 7.0, 7.3, 7.2, 30.0])
    add("constant n=5", [4.0] * 5)
    write("shapiro.json", {"cases": cases})


def friedman_fixture(rng):
    cases = []
    def add(name, rows):
        rows = [[float(x) for x in r] for r in rows]
        s, p = ref_friedman(rows)
        cases.append({"name": name, "rows": rows, "statistic": s, "p": p})
    learning = np.array([9.9, 8.6, 7.9, 7.3, 6.8])
    add("paper-like 10x5", learning + rng.normal(0, 1.2, (10, 5)))
    add("paper-like 10x5 ties", np.round(learning + rng.normal(0, 1.2, (10, 5))))
    add("10x3", np.array([9.2, 8.3, 7.8]) + rng.normal(0, 1.0, (10, 3)))
    add("6x3 no effect", rng.normal(5, 1, (6, 3)))
    add("20x4", rng.normal(0, 1, (20, 4)) + np.array([0, 0.3, 0.6, 0.9]))
    add("1x4", [[3.0, 1.0, 4.0, 2.0]])
    add("rows partly tied", [[1, 1, 2], [2, 2, 2], [3, 1, 2], [1, 2, 3], [5, 5, 1]])
    add("all rows tied", [[2, 2, 2], [4, 4, 4], [1, 1, 1]])
    write("friedman.json", {"cases": cases})


def wilcoxon_fixture(rng):
    cases = []
    def add(name, x, y):
        x = [float(v) for v in x]
        y = [float(v) for v in y]
        s, p = ref_wilcoxon(x, y)
        d = np.asarray(x) - np.asarray(y)
        cases.append({"name": name, "x": x, "y": y, "statistic": s, "p": p, "scipy_path": wilcoxon_path(d)})
    for n in [1, 3, 5, 10, 13, 14, 30, 50, 51, 60]:
        x = rng.normal(8.0, 1.5, n)
        add(f"continuous n={n}", x, x - 0.5 + rng.normal(0, 1.0, n))
    for n in [5, 10, 13, 14, 30, 60]:
        x = np.round(rng.normal(8.0, 1.5, n) * 2) / 2
        y = np.round((x - 0.5 + rng.normal(0, 1.0, n)) * 2) / 2
        add(f"ties n={n}", x, y)
    for n in [8, 13, 20, 55]:
        x = np.round(rng.normal(8.0, 1.5, n), 1)
        y = x - np.round(rng.normal(0.3, 0.8, n), 1)
        y[: max(2, n // 6)] = x[: max(2, n // 6)]
        add(f"zeros n={n}", x, y)
    add("all positive n=9", np.arange(1.0, 10.0), np.zeros(9))
    add("equal differences n=12", np.full(12, 3.0), np.full(12, 2.0))
    add("equal differences n=20", np.full(20, 3.0), np.full(20, 2.0))
    add("all zero n=6", np.full(6, 3.0), np.full(6, 3.0))
    write("wilcoxon.json", {"cases": cases})


def tukey_fixture(rng):
    cases = []
    def add(name, groups):
        groups = [[float(v) for v in g] for g in groups]
        cases.append({"name": name, "groups": groups, "pairs": ref_tukey(groups)})
    means = np.array([9.0, 12.5, 8.0, 7.5, 7.0, 11.5, 7.8, 7.2, 8.4, 7.6])
    add("paper-like 10 objects x 10 subjects", [m + rng.normal(0, 1.3, 10) for m in means])
    add("unbalanced 4 groups", [rng.normal(m, 1.0, n) for m, n in zip([5, 6, 6.5, 8], [3, 5, 8, 4])])
    add("2 groups", [rng.normal(5, 1, 6), rng.normal(6, 1, 9)])
    add("3 groups of 2 (df 3)", [[1.0, 2.0], [2.5, 3.5], [6.0, 7.5]])
    add("16 objects x 10 subjects", [rng.normal(8 + (i % 5) * 0.7, 1.5, 10) for i in range(16)])
    write("tukey.json", {"cases": cases})


# ---------------------------------------------------------------- synthetic trial table

COLUMNS = ["subject", "phase", "block", "trial", "object", "scene", "tat_s", "takeover_s",
           "grasp_at_takeover", "expected_grasp", "success", "recording", "t_start_s", "t_end_s"]


def synthetic_trials(rng):
    with open(TABLE1) as f:
        table1 = {o["id"]: o for o in json.load(f)["objects"]}
    # Paper Figures 8C/9C: 02 and 06 slow in Phase I; 13, 04 and 15 slow in Phase II.
    difficulty1 = {1: 1.5, 2: 4.0, 3: 0.5, 4: 0.8, 5: -0.5, 6: 3.0, 7: 0.2, 8: -0.3, 9: 0.4, 10: -0.2}
    difficulty2 = {o: 0.0 for o in range(1, 17)}
    difficulty2.update({13: 3.0, 4: 2.5, 15: 3.5, 6: -0.8, 5: 0.7, 7: 0.9})
    rows = []
    for s in range(1, 11):
        subject = f"S{s:02d}"
        skill = rng.normal(0.0, 0.8)
        clock = 0.0
        for phase, blocks in ((1, 5), (2, 3)):
            for block in range(1, blocks + 1):
                if subject == "S10" and phase == 1 and block == 4:
                    continue  # S10 missed Phase I block 4: the Friedman test leaves S10 out.
                if phase == 1:
                    order = [(o, "") for o in range(1, 11)]
                else:
                    scenes = list("ABCD")
                    rng.shuffle(scenes)
                    order = []
                    for sc in scenes:
                        members = sorted(
                            (int(t["phase2"]["scene"][1]), oid)
                            for oid, t in table1.items() if t["phase2"]["scene"][0] == sc)
                        order += [(oid, sc) for _, oid in members]
                for trial, (obj, scene) in enumerate(order, start=1):
                    base = 9.5 if phase == 1 else 8.8
                    learning = (1.0 if phase == 1 else 0.7) * (block - 1)
                    diff = (difficulty1 if phase == 1 else difficulty2)[obj]
                    tat = base - learning + diff + skill + rng.normal(0.0, 1.1)
                    tat = round(max(2.5, tat), 1)  # stopwatch resolution 0.1 s: ties
                    success = bool(rng.random() > 0.05)
                    expected = table1[obj]["grasp"]
                    takeover = rng.random() < 0.25
                    takeover_s = round(float(tat * rng.uniform(0.3, 0.8)), 2) if takeover else None
                    grasp_tk = (expected if rng.random() < 0.8 else
                                ("lateral" if expected == "palmar" else "palmar")) if takeover else None
                    recording = (f"recordings/{subject}/p{phase}b{block}t{trial:02d}.bag"
                                 if rng.random() < 0.3 else "")
                    if subject == "S03" and phase == 2 and block == 1 and trial == 2:
                        recording = 'recordings/S03/cluttered, "scene" run.bag'  # quoting
                    start = round(clock, 3)
                    clock += tat + round(float(rng.uniform(4.0, 9.0)), 3)
                    rows.append({
                        "subject": subject, "phase": phase, "block": block, "trial": trial,
                        "object": f"{obj:02d}", "scene": scene, "tat_s": tat,
                        "takeover_s": "" if takeover_s is None else takeover_s,
                        "grasp_at_takeover": grasp_tk or "", "expected_grasp": expected,
                        "success": "true" if success else "false", "recording": recording,
                        "t_start_s": start, "t_end_s": round(start + tat, 3),
                    })
    return rows


def subject_medians(trials, key):
    grouped = {}
    for t in trials:
        grouped.setdefault(key(t), {}).setdefault(t["subject"], []).append(t["tat_s"])
    return {k: {s: float(np.median(v)) for s, v in sorted(subs.items())} for k, subs in sorted(grouped.items())}


def block_friedman(by_block):
    blocks = sorted(by_block)
    subjects = sorted({s for m in by_block.values() for s in m})
    rows = [[by_block[b][s] for b in blocks] for s in subjects if all(s in by_block[b] for b in blocks)]
    stat, p = ref_friedman(rows) if rows else (None, None)
    return {"statistic": stat, "p": p, "n_subjects": len(rows), "k": len(blocks)}


def block_pairs(by_block):
    blocks = sorted(by_block)
    npairs = len(blocks) * (len(blocks) - 1) // 2
    out = []
    for a, b in itertools.combinations(blocks, 2):
        common = [s for s in by_block[a] if s in by_block[b]]
        x = [by_block[a][s] for s in common]
        y = [by_block[b][s] for s in common]
        stat, p = ref_wilcoxon(x, y)
        out.append({"a": a, "b": b, "statistic": stat, "p": p,
                    "p_bonferroni": None if p is None else min(1.0, p * npairs), "n_subjects": len(common)})
    return out


def summary(values):
    d = ref_describe(values)
    return {"median_s": d["median"], "iqr_s": d["iqr"], "q1_s": d["q1"], "q3_s": d["q3"], "n_subjects": len(values)}


def analyse_phase(phase, trials):
    by_block = subject_medians(trials, lambda t: t["block"])
    by_object = subject_medians(trials, lambda t: t["object"])
    by_object_block = subject_medians(trials, lambda t: (t["object"], t["block"]))
    blocks, shapiro_blocks, subject_blocks = [], [], []
    for b, subs in by_block.items():
        v = list(subs.values())
        blocks.append({"block": b, **summary(v)})
        w, p = ref_shapiro(v)
        shapiro_blocks.append({"block": b, "w": w, "p": p, "n_subjects": len(v)})
        subject_blocks += [{"subject": s, "block": b, "median_s": m} for s, m in subs.items()]
    subject_blocks.sort(key=lambda r: (r["subject"], r["block"]))
    objects = [{"object": o, **summary(list(subs.values()))} for o, subs in by_object.items()]
    tested = [(o, list(subs.values())) for o, subs in by_object.items() if len(subs) >= 2]
    tukey = []
    if len(tested) >= 2:
        for pr in ref_tukey([g for _, g in tested]):
            tukey.append({"a": tested[pr["a"]][0], "b": tested[pr["b"]][0], "p": pr["p"],
                          "statistic": pr["statistic"], "mean_difference_s": pr["mean_difference"]})
    object_blocks = [{"object": o, "block": b, **summary(list(subs.values())), "values_s": list(subs.values())}
                     for (o, b), subs in by_object_block.items()]
    object_block_tests = []
    for o in by_object:
        per_block = {b: subs for (oo, b), subs in by_object_block.items() if oo == o}
        object_block_tests.append({"object": o, "friedman": block_friedman(per_block),
                                   "wilcoxon": block_pairs(per_block)})
    return {
        "phase": phase, "blocks": blocks, "friedman_blocks": block_friedman(by_block),
        "wilcoxon_blocks": block_pairs(by_block), "objects": objects, "tukey_objects": tukey,
        "shapiro_blocks": shapiro_blocks, "subject_blocks": subject_blocks,
        "object_blocks": object_blocks, "object_block_tests": object_block_tests,
    }


def degenerate_trials():
    """A small table hitting every undefined case of the analysis (see analysis.rs)."""
    rows = []
    def add(subject, phase, block, trial, obj, tat, success=True):
        rows.append({
            "subject": subject, "phase": phase, "block": block, "trial": trial,
            "object": f"{obj:02d}", "scene": "" if phase == 1 else "A", "tat_s": tat,
            "takeover_s": "", "grasp_at_takeover": "", "expected_grasp": "palmar",
            "success": "true" if success else "false", "recording": "",
            "t_start_s": 10.0 * trial, "t_end_s": 10.0 * trial + tat,
        })
    varied = {"S01": 6.1, "S02": 8.4, "S03": 7.2}
    for s in ["S01", "S02", "S03"]:
        # Phase I, 2 blocks (Friedman needs 3): object 01 always 5.0 s (Wilcoxon across blocks
        # has only zero differences), object 02 varies in block 1 and is 7.0 s in block 2, so
        # every block-2 median is 6.0 s (Shapiro-Wilk on a constant sample).
        add(s, 1, 1, 1, 1, 5.0)
        add(s, 1, 1, 2, 2, varied[s])
        add(s, 1, 2, 1, 1, 5.0)
        add(s, 1, 2, 2, 2, 7.0)
        add(s, 1, 2, 3, 3, 30.0, success=False)
        # Phase II, one block: objects 01 and 02 constant over subjects (Tukey: zero pooled
        # variance); object 01 equals its Phase I value (phase comparison: zero differences).
        add(s, 2, 1, 1, 1, 5.0)
        add(s, 2, 1, 2, 2, 8.0)
    # Object 03 seen by one subject only (left out of Tukey).
    add("S01", 1, 2, 3, 3, 6.0)
    return rows


def write_analysis(rows, stem):
    csv_path = os.path.join(OUT, f"{stem}_trials.csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print("wrote", os.path.relpath(csv_path, ROOT))
    # Read back exactly as the Rust side does.
    with open(csv_path, newline="") as f:
        trials = [dict(r, phase=int(r["phase"]), block=int(r["block"]), tat_s=float(r["tat_s"]))
                  for r in csv.DictReader(f)]
    used = [t for t in trials if t["success"] == "true" and math.isfinite(t["tat_s"])]
    phases = sorted({t["phase"] for t in used})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = {"phases": [analyse_phase(p, [t for t in used if t["phase"] == p]) for p in phases]}
    comparison = []
    if len(phases) >= 2:
        a = subject_medians([t for t in used if t["phase"] == phases[0]], lambda t: t["object"])
        b = subject_medians([t for t in used if t["phase"] == phases[1]], lambda t: t["object"])
        for o in sorted(set(a) & set(b)):
            common = [s for s in a[o] if s in b[o]]
            stat, p = ref_wilcoxon([a[o][s] for s in common], [b[o][s] for s in common])
            comparison.append({"object": o, "statistic": stat, "p": p, "n_subjects": len(common),
                               "phases": phases[:2]})
    result["phase_comparison"] = comparison
    result["trials_total"] = len(trials)
    result["trials_used"] = len(used)
    write(f"{stem}_expected.json", {"csv": f"{stem}_trials.csv", "expected": result})


def main():
    os.makedirs(OUT, exist_ok=True)
    distributions_fixture()
    describe_fixture(np.random.default_rng(20220101))
    shapiro_fixture(np.random.default_rng(20220102))
    friedman_fixture(np.random.default_rng(20220103))
    wilcoxon_fixture(np.random.default_rng(20220104))
    tukey_fixture(np.random.default_rng(20220105))
    write_analysis(synthetic_trials(np.random.default_rng(20220106)), "analysis")
    write_analysis(degenerate_trials(), "analysis_degenerate")


if __name__ == "__main__":
    main()
