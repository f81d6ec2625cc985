#!/usr/bin/env python3
"""Benchmark ``twin.physics.catenary`` against MoorPy and pycatenary (speed and agreement).

Usage::

    python -m bench.bench_catenary                  # defaults below, about 20-40 s
    python -m bench.bench_catenary --n 200000 --n-peer 500 --json /tmp/bench.json

What is measured
----------------
* ``solve`` throughput (evaluations/s), vectorised, in this single Python process, on ``--n``
  random cases over the flying space: ``dx``, ``dy`` uniform in [0.5, 60] m, ``L`` from
  1.0001x to 1.6x the taut length with the excess ``L/taut - 1`` log-uniform (so near-taut
  tethers, the hard end, are well represented). One warm-up call, then best of ``--repeats``.
  The same for ``slack_length``, ``min_tension_length`` and ``robust_length(dx, dy, 0.05)`` on
  the 120 x 120 grid dx, dy = 0.5, 1.0, ..., 60 m. Elementwise numpy does not use threads,
  so this is one core; BLAS/OpenMP environment variables are left as they are (recorded in
  the JSON).
* MoorPy ``catenary()`` and pycatenary ``CatenaryRigid`` (scalar Python) on the first
  ``--n-peer`` of those cases, each call timed on its own, and their end tensions compared
  with ours. Our own ``solve`` called once per case with Python floats is timed too, for a
  like-for-like (scalar call) ratio.
* With mpmath installed, a 40-digit truth on ``--n-ref`` of the cases and on the worst
  disagreement of each peer tells who is off.

Conventions (ours: A = winch, the lower end; B = UAV; dy = height of B over A > 0 here)
-----------------------------------------------------------------------------------------
* MoorPy ``catenary(XF, ZF, L, EA, W, CB, ...)``: end A is the anchor (lower end), end B the
  fairlead, XF/ZF the horizontal/vertical (positive up) offset of B from A. So our A -> its
  A, our B -> its B, XF = dx, ZF = dy (> 0, so MoorPy never swaps the ends internally). It
  returns the forces the line exerts on its ends, positive x from A to B, positive z up:
  ``(FxA, FzA, FxB, FzB)`` = ``(H, V_A, -H, -V_B)`` in our notation (V along the A -> B
  tangent, V_A < 0 when the tether dips below A). Rigid tether: EA = 1e15 N (stretch
  ~T/EA ~ 1e-13, below double rounding of anything compared). No seabed: ``CB < 0`` means
  "no seabed contact, seabed ``-CB`` m below end A"; with CB = -1e4 every iterate is
  ProfileType 1 (fully suspended) and the slack/U-shape branches are unreachable for our
  lengths (< 140 m). W = lam*g is the weight per metre (no buoyancy in air). MoorPy's own
  default Tol (1e-6 m, an absolute closure error) is kept: it is what a user gets.
* pycatenary ``CatenaryRigid(L, w, floor=False).compute_solution(d, h)``: line from the
  anchor (start) to the fairlead (end), d = dx, h = dy, no floor. ``get_force_beginning_of_line``
  gives ``[H, V_A]`` and ``get_force_end_of_line`` ``[-H, -V_B]`` (same sign convention as
  MoorPy's). Its default tolerance (1e-10 on ``a``) is kept.

MoorPy calls ``breakpoint()`` on some failures; PYTHONBREAKPOINT=0 (set below, before any
peer is imported) turns those into no-ops so that the following ``raise`` is caught here.
pycatenary calls ``np.seterr(over="ignore")`` at import, so the peers are imported only
after our own timings.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import statistics
import sys
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

# MoorPy may call breakpoint() before raising CatenaryError: make that a no-op. The default
# sys.breakpointhook reads this variable at every call. Nothing else in the environment is
# touched (no OPENBLAS/OMP/MKL thread variables).
os.environ["PYTHONBREAKPOINT"] = "0"

import numpy as np
from rich.console import Console
from rich.table import Table

from twin.physics import catenary as cat

LAM = cat.LAMBDA_KG_M
G = cat.G
W = LAM * G  # N/m, the same float our solve forms internally
EA_RIGID = 1e15  # N, MoorPy stand-in for a rigid tether
MOORPY_CB = -1.0e4  # m: negative CB = no seabed contact, seabed 10 km below end A

SPACE_MIN, SPACE_MAX = 0.5, 60.0  # m, dx and dy
EXCESS_MIN, EXCESS_MAX = 1e-4, 0.6  # L / taut - 1
GRID = 0.5 * np.arange(1, 121)  # 0.5 ... 60 m, 120 points
ROBUST_LIMIT = 0.05
THRESHOLDS = (1e-9, 1e-6, 1e-3)  # relative-difference bins reported per peer
EXCESS_BINS = ((1e-4, 1e-3), (1e-3, 1e-2), (1e-2, 1e-1), (1e-1, 0.6 + 1e-12))

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


# --- cases and timing ----------------------------------------------------------------------


def make_cases(n: int, seed: int) -> dict[str, np.ndarray]:
    """Random tethers over the flying space (see module doc)."""
    # One row of three uniforms per case: case i does not depend on n, so the peer subset
    # (the first --n-peer cases) is the same whatever --n is.
    u = np.random.default_rng(seed).random((n, 3))
    dx = SPACE_MIN + (SPACE_MAX - SPACE_MIN) * u[:, 0]
    dy = SPACE_MIN + (SPACE_MAX - SPACE_MIN) * u[:, 1]
    excess = np.exp(np.log(EXCESS_MIN) + np.log(EXCESS_MAX / EXCESS_MIN) * u[:, 2])
    return {"dx": dx, "dy": dy, "length": np.hypot(dx, dy) * (1.0 + excess), "excess": excess}


def best_time(fn, repeats: int) -> tuple[float, float]:
    """(best, median) wall time of ``fn()`` over ``repeats`` runs, after one warm-up run."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


