#!/usr/bin/env python3
# Benchmark and cross-check tool only: riskcone never depends on SCIP or CPLEX. It times two
# independent mixed-integer SOCP solvers on the programs riskcone exports (CBF), for the speed
# comparison of docs/benchmarks.md (examples/bench_planners.rs --compare runs it).
"""Solve CBF files written by riskcone with SCIP and CPLEX, one thread each, and time them.

Usage: python3 benches/compare_solvers.py FILE.cbf... [--repeat N] [--gap REL] [--json]
                                          [--solvers scip,cplex] [--time-limit S] [--root]

Each file is read by the CBF reader of tests/scip_cbf.py (written from the format's
specification, independent of riskcone's Rust reader) and solved N times (default 5) by
- SCIP (PyPI's pyscipopt): parallel/maxnthreads 1, lp/threads 1, limits/gap REL;
- CPLEX (PyPI's cplex, the Community Edition): threads 1, mip.tolerances.mipgap REL,
  the cones as quadratic constraints in CPLEX's second-order cone form
  (sum u_k^2 <= u_0^2 with u_0 >= 0; rotated: sum u_k^2 <= u_0 u_1 with u_0, u_1 >= 0),
with REL = 1e-6 by default and all solver output off. Only the optimise call is timed (a
wall clock and the process's CPU time around `optimize()` / `solve()`), the model is built
anew for every repeat. On a machine shared with other work the CPU time is the fairer figure.

With --root each file is solved once per solver, to the end of its root node only, and the
bound there is printed instead of times: the root strengthening (presolve, probing, cuts) of
each solver, to set beside riskcone's root relaxation. CPLEX: mip.limits.nodes 0, the best
bound; SCIP: limits/nodes 1, the dual bound at the end of its first root (which includes what
its strong branching there proved; no restart). --repeat, --gap and --time-limit do not apply
(no time limit is set). With --json: {"file", "scip_root", "cplex_root", "notes"}, bounds in
the file's sense (constant term included).

Output: a table, or with --json one JSON list with an object per file:
  {"file", "scip_s", "scip_cpu_s", "scip_obj", "scip_status", "scip_nodes", "scip_times_s",
   "cplex_s", "cplex_cpu_s", "cplex_obj", "cplex_status", "cplex_nodes", "cplex_times_s",
   "notes"}
Times are medians in seconds (`_s` wall clock, `_cpu_s` CPU); objectives in the file's own sense (constant term included).
A solver that is not installed, or a file too big for the CPLEX Community Edition (1000
variables and 1000 constraints, counted after the cone variables are added), gives null
values and a note instead. Exit status 0 unless a file cannot be read.
"""

import json
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from scip_cbf import CbfError, build_model, parse_cbf  # noqa: E402

# Problem size limits of the CPLEX Community Edition (variables, linear plus quadratic
# constraints).
CPLEX_CE_LIMIT = 1000


def affine_rows(d):
    """Rows g_i = a_i x + b_i of the CON section, each as (indices, values, constant)."""
    rows = [([], [], d["b"].get(i, 0.0)) for i in range(d["m"])]
    for i, j, v in d["a"]:
        rows[i][0].append(j)
        rows[i][1].append(v)
    return rows


def cplex_size(d):
    """(variables, constraints) of the CPLEX model `build_cplex` makes from `d`."""
    n, m = d["n"], 0
    for cones in (d["con_cones"], d["var_cones"]):
        for name, dim in cones:
            if name in ("L+", "L-", "L="):
                m += dim
            elif name in ("Q", "QR"):
                # One auxiliary per entry (an equality row each) plus the cone row.
                n += dim
                m += dim + 1
    return n, m


