#!/usr/bin/env python3
# Benchmark tool only: riskcone never depends on SCIP or CPLEX (PyPI's pyscipopt and cplex).
"""Solve the CBLIB instances of ../shared/cblib with riskcone, SCIP and CPLEX in one run.

Usage: python3 benches/cblib.py [--dir DIR] [--riskcone BIN] [--time-limit S] [--gap REL]
                                [--solvers riskcone,scip,cplex] [--only NAME,...] [--json]

Every instance of DIR/manifest.json (default: $RISKCONE_CBLIB or ../shared/cblib) is solved
once per solver, one thread each, relative gap REL (default 1e-6), time limit S (default 60):
- riskcone: `BIN solve FILE --gap REL --time-limit S --json` (BIN default
  target/release/riskcone; build it first with `cargo build --release`), wall clock around
  the whole process (reading the file included);
- SCIP and CPLEX through benches/compare_solvers.py (only the optimise call is timed; CPLEX's
  Community Edition skips programs over 1000 variables or constraints).

Each claimed optimum of riskcone's is checked on the file itself (its rows and variable cones,
1e-6 relative per block, integrality 1e-6) with the independent reader of tests/scip_cbf.py;
a point that fails is a WRONG answer. Each answer is judged against the manifest's reference: `ok` when the status matches and the
objective is within 1e-5 relative (of max(1, |reference|)), `WRONG` when a status or objective
contradicts the reference (a wrong answer), `limit` when the time limit stopped it,
`undecided` for "infeasible or unbounded", `refused` when the solver gave an error. Printed: one row per instance, then per solver the count of ok,
the total time over the instances every solver answered ok, and riskcone's ratio to each.
Exit status 1 when riskcone gave a WRONG answer, else 0.
"""

import json
import math
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import compare_solvers  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def judge(status, objective, ref):
    """ok / WRONG / limit / refused for one answer against the manifest entry `ref`."""
    if status is None:
        return "refused"
    s = status.lower()
    if s in ("time_limit", "timelimit", "node_limit", "iteration_limit"):
        return "limit"
    if s == "unknown":  # e.g. "infeasible or unbounded", not decided
        return "undecided"
    want = ref["status"]
    if s in ("optimal", "almost_optimal"):
        if want != "optimal" or objective is None:
            return "WRONG"
        scale = max(1.0, abs(ref["objective"]))
        return "ok" if abs(objective - ref["objective"]) <= 1e-5 * scale else "WRONG"
    if s in ("infeasible", "unbounded"):
        return "ok" if s == want else "WRONG"
    return "refused"


def cone_violation(name, v):
    """How far the block `v` lies outside CBF cone `name` (0 inside), as CBF defines it."""
    if name == "F":
        return 0.0
    if name == "L+":
        return max([0.0] + [-x for x in v])
    if name == "L-":
        return max([0.0] + list(v))
    if name == "L=":
        return max([0.0] + [abs(x) for x in v])
    if name == "Q":
        return max(0.0, math.sqrt(sum(x * x for x in v[1:])) - v[0])
    if name == "QR":
        # 2 v0 v1 >= |v_2..|^2, v0, v1 >= 0 is the second-order cone of
        # ((v0 + v1) / sqrt 2, (v0 - v1) / sqrt 2, v_2..): measured as that cone's violation,
        # in the block's own units (the quadratic form's excess is in squared units, and
        # flags accurate points of large blocks).
        h = math.sqrt(0.5)
        head, diff = h * (v[0] + v[1]), h * (v[0] - v[1])
        return max(0.0, math.sqrt(diff * diff + sum(x * x for x in v[2:])) - head)
    raise ValueError(f"cone {name}")


def check_point(d, x):
    """Worst violation of `x` on the file's own rows and variable cones, relative to
    max(1, |b_i|, sum_j |a_ij x_j|) per block, and the worst integrality violation; read by
    tests/scip_cbf.py's reader, independent of riskcone's."""
    if len(x) != d["n"]:
        return float("inf"), float("inf")
    g = [d["b"].get(i, 0.0) for i in range(d["m"])]
    size = [abs(v) for v in g]
    for i, j, v in d["a"]:
        g[i] += v * x[j]
        size[i] += abs(v * x[j])
    worst, start = 0.0, 0
    for name, dim in d["con_cones"]:
        rows = range(start, start + dim)
        scale = max([1.0] + [size[i] for i in rows])
        worst = max(worst, cone_violation(name, [g[i] for i in rows]) / scale)
        start += dim
    start = 0
    for name, dim in d["var_cones"]:
        block = x[start:start + dim]
        scale = max([1.0] + [abs(t) for t in block])
        worst = max(worst, cone_violation(name, block) / scale)
        start += dim
    integral = max([0.0] + [abs(x[j] - round(x[j])) for j in d["ints"]])
    return worst, integral


def run_riskcone(binary, path, gap, time_limit):
    cmd = [binary, "solve", path, "--gap", str(gap), "--time-limit", str(time_limit), "--json"]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=time_limit * 3 + 30)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        return wall, None, None, None, p.stderr.strip().splitlines()[-1:] or ["error"], None
    out = json.loads(p.stdout)
    return wall, out.get("status"), out.get("objective"), out.get("nodes"), [], out.get("x")


