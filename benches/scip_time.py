#!/usr/bin/env python3
"""Time SCIP (PyPI's pyscipopt, one thread) on a CBF file written by riskcone.

Usage: python3 benches/scip_time.py FILE.cbf [--gap REL] [--repeat K]

Builds the SCIP model with the CBF reader of tests/scip_cbf.py (independent of riskcone's
Rust reader), solves it K times to the relative gap (default 1e-4), and prints one JSON object:
{"status", "objective", "median_time_s", "times_s", "nodes"}. A benchmark tool only: riskcone
never depends on SCIP.
"""

import json
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from scip_cbf import build_model, parse_cbf  # noqa: E402


def main(argv):
    args = argv[1:]
    gap, repeat, path = 1e-4, 5, None
    i = 0
    while i < len(args):
        if args[i] == "--gap":
            gap = float(args[i + 1])
            i += 2
        elif args[i] == "--repeat":
            repeat = int(args[i + 1])
            i += 2
        else:
            path = args[i]
            i += 1
    if path is None:
        print(__doc__, file=sys.stderr)
        return 2
    data = parse_cbf(path)
    times, status, objective, nodes = [], None, None, None
    for _ in range(repeat):
        model = build_model(data)
        model.hideOutput()
        model.setParam("parallel/maxnthreads", 1)
        model.setParam("lp/threads", 1)
        model.setParam("limits/gap", gap)
        model.setParam("limits/time", 600.0)
        model.optimize()
        times.append(model.getSolvingTime())
        status = model.getStatus()
        objective = model.getObjVal() if status in ("optimal", "gaplimit") else None
        nodes = model.getNNodes()
    print(json.dumps({"status": status, "objective": objective,
                      "median_time_s": statistics.median(times), "times_s": times,
                      "nodes": nodes}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