@dataclass
class Speed:
    name: str
    what: str
    n: int
    seconds: float  # best (vectorised) or total over all calls (scalar)
    median_call_us: float | None = None  # scalar loops: median of the per-call times

    @property
    def evals_per_s(self) -> float:
        return self.n / self.seconds

    @property
    def us_per_eval(self) -> float:
        return 1e6 * self.seconds / self.n


def scalar_speed(name: str, what: str, call_s: np.ndarray) -> Speed:
    """Speed of the best of several timed passes (rows of ``call_s``, seconds per call)."""
    best = int(np.argmin(call_s.sum(axis=1)))
    row = call_s[best]
    return Speed(name, what, row.size, float(row.sum()), 1e6 * float(np.median(row)))


# --- peers -------------------------------------------------------------------------------


@dataclass
class PeerRun:
    name: str
    t_a: np.ndarray
    t_b: np.ndarray
    h: np.ndarray
    v_a: np.ndarray
    v_b: np.ndarray
    call_s: np.ndarray
    failures: list[dict] = field(default_factory=list)
    notes: Counter = field(default_factory=Counter)  # warnings, profile types, printed output
    examples: dict = field(default_factory=dict)  # note -> first case it happened on
    where: dict = field(default_factory=dict)  # note -> indices of the cases (not ProfileType 1)

    def note(self, what: str, i: int, x: float, y: float, ln: float) -> None:
        self.notes[what] += 1
        self.examples.setdefault(what, _failure(i, x, y, ln, what))
        if what != "ProfileType 1":
            self.where.setdefault(what, []).append(i)


def _peer_arrays(n: int) -> list[np.ndarray]:
    return [np.full(n, np.nan) for _ in range(5)]


