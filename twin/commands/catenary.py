"""``twin catenary``: every quantity of one static tether state, as text or JSON.

Given the UAV offset dx, height dy over the winch and the tether length, prints the catenary
(a, x0, H), tensions and angles at both ends, the characteristic lengths of that position
(taut, slack, minimum tension, heave-robust), the heave tolerance at this length and the
regime. Bad input prints the library's message and exits 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from twin.physics import catenary, catenary_elastic

Row = tuple[str, float | None, str]
"""(label, value or None when undefined, unit)."""


def _f(value: object) -> float:
    return float(np.asarray(value))


def _json_ready(value: Any) -> Any:
    """Non-finite floats (the taut tether's infinite a and tensions) as None (JSON null)."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _regime(straight: bool, alpha: float) -> str:
    """taut (straight), semi-slack (leaves the winch upward) or slack (dips below the winch)."""
    if straight:
        return "taut"
    return "semi-slack" if alpha >= 0.0 else "slack (dips below the winch: fouling risk)"


def describe(
    dx: float,
    dy: float,
    length: float,
    limit: float = 0.05,
    lam: float = catenary.LAMBDA_KG_M,
    g: float = catenary.G,
) -> dict[str, Any]:
    """All quantities of the tether state: lengths in m, tensions in N, angles in deg and rad.

    Characteristic lengths need dy > 0 and heave tolerance also dx > 0; where undefined the
    value is None with a note. The taut tether has infinite a, x0 and tensions.
    Raises :class:`catenary.CatenaryInputError` for bad input.
    """
    s = catenary.solve(dx, dy, length, lam, g)
    straight_up = dx == 0.0 and length == abs(dy)
    # The library returns NaN for alpha (beta if dy < 0, and so the lowest point) of the
    # straight vertical hang (dx = 0, L = |dy|): it runs straight up (down if dy < 0).
    vertical_angle = math.copysign(0.5 * math.pi, dy)
    alpha = vertical_angle if straight_up else float(s.alpha)
    beta = vertical_angle if straight_up else float(s.beta)
    lowest = (
        (0.0, min(0.0, dy)) if straight_up else catenary_elastic.shape(dx, dy, length, 2, lam, g)[1]
    )
    notes = ["taut: a, x0 and the tensions are infinite"] if bool(s.taut) else []
    lengths: dict[str, float | None] = {
        "taut": _f(catenary.taut_length(dx, dy)),
        "min_tension": _f(catenary.min_tension_length(dx, dy, lam, g)),
        "slack": None,
        "robust": None,
    }
    heave: dict[str, float | None] = {"up": None, "down": None}
    if dy > 0:
        lengths["slack"] = _f(catenary.slack_length(dx, dy))
        lengths["robust"] = _f(catenary.robust_length(dx, dy, limit, lam, g))
    else:
        notes.append("slack and robust lengths need dy > 0")
    if dx > 0 and dy > 0:
        up, down = catenary.heave_tolerance(dx, dy, length, limit, lam, g)
        heave = {"up": _f(up), "down": _f(down)}
    else:
        notes.append("heave tolerance needs dx > 0 and dy > 0")
    return {
        "input": {"dx": dx, "dy": dy, "length": length, "limit": limit, "lam": lam, "g": g},
        "a": _f(s.a),
        "x0": _f(s.x0),
        "horizontal_tension": _f(s.horizontal_tension),
        "tension_a": _f(s.tension_a),
        "tension_b": _f(s.tension_b),
        "vertical_a": float(s.tension_a) * math.sin(alpha) if straight_up else _f(s.vertical_a),
        "vertical_b": float(s.tension_b) * math.sin(beta) if straight_up else _f(s.vertical_b),
        "alpha_rad": alpha,
        "alpha_deg": math.degrees(alpha),
        "beta_rad": beta,
        "beta_deg": math.degrees(beta),
        "lowest_point": {"x": _f(lowest[0]), "z": _f(lowest[1])},
        "lengths": lengths,
        "heave_tolerance": heave,
        "regime": _regime(bool(s.taut) or straight_up, alpha),
        "notes": notes,
    }


def rows(d: dict[str, Any]) -> list[Row]:
    """The quantities of :func:`describe` as (label, value, unit) rows for printing."""
    lim = d["input"]["limit"]
    lengths, heave = d["lengths"], d["heave_tolerance"]
    return [
        ("dx", d["input"]["dx"], "m"),
        ("dy", d["input"]["dy"], "m"),
        ("length L", d["input"]["length"], "m"),
        ("catenary parameter a", d["a"], "m"),
        ("vertex abscissa x0", d["x0"], "m"),
        ("horizontal tension H", d["horizontal_tension"], "N"),
        ("tension at winch T_A", d["tension_a"], "N"),
        ("tension at UAV T_B", d["tension_b"], "N"),
        ("vertical tension at winch V_A", d["vertical_a"], "N"),
        ("vertical tension at UAV V_B", d["vertical_b"], "N"),
        ("alpha (at winch)", d["alpha_deg"], "deg"),
        ("alpha (at winch)", d["alpha_rad"], "rad"),
        ("beta (at UAV)", d["beta_deg"], "deg"),
        ("beta (at UAV)", d["beta_rad"], "rad"),
        ("lowest point x", d["lowest_point"]["x"], "m"),
        ("lowest point z (from winch)", d["lowest_point"]["z"], "m"),
        ("taut length", lengths["taut"], "m"),
        ("slack length", lengths["slack"], "m"),
        ("minimum-tension length", lengths["min_tension"], "m"),
        (f"heave-robust length ({100 * lim:g} %)", lengths["robust"], "m"),
        (f"heave tolerance up ({100 * lim:g} %)", heave["up"], "m"),
        (f"heave tolerance down ({100 * lim:g} %)", heave["down"], "m"),
    ]


def render(d: dict[str, Any]) -> str:
    """Plain aligned text, one quantity a line; n/a where undefined (see the notes)."""
    width = max(len(label) for label, _, _ in rows(d))
    lines = []
    for label, value, unit in rows(d):
        text = "n/a" if value is None else f"{value + 0.0:.6f}"  # + 0.0: no "-0.000000"
        lines.append(f"{label:<{width}}  {text:>14} {unit}")
    lines.append(f"{'regime':<{width}}  {d['regime']}")
    lines += [f"note: {n}" for n in d["notes"]]
    return "\n".join(lines)


def add_catenary_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``twin catenary`` on an argparse subparsers object; returns its parser."""
    parser = subparsers.add_parser(
        "catenary",
        help="every quantity of one static tether state",
        description=(
            "Solve the rigid static catenary between the winch (A) and the UAV (B), B at "
            "offset DX and height DY over A, for a tether of LENGTH, and print a, x0, H, "
            "tensions and angles at both ends, the lowest point, the taut, slack, "
            "minimum-tension and heave-robust lengths of this position, the heave tolerance "
            "at this length and the regime. Lengths in m, tensions in N."
        ),
    )
    parser.add_argument("--dx", type=float, required=True, help="horizontal offset (m), >= 0")
    parser.add_argument("--dy", type=float, required=True, help="height of the UAV over A (m)")
    parser.add_argument("--length", type=float, required=True, help="tether length (m)")
    parser.add_argument(
        "--limit",
        type=float,
        default=0.05,
        help="heave-robust tension limit, a fraction (default 0.05)",
    )
    parser.add_argument(
        "--lam",
        type=float,
        default=catenary.LAMBDA_KG_M,
        help="tether density, kg/m (default 0.042)",
    )
    parser.add_argument("--g", type=float, default=catenary.G, help="gravity, m/s^2 (default 9.81)")
    parser.add_argument(
        "--json", action="store_true", help="print JSON (null: undefined, or infinite if taut)"
    )
    parser.set_defaults(func=main)
    return parser


def main(args: argparse.Namespace) -> int:
    """Run ``twin catenary``; 0 on success, 2 on bad input (message on stderr)."""
    try:
        d = describe(args.dx, args.dy, args.length, args.limit, args.lam, args.g)
    except ValueError as exc:
        print(f"twin catenary: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(_json_ready(d), indent=2, allow_nan=False) if args.json else render(d))
    return 0
