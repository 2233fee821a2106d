#!/usr/bin/env python3
"""Render + fit every Table 1 target over a grid of distances and wrist angles.

For each of the 26 targets (Phase I objects 01-10, Phase II scenes A-D places 1-4), each
distance and each wrist angle, `dorsal render` makes one simulated D435 frame and `dorsal fit`
runs the pipeline on it. A view is right when the model kind is Table 1's and the grasping
dimension (diameter, or the aimed face's width) is within --tolerance-mm of Table 1's.

    tools/pose_sweep.py --dorsal target/release/dorsal \
        --distances-m 0.16,0.18,0.20,0.22,0.24,0.26,0.28,0.30,0.32,0.34,0.36 \
        --wrists-deg=-90,-45,0,45,90 [--seed S] [--params P.json] [--json OUT.json]

Prints the count of right views, how many were segmented again on finer cells or split off a
support, and one line per wrong view. Uses only the Python standard library.
"""

import argparse
import itertools
import json
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

TABLE1 = Path(__file__).resolve().parent.parent.parent / "shared" / "reference" / "table1.json"


def floats(text):
    return [float(x) for x in text.split(",") if x]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dorsal", default="target/release/dorsal", help="the dorsal binary")
    ap.add_argument("--table1", default=str(TABLE1), help="Table 1 as JSON (shared/reference/table1.json)")
    ap.add_argument("--distances-m", type=floats, default=floats("0.18,0.22,0.26,0.30,0.34"))
    ap.add_argument("--wrists-deg", type=floats, default=floats("0,45"))
    ap.add_argument("--tolerance-mm", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=7, help="dorsal render's noise seed")
    ap.add_argument("--params", help="a PipelineParams JSON file passed to dorsal fit")
    ap.add_argument("--jobs", type=int, default=2, help="views run at once")
    ap.add_argument("--json", help="write every view's result to this file")
    args = ap.parse_args()

    try:
        objects = {o["id"]: o for o in json.load(open(args.table1))["objects"]}
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"{args.table1}: cannot read Table 1: {e}")
    targets = [(f"phase1/{i:02d}", 1) for i in range(1, 11)] + [(f"phase2/{s}", k) for s in "ABCD" for k in range(1, 5)]
    scratch = Path(tempfile.mkdtemp(prefix="dorsal-pose-sweep-"))

    def run(job):
        (scene, place), distance_m, wrist_deg = job
        pcd = scratch / f"{scene.replace('/', '_')}_{place}_{distance_m}_{wrist_deg}.pcd"
        wrist = f"--wrist-deg={wrist_deg}"
        render = subprocess.run([args.dorsal, "render", "--scene", scene, "--target", str(place),
                                 "--distance-m", str(distance_m), wrist, "--seed", str(args.seed), "--out", str(pcd)],
                                capture_output=True, text=True)
        found = re.search(r"\((\d+) ", render.stdout + render.stderr)
        if render.returncode != 0 or not found:
            sys.exit(f"dorsal render {scene} {place} failed: {render.stderr.strip()}")
        fit_cmd = [args.dorsal, "fit", str(pcd), wrist, "--json"] + (["--params", args.params] if args.params else [])
        fit = subprocess.run(fit_cmd, capture_output=True, text=True)
        pcd.unlink(missing_ok=True)
        if fit.returncode != 0:
            sys.exit(f"dorsal fit {pcd} failed: {fit.stderr.strip()}")
        report = json.loads(fit.stdout)
        obj = objects[int(found.group(1))]
        model = report["model"] or {}
        dim_m = model.get("diameter_m") or (model.get("face") or {}).get("width_m")
        dim_mm = None if dim_m is None else round(dim_m * 1e3, 1)
        right = model.get("kind") == obj["model"] and dim_mm is not None and abs(dim_mm - obj["grasp_dim_mm"]) <= args.tolerance_mm
        return {"scene": scene, "place": place, "distance_m": distance_m, "wrist_deg": wrist_deg,
                "object": obj["id"], "tag": obj["tag"], "kind": model.get("kind"), "grasp_dim_mm": dim_mm,
                "table1_kind": obj["model"], "table1_grasp_dim_mm": obj["grasp_dim_mm"], "right": right,
                "refined_vccs_voxel_m": report.get("refined_vccs_voxel_m"),
                "support_split": report.get("support_split", False)}

    jobs = list(itertools.product(targets, args.distances_m, args.wrists_deg))
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        views = list(pool.map(run, jobs))
    scratch.rmdir()
    if args.json:
        json.dump(views, open(args.json, "w"), indent=1)
    wrong = [v for v in views if not v["right"]]
    retried = sum(1 for v in views if v["refined_vccs_voxel_m"])
    split = sum(1 for v in views if v["support_split"])
    print(f"{len(views) - len(wrong)} of {len(views)} views right (kind and grasping dimension within "
          f"{args.tolerance_mm:g} mm of Table 1); segmented again on finer cells: {retried}, split off a support: {split}")
    for v in wrong:
        print(f"  {v['scene']} place {v['place']} ({v['object']:02d} {v['tag']}) at {v['distance_m']} m, wrist "
              f"{v['wrist_deg']:g} deg: {v['kind']} {v['grasp_dim_mm']} mm, Table 1 {v['table1_kind']} "
              f"{v['table1_grasp_dim_mm']} mm")


if __name__ == "__main__":
    main()