def run_moorpy(dx: np.ndarray, dy: np.ndarray, length: np.ndarray, repeats: int) -> PeerRun:
    from moorpy.Catenary import catenary

    n = len(dx)
    t_a, t_b, h, v_a, v_b = _peer_arrays(n)
    run = PeerRun("MoorPy", t_a, t_b, h, v_a, v_b, np.zeros((repeats, n)))
    for i in range(min(n, 20)):  # warm-up, untimed
        with contextlib.suppress(Exception), contextlib.redirect_stdout(io.StringIO()):
            catenary(float(dx[i]), float(dy[i]), float(length[i]), EA_RIGID, W, CB=MOORPY_CB)
    for rep, i in ((rep, i) for rep in range(repeats) for i in range(n)):
        x, y, ln = float(dx[i]), float(dy[i]), float(length[i])
        out = io.StringIO()
        with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out):
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            try:
                fxa, fza, fxb, fzb, info = catenary(x, y, ln, EA_RIGID, W, CB=MOORPY_CB)
                err = None
            except Exception as exc:  # CatenaryError and whatever else a failing solve raises
                err = exc
            run.call_s[rep, i] = time.perf_counter() - t0
        if rep:  # later passes only time; results are deterministic
            continue
        for w in caught:
            run.note(f"warning: {w.category.__name__}: {str(w.message)[:80]}", i, x, y, ln)
        if out.getvalue():
            run.note(f"printed: {out.getvalue().strip()[:80]}", i, x, y, ln)
        if err is not None:
            run.failures.append(_failure(i, x, y, ln, f"{type(err).__name__}: {err}"[:300]))
            continue
        run.note(f"ProfileType {info.get('ProfileType')}", i, x, y, ln)
        # End A (anchor) = our A: (FxA, FzA) = (H, V_A). End B (fairlead) = our B:
        # (FxB, FzB) = (-H, -V_B), the pull of the line on the fairlead.
        h[i], v_a[i], v_b[i] = fxa, fza, -fzb
        t_a[i], t_b[i] = np.hypot(fxa, fza), np.hypot(fxb, fzb)
    return run


def run_pycatenary(dx: np.ndarray, dy: np.ndarray, length: np.ndarray, repeats: int) -> PeerRun:
    from pycatenary import CatenaryRigid

    def once(x: float, y: float, ln: float) -> tuple[np.ndarray, np.ndarray, float]:
        line = CatenaryRigid(L=ln, w=W, floor=False)  # anchor (start) = our A
        line.compute_solution(d=x, h=y)
        return line.get_force_beginning_of_line(), line.get_force_end_of_line(), line.a

    n = len(dx)
    t_a, t_b, h, v_a, v_b = _peer_arrays(n)
    run = PeerRun("pycatenary", t_a, t_b, h, v_a, v_b, np.zeros((repeats, n)))
    for i in range(min(n, 20)):  # warm-up, untimed
        with contextlib.suppress(Exception), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            once(float(dx[i]), float(dy[i]), float(length[i]))
    for rep, i in ((rep, i) for rep in range(repeats) for i in range(n)):
        x, y, ln = float(dx[i]), float(dy[i]), float(length[i])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            try:
                fa, fb, _a = once(x, y, ln)
                err = None
            except Exception as exc:  # RuntimeError on non-convergence, and anything else
                err = exc
            run.call_s[rep, i] = time.perf_counter() - t0
        if rep:  # later passes only time; results are deterministic
            continue
        for w in caught:
            run.note(f"warning: {w.category.__name__}: {str(w.message)[:80]}", i, x, y, ln)
        if err is not None:
            run.failures.append(_failure(i, x, y, ln, f"{type(err).__name__}: {err}"[:300]))
            continue
        # Start of line (anchor) = our A: [H, V_A]; end (fairlead) = our B: [-H, -V_B].
        h[i], v_a[i], v_b[i] = fa[0], fa[1], -fb[1]
        t_a[i], t_b[i] = np.hypot(*fa), np.hypot(*fb)
    return run


def _failure(i: int, x: float, y: float, ln: float, what: str) -> dict:
    return {
        "index": i,
        "dx": x,
        "dy": y,
        "length": ln,
        "excess": ln / float(np.hypot(x, y)) - 1.0,
        "what": what,
    }


# --- agreement ---------------------------------------------------------------------------


