"""``twin campaign report RESULTS``: what a tether-system designer asks of a campaign.

From the rows of a results.parquet (failed missions left out, and counted):

- the probability that a mission fouls (any time with the tether in the sea) and that it
  goes taut, against Hs, per length strategy, with Wilson 95 % intervals over the seeds;
- peak and mean T_B, and the UAV's peak and mean power, against r per sea state (one line
  per strategy), mean over seeds with a 95 % interval; the best r per sea state marked
  beside the paper's 0.46 and our static optimum 0.479;
- the winch speed and torque the strategy needed against Hs (the worst over seeds).

Each is a PNG and a table in report.md. Columns missing from the campaign (say, no
``planner.offset_ratio`` matrix) leave out the figures that need them.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from twin.campaign.run import read_results

HS, METHOD, R = "sea.hs_m", "planner.method", "planner.offset_ratio"
PAPER_R, STATIC_R = 0.46, 0.479
Z95 = 1.959964


class ReportError(ValueError):
    """Results that cannot be reported on (empty, or not a campaign's)."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (0..1)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_ci(values: list[float], z: float = Z95) -> tuple[float, float]:
    """Mean and the half-width of its normal 95 % interval (0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, z * math.sqrt(var / n)


def _group(rows: Iterable[dict[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    """Rows by the values of ``keys`` (a missing column groups as 'all'), sorted."""
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        out[tuple(row.get(k, "all") for k in keys)].append(row)
    return dict(sorted(out.items(), key=lambda kv: tuple(map(str, kv[0]))))


def fouling_table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (Hs, strategy): missions, P(fouled) and P(taut) with Wilson intervals."""
    table = []
    for (hs, method), group in _group(rows, HS, METHOD).items():
        n = len(group)
        entry = {"hs_m": hs, "method": method, "n": n}
        for what, column in (("fouled", "time_fouled_s"), ("taut", "time_taut_s")):
            k = sum(r[column] > 0 for r in group)
            entry[f"p_{what}"], entry[f"{what}_ci"] = k / n, wilson(k, n)
        table.append(entry)
    return table


_R_FIGURES = (
    ("tension_b_max_n", "peak T_B (N)"),
    ("tension_b_mean_n", "mean T_B (N)"),
    ("uav_power_max_w", "peak UAV power (W)"),
    ("uav_power_mean_w", "mean UAV power (W)"),
)


def offset_table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (Hs, strategy, r): mean and 95 % half-width of each figure over seeds, and the
    time out of the operating region (fouled + taut, s)."""
    table = []
    for (hs, method, r), group in _group(rows, HS, METHOD, R).items():
        entry = {"hs_m": hs, "method": method, "r": r, "n": len(group)}
        for column, _ in _R_FIGURES:
            entry[column] = mean_ci([g[column] for g in group])
        bad = [g["time_fouled_s"] + g["time_taut_s"] for g in group]
        entry["out_of_region_s"] = mean_ci(bad)
        table.append(entry)
    return table


def best_offsets(table: list[dict[str, Any]]) -> dict[tuple, float]:
    """Per (Hs, strategy): the r with the least time fouled or taut, then the lowest
    mean peak T_B (the closed-loop counterpart of the paper's heave-robust choice)."""
    best: dict[tuple, tuple] = {}
    for e in table:
        score = (e["out_of_region_s"][0], e["tension_b_max_n"][0])
        key = (e["hs_m"], e["method"])
        if key not in best or score < best[key][0]:
            best[key] = (score, e["r"])
    return {k: v[1] for k, v in best.items()}


def winch_table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (Hs, strategy): the worst and mean peak winch speed (m/s) and torque (N m)."""
    table = []
    for (hs, method), group in _group(rows, HS, METHOD).items():
        speed = [g["winch_rate_max_mps"] for g in group]
        torque = [g["winch_torque_max_nm"] for g in group]
        table.append(
            {
                "hs_m": hs,
                "method": method,
                "n": len(group),
                "speed_max_mps": max(speed),
                "speed_mean_mps": sum(speed) / len(speed),
                "torque_max_nm": max(torque),
                "torque_mean_nm": sum(torque) / len(torque),
            }
        )
    return table


# -- figures -----------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _by_method(table: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for e in table:
        out[str(e["method"])].append(e)
    return out


def plot_fouling(table: list[dict[str, Any]], path: Path) -> None:
    """P(fouled) and P(taut) against Hs, one line per strategy, Wilson error bars."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, what in zip(axes, ("fouled", "taut"), strict=True):
        for method, entries in _by_method(table).items():
            hs = [e["hs_m"] for e in entries]
            p = [e[f"p_{what}"] for e in entries]
            lo = [e[f"p_{what}"] - e[f"{what}_ci"][0] for e in entries]
            hi = [e[f"{what}_ci"][1] - e[f"p_{what}"] for e in entries]
            ax.errorbar(hs, p, yerr=[lo, hi], marker="o", capsize=3, label=method)
        ax.set(xlabel="Hs (m)", title=f"P({what}) per mission", ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("probability (Wilson 95 %)")
    axes[0].legend(title="length strategy")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_offsets(table: list[dict[str, Any]], best: dict[tuple, float], path: Path) -> None:
    """Each figure of _R_FIGURES against r: a row per sea state, a line per strategy."""
    plt = _plt()
    seas = sorted({e["hs_m"] for e in table}, key=str)
    fig, axes = plt.subplots(
        len(seas), len(_R_FIGURES), figsize=(4 * len(_R_FIGURES), 3 * len(seas)), squeeze=False
    )
    for i, hs in enumerate(seas):
        for method, entries in _by_method([e for e in table if e["hs_m"] == hs]).items():
            r = [e["r"] for e in entries]
            for j, (column, label) in enumerate(_R_FIGURES):
                ax = axes[i][j]
                mean = [e[column][0] for e in entries]
                err = [e[column][1] for e in entries]
                ax.errorbar(r, mean, yerr=err, marker="o", capsize=2, label=method)
                ax.set(xlabel="r = dx/dy", ylabel=label, title=f"Hs {hs} m")
                if (hs, method) in best:
                    ax.axvline(best[(hs, method)], color="green", ls="-", lw=0.8, alpha=0.6)
        for ax in axes[i]:
            ax.axvline(PAPER_R, color="k", ls="--", lw=0.8)
            ax.axvline(STATIC_R, color="grey", ls=":", lw=0.8)
            ax.grid(alpha=0.3)
    axes[0][0].legend(title="strategy (green: best r)", fontsize=8)
    fig.suptitle("closed loop against r (dashed: paper 0.46, dotted: static optimum 0.479)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_winch(table: list[dict[str, Any]], path: Path) -> None:
    """Peak winch speed and torque needed against Hs, per strategy (worst and mean)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for method, entries in _by_method(table).items():
        hs = [e["hs_m"] for e in entries]
        for ax, what in zip(axes, ("speed", "torque"), strict=True):
            unit = "mps" if what == "speed" else "nm"
            (line,) = ax.plot(hs, [e[f"{what}_max_{unit}"] for e in entries], "o-", label=method)
            ax.plot(hs, [e[f"{what}_mean_{unit}"] for e in entries], "x:", color=line.get_color())
    axes[0].set(xlabel="Hs (m)", ylabel="peak winch speed (m/s)", title="speed (o worst, x mean)")
    axes[1].set(xlabel="Hs (m)", ylabel="peak motor torque (N m)", title="torque (o worst, x mean)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(title="length strategy")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- report.md ---------------------------------------------------------------------------


def _ci(pair: tuple[float, float], digits: int = 1) -> str:
    return f"{pair[0]:.{digits}f} ± {pair[1]:.{digits}f}"


def _md_fouling(table: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| Hs (m) | strategy | missions | P(fouled) [95 %] | P(taut) [95 %] |",
        "|---" * 5 + "|",
    ]
    for e in table:
        f, t = e["fouled_ci"], e["taut_ci"]
        lines.append(
            f"| {e['hs_m']} | {e['method']} | {e['n']} | {e['p_fouled']:.2f} [{f[0]:.2f}, "
            f"{f[1]:.2f}] | {e['p_taut']:.2f} [{t[0]:.2f}, {t[1]:.2f}] |"
        )
    return lines


def _md_offsets(table: list[dict[str, Any]], best: dict[tuple, float]) -> list[str]:
    head = "| Hs (m) | strategy | r | n | peak T_B (N) | mean T_B (N) | peak P (W) | mean P (W) "
    lines = [head + "| fouled+taut (s) |", "|---" * 9 + "|"]
    for e in table:
        mark = " **best**" if best.get((e["hs_m"], e["method"])) == e["r"] else ""
        cells = " | ".join(_ci(e[c]) for c, _ in _R_FIGURES)
        lines.append(
            f"| {e['hs_m']} | {e['method']} | {e['r']}{mark} | {e['n']} | {cells} | "
            f"{_ci(e['out_of_region_s'], 2)} |"
        )
    lines += [
        "",
        "Best r per sea state and strategy (least time fouled or taut, then the lowest peak "
        f"T_B), beside the paper's {PAPER_R} and the static optimum {STATIC_R}:",
        "",
    ]
    lines += [f"- Hs {hs} m, {method}: r = {r}" for (hs, method), r in best.items()]
    return lines


def _md_winch(table: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| Hs (m) | strategy | missions | peak speed, worst / mean (m/s) | "
        "peak torque, worst / mean (N m) |",
        "|---" * 5 + "|",
    ]
    for e in table:
        lines.append(
            f"| {e['hs_m']} | {e['method']} | {e['n']} | {e['speed_max_mps']:.3f} / "
            f"{e['speed_mean_mps']:.3f} | {e['torque_max_nm']:.2f} / {e['torque_mean_nm']:.2f} |"
        )
    return lines


def write_report(results: str | Path, out: str | Path) -> Path:
    """Figures (PNG) and report.md for a results.parquet, into ``out``; returns report.md."""
    rows = read_results(results)
    good = [r for r in rows if not r.get("error")]
    if not good:
        raise ReportError(f"{results}: no successful missions ({len(rows)} rows)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    failed = len(rows) - len(good)
    md = [
        f"# Campaign report: {Path(results)}",
        "",
        f"{len(good)} missions ({failed} failed, left out); "
        f"{sum(r['sim_time_s'] for r in good):.0f} s of sim time.",
    ]
    fouling = fouling_table(good)
    plot_fouling(fouling, out / "fouling.png")
    md += ["", "## Fouling and taut probability against Hs", "", "![](fouling.png)", ""]
    md += _md_fouling(fouling)
    if any(R in r for r in good):
        offsets = offset_table(good)
        best = best_offsets(offsets)
        plot_offsets(offsets, best, out / "offsets.png")
        md += ["", "## Tension and UAV power against r", "", "![](offsets.png)", ""]
        md += _md_offsets(offsets, best)
    winch = winch_table(good)
    plot_winch(winch, out / "winch.png")
    md += ["", "## Winch speed and torque needed against Hs", "", "![](winch.png)", ""]
    md += _md_winch(winch)
    path = out / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path
