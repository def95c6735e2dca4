#!/usr/bin/env python3
"""A/B of two voxflow binaries' isosurface extraction, requests alternated one by one.

    python3 benches/ab_serve.py OLD_BIN NEW_BIN N REQUEST... [--rounds R]
        [--volume FILE | --field marschner_lobb --size 512]

Each binary runs `voxflow bench isosurface` in serve mode (VOXFLOW_BENCH_SERVE, see
modules/surface/bench.rs): the volume is loaded once, then every REQUEST (`ISO THREADS`, or
`ISO pair` for two one-thread extractions at once) is answered by one extraction. A request
goes to both servers back to back, in turns (old first, then new first), N times per round;
each round starts a fresh pair of servers, in turns which one first: with a 512 MB field the
server started second was 3.5–8 % faster in one VM here (an A/A run gave 0.965), so a single
round is biased.

Prints, per request, the median of the pairwise new/old ratios (quartiles) and each side's
median ms; the triangle and vertex counts must agree. Where `ISO 1` and `ISO 2` are both
asked, also two over one for each binary, and with `ISO pair` the most two threads could give
(twice one run over two at once: the ceiling)."""
import argparse
import statistics as st

from voxflow_serve import Server  # beside this script

ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ap.add_argument("old")
ap.add_argument("new")
ap.add_argument("n", type=int, help="alternated pairs per request and round")
ap.add_argument("requests", nargs="+", help="'ISO THREADS' or 'ISO pair'")
ap.add_argument("--rounds", type=int, default=2, help="fresh server pairs, started in turns")
ap.add_argument("--volume", help="a volume file (else the analytic field)")
ap.add_argument("--field", default="marschner_lobb")
ap.add_argument("--size", type=int, default=512)
args = ap.parse_args()


def quartiles(xs):
    xs = sorted(xs)
    return xs[len(xs) // 4], st.median(xs), xs[(3 * len(xs)) // 4]


ms = {(w, r): [] for w in ("old", "new") for r in args.requests}
counts = {}
for rnd in range(args.rounds):
    order = ["old", "new"] if rnd % 2 == 0 else ["new", "old"]
    where = dict(volume=args.volume) if args.volume else dict(field=args.field, size=args.size)
    servers = {w: Server(getattr(args, w), **where) for w in order}
    for r in args.requests:  # warm up: the first extractions build tables and buffers
        for w in order:
            servers[w].once(*r.split())
            servers[w].once(*r.split())
    for i in range(args.n):
        for r in args.requests:
            for w in (order if i % 2 == 0 else order[::-1]):
                t, _, tris, verts = servers[w].once(*r.split())
                ms[(w, r)].append(t)
                counts.setdefault((w, r), set()).add((tris, verts))
    for s in servers.values():
        s.close()

for r in args.requests:
    lo, m, hi = quartiles([a / b for a, b in zip(ms[("new", r)], ms[("old", r)])])
    same = "same counts" if counts[("old", r)] == counts[("new", r)] else \
        f"COUNTS DIFFER: old {counts[('old', r)]}, new {counts[('new', r)]}"
    print(f"{r:>10}: new/old {m:.3f} ({lo:.3f}–{hi:.3f}), old {st.median(ms[('old', r)]):.2f} ms, "
          f"new {st.median(ms[('new', r)]):.2f} ms, {same}")
for iso in sorted({r.split()[0] for r in args.requests}):
    one, two, pair = f"{iso} 1", f"{iso} 2", f"{iso} pair"
    for w in ("old", "new"):
        if (w, one) in ms and (w, two) in ms:
            line = f"iso {iso} {w}: two over one {st.median(a / b for a, b in zip(ms[(w, one)], ms[(w, two)])):.3f}"
            if (w, pair) in ms:
                ceil = st.median(2 * a / b for a, b in zip(ms[(w, one)], ms[(w, pair)]))
                line += f", ceiling {ceil:.3f}"
            print(line)