def agreement(run: PeerRun, ours: cat.CatenaryState, rtol: float) -> dict:
    """Relative differences peer vs ours; V relative to the tension at that end."""
    ref = {
        "T_A": (run.t_a, ours.tension_a, ours.tension_a),
        "T_B": (run.t_b, ours.tension_b, ours.tension_b),
        "H": (run.h, ours.horizontal_tension, ours.horizontal_tension),
        "V_A": (run.v_a, ours.vertical_a, ours.tension_a),
        "V_B": (run.v_b, ours.vertical_b, ours.tension_b),
    }
    ok = np.isfinite(run.t_a) & np.isfinite(run.t_b) & np.isfinite(run.h)
    result: dict = {"n": len(run.t_a), "n_ok": int(ok.sum())}
    worst = np.zeros(len(run.t_a))
    for key, (peer, mine, scale) in ref.items():
        rel = np.abs(peer - mine) / np.abs(scale)
        r = rel[ok]
        if key in ("T_A", "T_B", "H"):
            worst = np.maximum(worst, np.where(ok, rel, 0.0))
        result[key] = {
            "max": float(r.max()) if r.size else None,
            "median": float(np.median(r)) if r.size else None,
            "argmax": int(np.flatnonzero(ok)[np.argmax(r)]) if r.size else None,
            **{f"n_over_{t:g}": int((r > t).sum()) for t in THRESHOLDS},
        }
    result["rtol"] = rtol
    bad = np.flatnonzero(ok & (worst > rtol))
    result["n_disagree"] = len(bad)
    result["disagree_excess_max"] = (
        float(np.max(ours.length[bad] / np.hypot(ours.dx[bad], ours.dy[bad]) - 1.0))
        if len(bad)
        else None
    )
    result["worst_index"] = int(np.argmax(worst)) if ok.any() else None
    # Where the differences are: by decade of the slack excess L / taut - 1.
    excess = ours.length / np.hypot(ours.dx, ours.dy) - 1.0
    result["by_excess"] = []
    for lo, hi in EXCESS_BINS:
        sel = ok & (excess >= lo) & (excess < hi)
        result["by_excess"].append(
            {
                "excess_from": lo,
                "excess_to": hi,
                "n": int(sel.sum()),
                "max": float(worst[sel].max()) if sel.any() else None,
                "median": float(np.median(worst[sel])) if sel.any() else None,
                "n_disagree": int((worst[sel] > rtol).sum()),
            }
        )
    return result


def case_values(i: int, ours: cat.CatenaryState, run: PeerRun) -> dict:
    def pick(t_a, t_b, h, v_a, v_b):
        return {
            k: float(v[i])
            for k, v in zip(("T_A", "T_B", "H", "V_A", "V_B"), (t_a, t_b, h, v_a, v_b), strict=True)
        }

    x, y, ln = float(ours.dx[i]), float(ours.dy[i]), float(ours.length[i])
    return {
        "index": int(i),
        "dx": x,
        "dy": y,
        "length": ln,
        "excess": ln / float(np.hypot(x, y)) - 1.0,
        "ours": pick(
            ours.tension_a,
            ours.tension_b,
            ours.horizontal_tension,
            ours.vertical_a,
            ours.vertical_b,
        ),
        run.name: pick(run.t_a, run.t_b, run.h, run.v_a, run.v_b),
    }


# --- high-precision referee --------------------------------------------------------------


def mp_truth(x: float, y: float, ln: float, u0: float) -> dict[str, float] | None:
    """40-digit T_A, T_B, H, V_A, V_B of the rigid catenary (None without mpmath)."""
    try:
        import mpmath as mp
    except ImportError:
        return None
    with mp.workdps(40):
        dx, dy, length, wg = mp.mpf(x), mp.mpf(y), mp.mpf(ln), mp.mpf(W)
        rho = mp.sqrt(length**2 - dy**2) / dx  # sinh(u)/u = rho, u = dx / 2a
        u = mp.findroot(lambda u: mp.log(mp.sinh(u) / u) - mp.log(rho), mp.mpf(u0))
        h = wg * dx / (2 * u)
        w = mp.atanh(dy / length)
        return {
            "T_A": float(wg / 2 * (length * mp.coth(u) - dy)),
            "T_B": float(wg / 2 * (length * mp.coth(u) + dy)),
            "H": float(h),
            "V_A": float(h * mp.sinh(w - u)),
            "V_B": float(h * mp.sinh(w + u)),
        }