def build_cplex(d):
    """A CPLEX model of the CBF data `d`; returns (model, objective constant)."""
    import cplex

    c = cplex.Cplex()
    for stream in ("log", "results", "warning", "error"):
        getattr(c, f"set_{stream}_stream")(None)
    n = d["n"]
    ints = set(d["ints"])
    inf = cplex.infinity
    c.variables.add(
        obj=[d["obj_a"].get(j, 0.0) for j in range(n)],
        lb=[-inf] * n,
        ub=[inf] * n,
        types=["I" if j in ints else "C" for j in range(n)],
    )
    if d["sense"] == "MAX":
        c.objective.set_sense(c.objective.sense.maximize)
    else:
        c.objective.set_sense(c.objective.sense.minimize)

    lin, senses, rhs = [], [], []
    cones = []  # (name, [(indices, values, constant)])

    def add_block(name, exprs):
        if name == "F":
            return
        if name in ("L+", "L-", "L="):
            for ind, val, const in exprs:
                lin.append(cplex.SparsePair(ind=list(ind), val=list(val)))
                senses.append({"L+": "G", "L-": "L", "L=": "E"}[name])
                rhs.append(-const)
            return
        cones.append((name, exprs))

    start = 0
    for name, dim in d["var_cones"]:
        add_block(name, [([j], [1.0], 0.0) for j in range(start, start + dim)])
        start += dim
    rows = affine_rows(d)
    start = 0
    for name, dim in d["con_cones"]:
        add_block(name, rows[start : start + dim])
        start += dim

    # Cones on auxiliary variables u = expressions, the form CPLEX recognises as a
    # second-order cone: the heads bounded below by 0.
    quad = []
    for name, exprs in cones:
        heads = 1 if name == "Q" else 2
        base = c.variables.get_num()
        c.variables.add(
            lb=[0.0 if k < heads else -inf for k in range(len(exprs))],
            ub=[inf] * len(exprs),
        )
        for k, (ind, val, const) in enumerate(exprs):
            lin.append(cplex.SparsePair(ind=list(ind) + [base + k], val=list(val) + [-1.0]))
            senses.append("E")
            rhs.append(-const)
        tail = list(range(base + heads, base + len(exprs)))
        if not tail:
            continue
        i1, i2, v = tail[:], tail[:], [1.0] * len(tail)
        if name == "Q":
            i1, i2, v = i1 + [base], i2 + [base], v + [-1.0]
        else:
            # CBF's QR: 2 u0 u1 >= sum u_k^2.
            i1, i2, v = i1 + [base], i2 + [base + 1], v + [-2.0]
        quad.append(cplex.SparseTriple(ind1=i1, ind2=i2, val=v))
    if lin:
        c.linear_constraints.add(lin_expr=lin, senses="".join(senses), rhs=rhs)
    for q in quad:
        c.quadratic_constraints.add(quad_expr=q, sense="L", rhs=0.0)
    return c, d["obj_b"]


def solve_cplex(d, gap, time_limit):
    """One timed CPLEX solve: ((wall s, CPU s), objective or None, status text, nodes)."""
    c, constant = build_cplex(d)
    c.parameters.threads.set(1)
    c.parameters.mip.tolerances.mipgap.set(gap)
    c.parameters.timelimit.set(time_limit)
    start, cpu = time.perf_counter(), time.process_time()
    c.solve()
    elapsed = (time.perf_counter() - start, time.process_time() - cpu)
    status = c.solution.get_status_string()
    try:
        objective = c.solution.get_objective_value() + constant
    except Exception:  # no solution (infeasible, time limit without incumbent)
        objective = None
    try:
        nodes = c.solution.progress.get_num_nodes_processed()
    except Exception:
        nodes = None
    return elapsed, objective, status, nodes


def solve_scip(d, gap, time_limit):
    """One timed SCIP solve: ((wall s, CPU s), objective or None, status text, nodes)."""
    model = build_model(d)
    model.hideOutput()
    model.setParam("parallel/maxnthreads", 1)
    model.setParam("lp/threads", 1)
    model.setParam("limits/gap", gap)
    model.setParam("limits/time", time_limit)
    start, cpu = time.perf_counter(), time.process_time()
    model.optimize()
    elapsed = (time.perf_counter() - start, time.process_time() - cpu)
    status = model.getStatus()
    objective = model.getObjVal() if model.getNSols() > 0 else None
    return elapsed, objective, status, model.getNNodes()


# Magnitudes from which SCIP (1e20) and CPLEX (1e75, 1e20 for its bounds) mean infinity.
SOLVER_INFINITY = 1e20


def root_cplex(d):
    """CPLEX's bound at the end of its root node (presolve, probing, cuts; no branching)."""
    c, constant = build_cplex(d)
    c.parameters.threads.set(1)
    c.parameters.mip.limits.nodes.set(0)
    c.solve()
    return c.solution.MIP.get_best_objective() + constant


def root_scip(d):
    """SCIP's dual bound after its root node."""
    model = build_model(d)
    model.hideOutput()
    model.setParam("parallel/maxnthreads", 1)
    model.setParam("lp/threads", 1)
    model.setParam("limits/nodes", 1)
    model.optimize()
    return model.getDualbound()


def roots(path, solvers):
    """Each solver's root bound on one file (None with a note where it cannot run)."""
    d = parse_cbf(path)
    result = {"file": path, "scip_root": None, "cplex_root": None, "notes": []}
    for label, module, run in (("scip", "pyscipopt", root_scip), ("cplex", "cplex", root_cplex)):
        if label not in solvers:
            continue
        if not available(module):
            result["notes"].append(f"{label}: {module} is not installed")
            continue
        if label == "cplex":
            n, m = cplex_size(d)
            if n > CPLEX_CE_LIMIT or m > CPLEX_CE_LIMIT:
                result["notes"].append(f"cplex: skipped, {n} variables and {m} constraints")
                continue
        try:
            bound = run(d)
        except Exception as e:  # no bound (infeasible at the root, size limit)
            result["notes"].append(f"{label}: {e}")
            continue
        # Both solvers report an infeasible or unbounded root by their infinity (1e20, 1e75).
        if math.isfinite(bound) and abs(bound) < SOLVER_INFINITY:
            result[f"{label}_root"] = bound
        else:
            result["notes"].append(f"{label}: no finite root bound ({bound:g}): infeasible or "
                                   "unbounded at the root")
    return result


