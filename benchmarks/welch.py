"""The two-sample comparison the A/B benchmarks print (time-step rules, REFD schedules).

A different step or schedule sends a granular packing down another path (chaos), so the two runs of
one seed are two samples, not a pair: diff = mean(b) - mean(a) +/- its standard error (Welch),
spread = the seed-to-seed standard deviation under either variant (pooled), z = diff / se.
"""
import numpy as np


def print_comparison(rows: dict, a: str, b: str, keys, width: int = 14, counts: bool = False) -> None:
    """One line per key of ``rows[a]`` against ``rows[b]`` (lists of dicts, one per seed)."""
    for k in keys:
        x = np.array([r[k] for r in rows[a]], float)
        y = np.array([r[k] for r in rows[b]], float)
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        if x.size < 2 or y.size < 2:
            print(f"  {k:{width}s} too few finite values ({a} {x.size}, {b} {y.size})")
            continue
        d = y.mean() - x.mean()
        se = np.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
        spread = np.sqrt(0.5 * (x.var(ddof=1) + y.var(ddof=1)))
        na, nb = (f" (n={x.size:2d})", f" (n={y.size:2d})") if counts else ("", "")
        print(f"  {k:{width}s} {a} {x.mean():10.4g}{na}  {b} {y.mean():10.4g}{nb}  diff {d:+10.3g} +/- {se:8.2g}  "
              f"spread {spread:9.3g}  z {d / se if se > 0 else float('nan'):+.2f}")