def referee(idx: np.ndarray, ours: cat.CatenaryState, runs: list[PeerRun]) -> dict | None:
    """Max relative error vs the mpmath truth for ours and each peer on cases ``idx``."""
    errs: dict[str, dict[str, list[float]]] = {
        who: {k: [] for k in ("T_A", "T_B", "H")} for who in ["ours", *(r.name for r in runs)]
    }
    for i in idx:
        u0 = float(ours.dx[i] / (2.0 * ours.a[i]))
        ref = mp_truth(float(ours.dx[i]), float(ours.dy[i]), float(ours.length[i]), u0)
        if ref is None:
            return None
        vals = {"ours": (ours.tension_a[i], ours.tension_b[i], ours.horizontal_tension[i])}
        for r in runs:
            vals[r.name] = (r.t_a[i], r.t_b[i], r.h[i])
        for who, (ta, tb, hh) in vals.items():
            for k, v in zip(("T_A", "T_B", "H"), (ta, tb, hh), strict=True):
                if np.isfinite(v):
                    errs[who][k].append(abs(float(v) - ref[k]) / abs(ref[k]))
    return {
        who: {
            k: {"max": max(v) if v else None, "median": statistics.median(v) if v else None}
            for k, v in d.items()
        }
        for who, d in errs.items()
    }


# --- output ------------------------------------------------------------------------------


def _g(v: float | None, fmt: str = ".2e") -> str:
    return "-" if v is None else format(v, fmt)