def available(module):
    try:
        __import__(module)
        return True
    except ImportError:
        return False


def run_solver(label, solve, d, repeat, gap, time_limit, result, notes):
    times, cpus, objective, status, nodes = [], [], None, None, None
    for _ in range(repeat):
        try:
            t, objective, status, nodes = solve(d, gap, time_limit)
        except Exception as e:  # e.g. CPLEX error 1016: Community Edition size limit
            notes.append(f"{label}: {e}")
            times = []
            break
        times.append(t[0])
        cpus.append(t[1])
    result[f"{label}_s"] = statistics.median(times) if times else None
    result[f"{label}_cpu_s"] = statistics.median(cpus) if times else None
    result[f"{label}_obj"] = objective if times else None
    result[f"{label}_status"] = status if times else None
    result[f"{label}_nodes"] = nodes if times else None
    result[f"{label}_times_s"] = times


def compare(path, repeat, gap, time_limit, solvers):
    d = parse_cbf(path)
    result = {"file": path, "notes": []}
    notes = result["notes"]
    if "scip" in solvers:
        if available("pyscipopt"):
            run_solver("scip", solve_scip, d, repeat, gap, time_limit, result, notes)
        else:
            notes.append("scip: pyscipopt is not installed (pip install pyscipopt)")
    if "cplex" in solvers:
        n, m = cplex_size(d)
        if not available("cplex"):
            notes.append("cplex: not installed (pip install cplex)")
        elif n > CPLEX_CE_LIMIT or m > CPLEX_CE_LIMIT:
            notes.append(
                f"cplex: skipped, {n} variables and {m} constraints exceed the Community "
                f"Edition's limit of {CPLEX_CE_LIMIT}"
            )
        else:
            run_solver("cplex", solve_cplex, d, repeat, gap, time_limit, result, notes)
    for label in ("scip", "cplex"):
        for key in ("s", "cpu_s", "obj", "status", "nodes"):
            result.setdefault(f"{label}_{key}", None)
        result.setdefault(f"{label}_times_s", [])
    return result


def fmt_ms(s):
    return "n/a" if s is None else f"{s * 1e3:.1f}"


def fmt_obj(v):
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.9g}"


def main(argv):
    args = argv[1:]
    repeat, gap, as_json, time_limit, root = 5, 1e-6, False, 600.0, False
    solvers = {"scip", "cplex"}
    files = []
    i = 0
    try:
        while i < len(args):
            a = args[i]
            if a == "--repeat":
                repeat = int(args[i + 1])
                i += 2
            elif a == "--gap":
                gap = float(args[i + 1])
                i += 2
            elif a == "--time-limit":
                time_limit = float(args[i + 1])
                i += 2
            elif a == "--solvers":
                solvers = set(args[i + 1].split(","))
                i += 2
            elif a == "--json":
                as_json = True
                i += 1
            elif a == "--root":
                root = True
                i += 1
            elif a.startswith("--"):
                raise ValueError(f"unknown option {a}")
            else:
                files.append(a)
                i += 1
        if not files or repeat < 1 or not solvers <= {"scip", "cplex"}:
            raise ValueError("need at least one file, --repeat >= 1, solvers scip,cplex")
    except (ValueError, IndexError) as e:
        print(f"{e}\n{__doc__}", file=sys.stderr)
        return 2
    results = []
    for path in files:
        try:
            if root:
                results.append(roots(path, solvers))
            else:
                results.append(compare(path, repeat, gap, time_limit, solvers))
        except (CbfError, ValueError, OSError) as e:
            print(f"cannot read {path}: {e}", file=sys.stderr)
            return 2
    if as_json:
        print(json.dumps(results))
        return 0
    if root:
        print(f"{'file':<32} {'SCIP root bound':>16} {'CPLEX root bound':>17}")
        for r in results:
            print(f"{os.path.basename(r['file']):<32} {fmt_obj(r['scip_root']):>16} "
                  f"{fmt_obj(r['cplex_root']):>17}")
            for note in r["notes"]:
                print(f"  note: {note}")
        return 0
    print(f"{'file':<32} {'SCIP ms':>9} {'(CPU)':>9} {'SCIP objective':>16} {'CPLEX ms':>9} "
          f"{'(CPU)':>9} {'CPLEX objective':>16}")
    for r in results:
        print(f"{os.path.basename(r['file']):<32} {fmt_ms(r['scip_s']):>9} "
              f"{fmt_ms(r['scip_cpu_s']):>9} {fmt_obj(r['scip_obj']):>16} "
              f"{fmt_ms(r['cplex_s']):>9} {fmt_ms(r['cplex_cpu_s']):>9} "
              f"{fmt_obj(r['cplex_obj']):>16}")
        for note in r["notes"]:
            print(f"  note: {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
