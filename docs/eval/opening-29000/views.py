"""How well the pass's opening finder reads a gate's opening, map by map, against the
simulator's truth (docs/eval/opening-29000/README.md says how the maps were dumped).

usage: views.py DIR   (DIR/runs/<run>/{arena.toml,telemetry.csv}, DIR/maps-<arena>-<net|oracle>/map-<t>-256x256.f32)

For each map captured in a pass (climb, wait, forward) from 1 m or more before the
gate's plane, both finders are applied: `main`, as main flew it before this change (the
first columns nearer than the memory's 2 m reach, metres from the map's own depth and
the memory's 1.2 rad field of view), and `shape`, this change's (posts by their
prominence over the interior, bearings through the camera's 0.96 rad view, the centre
from the gate's 1 m width and the distance expected, here the truth's).
A reimplementation in numpy of the Rust code, for reading dumped maps."""
import numpy as np, sys, glob, csv, re, math, bisect, os, statistics as st
W = 256; TAN = math.tan(0.9596 / 2); GW = 1.0; CUT = 1350.0 / 2.0

def gates(path):
    txt = open(path).read(); out = []
    for blk in txt.split('[[gates]]')[1:]:
        p = re.search(r'position_m = \[([-\d.e]+), ([-\d.e]+)\]', blk); y = re.search(r'yaw_rad = ([-\d.e]+)', blk)
        out.append((float(p.group(1)), float(p.group(2)), float(y.group(1))))
    return out

def tan_of(b): return (2 * b / W - 1) * TAN

def profile(m): return np.median(m[int(.35 * 256):int(.65 * 256), :], axis=0)

def shape(m):
    p = profile(m); base = np.median(p); mad = np.median(np.abs(p - base)); c = W // 2; out = {}
    for side, rng in (('l', list(range(c - 1, -1, -1))), ('r', list(range(c, W)))):
        prom = p[rng].max() - base; out[side] = None
        if not (prom > 6 * mad and prom > 0): continue
        level = base + 0.5 * prom
        if p[c] > level or p[c - 1] > level: continue
        k = next((i for i, u in enumerate(rng) if p[u] > level), None)
        if k is None: continue
        rest = rng[k:]
        if any(p[u] <= level for u in rest[:48]) or len(rest) <= 48:
            out[side] = tan_of(rng[k] + 1) if side == 'l' else tan_of(rng[k])
    return out

def main_finder(m):
    """main's opening_of before this change, as it flew: posts are the first columns over
    the 2 m cut, their depth the median of three columns' values in the map's metres, the
    field of view the memory's 1.2 rad; kept when 0.5-2 m wide."""
    p = profile(m); c = W // 2
    if p[c] > CUT or p[c - 1] > CUT: return None
    L = [u for u in range(c - 1, -1, -1) if p[u] > CUT]; R = [u for u in range(c, W) if p[u] > CUT]
    if not L or not R: return None
    l, r = L[0], R[0]
    zl = 1350.0 / np.median([v for v in p[max(0, l - 2):l + 1] if v > CUT])
    zr = 1350.0 / np.median([v for v in p[r:min(W, r + 3)] if v > CUT])
    t = math.tan(0.6)
    yl = zl * (2 * (l + 1) / W - 1) * t; yr = zr * (2 * r / W - 1) * t
    return ((yl + yr) / 2, 'both') if 0.5 <= yr - yl <= 2.0 else None

def centre(o, d):
    l, r = o['l'], o['r']
    if l is not None and r is not None:
        if r - l <= 0 or abs(GW / (r - l) / d - 1) > 0.25: return None, 'rejected'
        return GW * (l + r) / (2 * (r - l)), 'both'
    if l is not None: return d * l + GW / 2, 'one'
    if r is not None: return d * r - GW / 2, 'one'
    return None, 'none'

stats = {}
for run in sorted(glob.glob(sys.argv[1] + '/runs/*')):
    name = os.path.basename(run); arena = re.search(r'arena-\d+', name).group(0)
    src = 'network' if name.endswith('-net') else 'oracle'
    G = gates(run + '/arena.toml'); rows = list(csv.DictReader(open(run + '/telemetry.csv')))
    ts = [float(r['time_s']) for r in rows]
    for f in sorted(glob.glob(f"{sys.argv[1]}/maps-{arena}-{'net' if src == 'network' else 'oracle'}/*.f32")):
        t = float(re.search(r'map-([\d.]+)-', f).group(1)); r = rows[min(bisect.bisect_left(ts, t), len(rows) - 1)]
        if not r['gate'] or r['state'] not in ('pass-climb', 'pass-wait', 'pass-forward'): continue
        g = G[int(r['gate']) - 1]; x, y, yaw = float(r['truth_x_m']), float(r['truth_y_m']), float(r['truth_yaw_rad'])
        dx, dy = g[0] - x, g[1] - y
        right = -math.sin(yaw) * dx + math.cos(yaw) * dy; d = math.cos(yaw) * dx + math.sin(yaw) * dy
        if d < 1.0: continue
        m = np.fromfile(f, dtype='<f4').reshape(256, 256)
        for fname in ('main', 'shape'):
            c, kind = centre(shape(m), d) if fname == 'shape' else (main_finder(m) or (None, 'none'))
            s = stats.setdefault((src, fname), {'maps': 0, 'both': [], 'one': []}); s['maps'] += 1
            if c is not None: s[kind].append(abs(c - right))

print('| depth source | finder | maps | views, both posts | median, p90 error | views, one post | median, p90 error |')
print('|---|---|---|---|---|---|---|')
for (src, fname), s in sorted(stats.items()):
    def q(v):
        if not v: return '-'
        v = sorted(v); return f"{st.median(v) * 100:.1f}, {v[int(.9 * len(v))] * 100:.1f} cm"
    print(f"| {src} | {fname} | {s['maps']} | {len(s['both'])} | {q(s['both'])} | {len(s['one'])} | {q(s['one'])} |")