def version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=1_000_000, help="random cases for vectorised solve")
    p.add_argument("--n-peer", type=int, default=2000, help="cases run through the peers")
    p.add_argument(
        "--n-ref",
        type=int,
        default=2000,
        help="of the peer cases, how many to check against mpmath (0: none)",
    )
    p.add_argument("--repeats", type=int, default=7, help="best of this many timed runs")
    p.add_argument("--grid-repeats", type=int, default=3, help="repeats for the grid functions")
    p.add_argument(
        "--peer-repeats",
        type=int,
        default=3,
        help="timed passes of the scalar loops (best pass reported)",
    )
    p.add_argument("--seed", type=int, default=20240611)
    p.add_argument(
        "--rtol",
        type=float,
        default=1e-6,
        help="a peer case 'disagrees' if T_A, T_B or H differ by more than this",
    )
    p.add_argument("--json", type=Path, help="write the results here")
    args = p.parse_args(argv)
    # Piped output would be cut to 80 columns; the tables need about 120.
    console = Console() if sys.stdout.isatty() else Console(width=132)
    t_start = time.perf_counter()

    # 1. ours, vectorised ------------------------------------------------------------------
    cases = make_cases(max(args.n, args.n_peer), args.seed)
    dx, dy, length = (cases[k][: args.n] for k in ("dx", "dy", "length"))
    speeds: list[Speed] = []
    best, _ = best_time(lambda: cat.solve(dx, dy, length), args.repeats)
    speeds.append(Speed("ours solve", f"vectorised, {args.n:,} random", args.n, best))
    gx, gy = np.meshgrid(GRID, GRID, indexing="ij")
    grid_fns = {
        "ours slack_length": lambda: cat.slack_length(gx, gy),
        "ours min_tension_length": lambda: cat.min_tension_length(gx, gy),
        "ours robust_length": lambda: cat.robust_length(gx, gy, ROBUST_LIMIT),
    }
    for name, fn in grid_fns.items():
        best, _ = best_time(fn, args.grid_repeats)
        speeds.append(Speed(name, "vectorised, 120x120 grid", gx.size, best))
    loop = f"scalar loop, {args.n_peer:,} cases"

    # 2. peers on the first n_peer cases (the cases are i.i.d., so this is a random subset) --
    pdx, pdy, plen = (cases[k][: args.n_peer] for k in ("dx", "dy", "length"))
    pexcess = cases["excess"][: args.n_peer]
    ours = cat.solve(pdx, pdy, plen)
    for i in range(min(20, args.n_peer)):  # warm-up of the scalar path
        cat.solve(float(pdx[i]), float(pdy[i]), float(plen[i]))
    call_s = np.empty((args.peer_repeats, args.n_peer))
    for rep, i in ((rep, i) for rep in range(args.peer_repeats) for i in range(args.n_peer)):
        x, y, ln = float(pdx[i]), float(pdy[i]), float(plen[i])
        t0 = time.perf_counter()
        cat.solve(x, y, ln)
        call_s[rep, i] = time.perf_counter() - t0
    ours_scalar = scalar_speed("ours solve", loop, call_s)
    speeds.insert(1, ours_scalar)

    runs = [
        run_moorpy(pdx, pdy, plen, args.peer_repeats),
        run_pycatenary(pdx, pdy, plen, args.peer_repeats),
    ]
    speeds.extend(scalar_speed(r.name, loop, r.call_s) for r in runs)
    agree = {r.name: agreement(r, ours, args.rtol) for r in runs}

    # 3. referee ---------------------------------------------------------------------------
    ref_idx = list(range(min(args.n_ref, args.n_peer)))
    ref_sample = referee(np.array(ref_idx, dtype=int), ours, runs) if ref_idx else None
    ref_worst = {}
    for r in runs:
        wi = agree[r.name]["worst_index"]
        if wi is None:
            continue
        ex = case_values(wi, ours, r)
        u0 = float(ours.dx[wi] / (2.0 * ours.a[wi]))
        ex["truth_mpmath"] = mp_truth(ex["dx"], ex["dy"], ex["length"], u0)
        ref_worst[r.name] = ex

    # 4. report ----------------------------------------------------------------------------
    vec = speeds[0].evals_per_s
    sca = ours_scalar.evals_per_s
    t = Table(title="Throughput (one process, one core)")
    for col in (
        "function",
        "how",
        "evals/s",
        "us/eval",
        "median us/call",
        "ours vec / this",
        "ours scalar / this",
    ):
        t.add_column(col, justify="left" if col in ("function", "how") else "right")
    for s in speeds:
        peer = s.name in {r.name for r in runs}
        t.add_row(
            s.name,
            s.what,
            f"{s.evals_per_s:,.0f}",
            f"{s.us_per_eval:.3g}",
            _g(s.median_call_us, ".1f"),
            f"{vec / s.evals_per_s:,.0f}x" if peer else "",
            f"{sca / s.evals_per_s:.2f}x" if peer else "",
        )
    console.print(t)

    t = Table(
        title=f"Agreement with ours on {args.n_peer:,} cases "
        "(relative difference; V relative to the end tension)"
    )
    for col in ("peer", "ok", "failed", "quantity", "max", "median", "> 1e-9", "> 1e-6", "> 1e-3"):
        t.add_column(col, justify="left" if col in ("peer", "quantity") else "right")
    for r in runs:
        a = agree[r.name]
        for j, key in enumerate(("T_A", "T_B", "H", "V_A", "V_B")):
            q = a[key]
            t.add_row(
                r.name if j == 0 else "",
                str(a["n_ok"]) if j == 0 else "",
                str(len(r.failures)) if j == 0 else "",
                key,
                _g(q["max"]),
                _g(q["median"]),
                *(str(q[f"n_over_{x:g}"]) for x in THRESHOLDS),
            )
    console.print(t)

    t = Table(
        title=f"Largest of the T_A/T_B/H relative differences, by L/taut - 1 "
        f"(n>{args.rtol:g}: cases above --rtol)"
    )
    t.add_column("L/taut - 1")
    t.add_column("cases", justify="right")
    for r in runs:
        for col in ("max", "median", f"n>{args.rtol:g}"):
            t.add_column(f"{r.name} {col}", justify="right")
    for j, (lo, hi) in enumerate(EXCESS_BINS):
        cells = [
            f"[{lo:g}, {min(hi, EXCESS_MAX):g}{')' if hi < EXCESS_MAX else ']'}",
            str(agree[runs[0].name]["by_excess"][j]["n"]),
        ]
        for r in runs:
            b = agree[r.name]["by_excess"][j]
            cells += [_g(b["max"]), _g(b["median"]), str(b["n_disagree"])]
        t.add_row(*cells)
    console.print(t)

    if ref_sample:
        t = Table(title=f"Error vs 40-digit mpmath truth on {len(ref_idx)} of the cases")
        for col in (
            "solver",
            "T_A max",
            "T_B max",
            "H max",
            "T_A median",
            "T_B median",
            "H median",
        ):
            t.add_column(col, justify="left" if col == "solver" else "right")
        for who, d in ref_sample.items():
            t.add_row(
                who,
                *(_g(d[k]["max"]) for k in ("T_A", "T_B", "H")),
                *(_g(d[k]["median"]) for k in ("T_A", "T_B", "H")),
            )
        console.print(t)

    for r in runs:
        a = agree[r.name]
        console.print(
            f"[bold]{r.name}[/]: {len(r.failures)} failure(s); {a['n_disagree']} "
            f"case(s) with T_A/T_B/H off by > {args.rtol:g} "
            f"(largest L/taut - 1 among them: {_g(a['disagree_excess_max'], '.3g')})"
        )
        for note, count in sorted(r.notes.items()):
            console.print(f"  {note}: {count}")
        for note, ex in sorted(r.examples.items()):
            if note in r.where:
                exc = pexcess[r.where[note]]
                console.print(
                    f"    L/taut-1 of those cases in [{exc.min():.3g}, {exc.max():.3g}]; first: "
                    f"#{ex['index']} dx={ex['dx']!r} dy={ex['dy']!r} L={ex['length']!r}"
                )
        for f in r.failures[:3]:
            console.print(
                f"  failure #{f['index']}: dx={f['dx']!r} dy={f['dy']!r} "
                f"L={f['length']!r} (L/taut-1={f['excess']:.3g}): {f['what']}"
            )
        if r.name in ref_worst:
            ex = ref_worst[r.name]
            console.print(
                f"  worst case #{ex['index']}: dx={ex['dx']!r} dy={ex['dy']!r} "
                f"L={ex['length']!r} (L/taut-1={ex['excess']:.3g})"
            )
            for who in ("ours", r.name, "truth_mpmath"):
                vals = ex.get(who)
                if vals:
                    console.print(
                        f"    {who:>16}: " + "  ".join(f"{k}={v:.15g}" for k, v in vals.items())
                    )

    elapsed = time.perf_counter() - t_start
    console.print(f"total bench time {elapsed:.1f} s")

    if args.json:
        doc = {
            "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
            "environment": {
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "cpu_count": os.cpu_count(),
                "affinity": len(os.sched_getaffinity(0))
                if hasattr(os, "sched_getaffinity")
                else None,
                "thread_env": {v: os.environ.get(v) for v in THREAD_VARS},
                "versions": {
                    d: version(d)
                    for d in ("numpy", "scipy", "moorpy", "pycatenary", "mpmath", "tethertwin")
                },
            },
            "cases": {
                "dx_dy_range_m": [SPACE_MIN, SPACE_MAX],
                "excess_range": [EXCESS_MIN, EXCESS_MAX],
                "excess_distribution": "log-uniform",
                "grid": "120x120, 0.5 m steps",
                "robust_limit": ROBUST_LIMIT,
                "W_N_per_m": W,
                "moorpy_EA_N": EA_RIGID,
                "moorpy_CB": MOORPY_CB,
            },
            "throughput": [
                {
                    "name": s.name,
                    "how": s.what,
                    "n": s.n,
                    "seconds": s.seconds,
                    "evals_per_s": s.evals_per_s,
                    "us_per_eval": s.us_per_eval,
                    "median_us_per_call": s.median_call_us,
                    **(
                        {
                            "ratio_ours_vectorised_over_peer": vec / s.evals_per_s,
                            "ratio_ours_scalar_over_peer": sca / s.evals_per_s,
                        }
                        if s.name in {r.name for r in runs}
                        else {}
                    ),
                }
                for s in speeds
            ],
            "agreement": agree,
            "truth_sample": ref_sample,
            "worst_cases": ref_worst,
            "failures": {r.name: r.failures for r in runs},
            "notes": {r.name: dict(r.notes) for r in runs},
            "note_examples": {r.name: r.examples for r in runs},
            "note_indices": {r.name: r.where for r in runs},
            "elapsed_s": elapsed,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