# SCIP's "gaplimit" is an optimum within the requested gap.
SCIP_STATUS = {"optimal": "optimal", "gaplimit": "optimal", "infeasible": "infeasible",
               "unbounded": "unbounded", "timelimit": "time_limit", "inforunbd": "unknown"}


def norm_status(s):
    if s is None:
        return None
    s = str(s).lower()
    if s in SCIP_STATUS:
        return SCIP_STATUS[s]
    if "optimal" in s:
        return "optimal"
    if "infeasible" in s and "unbounded" not in s:
        return "infeasible"
    if "unbounded" in s and "infeasible" not in s:
        return "unbounded"
    return SCIP_STATUS.get(s, "time_limit" if "time" in s else "unknown")


def main(argv):
    args = argv[1:]
    directory = os.environ.get("RISKCONE_CBLIB", os.path.join(ROOT, "..", "shared", "cblib"))
    binary = os.path.join(ROOT, "target", "release", "riskcone")
    time_limit, gap, as_json = 60.0, 1e-6, False
    solvers = ["riskcone", "scip", "cplex"]
    only = None
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("--dir", "--riskcone", "--time-limit", "--gap", "--solvers", "--only"):
            if i + 1 >= len(args):
                print(f"{a} needs a value\n{__doc__}", file=sys.stderr)
                return 2
            v = args[i + 1]
            if a == "--dir":
                directory = v
            elif a == "--riskcone":
                binary = v
            elif a == "--time-limit":
                time_limit = float(v)
            elif a == "--gap":
                gap = float(v)
            elif a == "--solvers":
                solvers = v.split(",")
            else:
                only = set(v.split(","))
            i += 2
        elif a == "--json":
            as_json = True
            i += 1
        else:
            print(f"unknown argument {a}\n{__doc__}", file=sys.stderr)
            return 2
    with open(os.path.join(directory, "manifest.json")) as f:
        manifest = json.load(f)
    rows = []
    for name in sorted(manifest):
        if only and name not in only:
            continue
        ref = manifest[name]
        path = os.path.join(directory, name + ".cbf")
        row = {"instance": name, "reference": ref}
        if "riskcone" in solvers:
            wall, st, obj, nodes, notes, x = run_riskcone(binary, path, gap, time_limit)
            verdict = judge(st, obj, ref)
            if st in ("optimal", "almost_optimal") and x:
                # Every claimed optimum is checked on the file itself (1e-6 relative per
                # block, integers within 1e-6), by a reader that is not riskcone's.
                cones, integral = check_point(compare_solvers.parse_cbf(path), x)
                notes.append(f"point: cones {cones:.1e}, integrality {integral:.1e}")
                if cones > 1e-6 or integral > 1e-6:
                    verdict = "WRONG"
            row["riskcone"] = {"s": wall, "status": st, "objective": obj, "nodes": nodes,
                               "verdict": verdict, "notes": notes}
        others = [s for s in solvers if s in ("scip", "cplex")]
        if others:
            try:
                r = compare_solvers.compare(path, 1, gap, time_limit, set(others))
            except Exception as e:  # the independent reader refuses a cone it lacks
                r = {"notes": [f"compare_solvers: {e}"]}
            for s in others:
                st = norm_status(r.get(f"{s}_status"))
                obj = r.get(f"{s}_obj")
                row[s] = {"s": r.get(f"{s}_s"), "status": st, "objective": obj,
                          "nodes": r.get(f"{s}_nodes"), "verdict": judge(st, obj, ref),
                          "notes": [n for n in r.get("notes", []) if n.startswith(s)]}
        rows.append(row)
        if not as_json:
            cells = []
            for s in solvers:
                e = row.get(s, {})
                t = "n/a" if e.get("s") is None else f"{e['s']:.2f}"
                cells.append(f"{s} {e.get('verdict', '-'):>7} {t:>7} s")
            print(f"{name:<30} " + "  ".join(cells), flush=True)
    all_ok = [r for r in rows if all(r.get(s, {}).get("verdict") == "ok" for s in solvers)]
    summary = {}
    for s in solvers:
        summary[s] = {
            "ok": sum(1 for r in rows if r.get(s, {}).get("verdict") == "ok"),
            "wrong": [r["instance"] for r in rows if r.get(s, {}).get("verdict") == "WRONG"],
            "total_s_common": sum(r[s]["s"] for r in all_ok),
        }
    if as_json:
        print(json.dumps({"rows": rows, "summary": summary, "common": len(all_ok)}))
    else:
        print(f"\n{len(rows)} instances; {len(all_ok)} answered ok by every solver listed")
        for s in solvers:
            m = summary[s]
            print(f"{s:<9} ok {m['ok']:>3}   wrong {len(m['wrong'])} {m['wrong'] or ''}   "
                  f"total on the common ones {m['total_s_common']:.2f} s")
        if "riskcone" in solvers:
            for s in solvers:
                if s != "riskcone" and summary[s]["total_s_common"] > 0:
                    ratio = summary["riskcone"]["total_s_common"] / summary[s]["total_s_common"]
                    print(f"riskcone / {s} on the common ones: {ratio:.2f}")
    return 1 if "riskcone" in solvers and summary["riskcone"]["wrong"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
