#!/usr/bin/python3
"""K*'s certified intervals (design.json: combined) wider than 5 % in a stress run's outputs.

usage: /usr/bin/python3 scripts/stress_gaps.py [CCS_STRESS_DIR]   (default /tmp/ccs_stress)
Each row: the case, the spec, its measure and domain, the gap upper / attained, the values, the
LP bound and the threshold; "LPproves" marks a spec not met whose attained value and LP bound
are both within the threshold (an interval too wide to decide).
"""
import os
import json, glob, sys, collections
rows = []
root = sys.argv[1] if len(sys.argv) > 1 else '/tmp/ccs_stress'
for path in sorted(glob.glob(os.path.join(root, 'cases*/*/out_*/design.json'))):
    d = json.load(open(path)); c = d.get('combined')
    if not c: continue
    sampled = d['domain'] == 'sampled'
    col, low, mcol = ('sampled', 'sampled_lower', 'sampled_meets') if sampled else ('exact', 'exact_lower', 'meets')
    mx = {s['name']: (s['max'], s['measure']) for s in d['specs']}
    for k, (m, meas) in mx.items():
        v, lo, b, mt = c[col].get(k), c[low].get(k), c['bound'].get(k), c[mcol].get(k)
        if v is None or lo is None or lo <= 0: continue
        gap = v / lo
        flip = (not mt) and lo <= m and b is not None and b <= m * (1 + 1e-9)
        flip2 = (not mt) and lo <= m
        if gap > 1.05 or flip:
            rows.append((path, k, meas, d['domain'], gap, v, lo, b, m, mt, flip, flip2))
    # samples
    for s in d['samples']:
        pass
for r in sorted(rows, key=lambda r: -r[4]):
    print('%-40s %-18s %-13s %-10s gap %8.3g upper %.4g lower %.4g bound %s max %.4g meets %s LPproves %s' % (r[0][:40], r[1], r[2], r[3], r[4], r[5], r[6], '%.4g' % r[7] if r[7] is not None else None, r[8], r[9], r[10]))
print(len(rows), 'rows;', collections.Counter((r[2], r[3]) for r in rows))
