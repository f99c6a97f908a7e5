"""Who wins at equal TV(tau): the held-out fronts of ``tune`` compared (pure functions of the
held-out points; :mod:`rapm_cosim.study.tune_report` writes them).

- A point is one parameter set (tuned for one weight, or the default gains) at one condition
  and noise level: its held-out median RMS tracking and median TV(tau), and its counts of
  failed, unbounded and saturating runs. Only a point with none of those is *clean*.
- A controller's front (:func:`front`) is its clean points that no other clean point of it
  dominates (lower or equal in both, lower in one), in TV order.
- At a TV(tau) level L (:data:`LEVELS`, the E6 series) a front gives RMS tracking by
  interpolation linear in log TV and log RMS between its two neighbouring points where L lies
  inside the TV range the front covers (:func:`at_tv`); where L lies above that range, the RMS
  of its last point (that set tracks so with less TV than L: "at most L", flagged); below the
  range the level is *not reached*. The winner at a level is the lowest RMS among the fronts
  that reach it; the margin is the runner-up's RMS over the winner's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

#: the TV(tau) levels compared [N m]: the E6 series (six per decade), 0.1 to 68000 N m
LEVELS = tuple(round(m * 10.0 ** e, 6) for e in range(-1, 5) for m in (1.0, 1.5, 2.2, 3.3, 4.7, 6.8))
#: RMS within this fraction of the winner's is a tie (neither wins nor loses)
TIE = 0.005
#: the RAFSMSC variants whose losses the answer states
RAFSMSC_NAMES = ("rafsmsc", "rafsmsc-sampled")


def clean(p: Mapping[str, Any]) -> bool:
    return (not (p["failed"] or p["unbounded"] or p["saturated"]) and math.isfinite(p["rms_e"])
            and math.isfinite(p["tv_tau"]) and p["rms_e"] > 0 and p["tv_tau"] > 0)


def front(points: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The non-dominated clean points, in increasing TV(tau)."""
    ps = [p for p in points if clean(p)]
    out = [p for p in ps if not any(q is not p and q["rms_e"] <= p["rms_e"] and q["tv_tau"] <= p["tv_tau"]
                                    and (q["rms_e"] < p["rms_e"] or q["tv_tau"] < p["tv_tau"]) for q in ps)]
    return sorted(out, key=lambda p: (p["tv_tau"], p["rms_e"]))


def at_tv(fr: Sequence[Mapping[str, Any]], level: float) -> float | None:
    """RMS tracking of front ``fr`` at TV(tau) ``level``: log-log interpolation inside its range,
    its last point's RMS above it (:func:`above`), None below it."""
    if not fr or level < fr[0]["tv_tau"]:
        return None
    if level >= fr[-1]["tv_tau"]:
        return float(fr[-1]["rms_e"])
    for a, b in zip(fr, fr[1:]):
        if a["tv_tau"] <= level <= b["tv_tau"]:
            if b["tv_tau"] == a["tv_tau"]:
                return float(min(a["rms_e"], b["rms_e"]))
            s = (math.log(level) - math.log(a["tv_tau"])) / (math.log(b["tv_tau"]) - math.log(a["tv_tau"]))
            return float(math.exp(math.log(a["rms_e"]) + s * (math.log(b["rms_e"]) - math.log(a["rms_e"]))))
    raise AssertionError("unreachable: the levels inside the range lie between two points")  # pragma: no cover


def above(fr: Sequence[Mapping[str, Any]], level: float) -> bool:
    """Whether ``level`` lies above the TV range of front ``fr`` (its RMS there is reached with less TV)."""
    return bool(fr) and level > fr[-1]["tv_tau"]


def compare(points: Sequence[Mapping[str, Any]], controllers: Sequence[str]) -> dict[str, Any]:
    """The fronts of one condition and noise level compared at :data:`LEVELS`: per level the
    RMS of each controller (None: not reached), the winner and the margin."""
    fronts = {c: front(p for p in points if p["controller"] == c) for c in controllers}
    rows: list[dict[str, Any]] = []
    ends = [fr[-1]["tv_tau"] for fr in fronts.values() if fr]
    # the levels up to the first one at or above every front's end (above it nothing changes)
    top = min((v for v in LEVELS if v >= max(ends)), default=LEVELS[-1]) if ends else -math.inf
    for level in (v for v in LEVELS if v <= top):
        rms = {c: at_tv(fronts[c], level) for c in controllers}
        beyond = [c for c in controllers if rms[c] is not None and above(fronts[c], level)]
        reached = sorted((v, c) for c, v in rms.items() if v is not None)
        if not reached:
            continue
        winner = reached[0][1]
        margin = reached[1][0] / reached[0][0] if len(reached) > 1 else None
        rows.append({"tv": level, "rms": rms, "below": beyond, "winner": winner,
                     "runner_up": reached[1][1] if len(reached) > 1 else None, "margin": margin})
    return {"fronts": {c: [{"label": p["label"], "rms_e": p["rms_e"], "tv_tau": p["tv_tau"]} for p in fr]
                       for c, fr in fronts.items()}, "levels": rows}


def _span(levels: Sequence[float]) -> str:
    """Levels as ranges of consecutive :data:`LEVELS`: ``10, 50-200 N m``."""
    if not levels:
        return "-"
    idx = sorted(LEVELS.index(v) for v in levels)
    groups: list[list[int]] = []
    for i in idx:
        if groups and i == groups[-1][-1] + 1:
            groups[-1].append(i)
        else:
            groups.append([i])
    return ", ".join(f"{LEVELS[g[0]]:g}" if len(g) == 1 else f"{LEVELS[g[0]]:g}-{LEVELS[g[-1]]:g}"
                     for g in groups) + " N m"


def _runs(rows: Sequence[Mapping[str, Any]], key: Any) -> list[list[Mapping[str, Any]]]:
    """Consecutive rows with the same ``key(row)``, grouped."""
    groups: list[list[Mapping[str, Any]]] = []
    for r in rows:
        if groups and key(groups[-1][-1]) == key(r):
            groups[-1].append(r)
        else:
            groups.append([r])
    return groups


def _ratio(xs: Iterable[float]) -> str:
    v = sorted(xs)
    lo, hi = f"{v[0]:.3g}", f"{v[-1]:.3g}"
    return f"{lo}x" if lo == hi else f"{lo}x-{hi}x"


def _by(margins: Sequence[float]) -> str:
    if not margins:
        return " (the only front there)"
    if max(margins) <= 1.0 + TIE:
        return f" (a tie: within {100 * TIE:g} % of the next)"
    return f" by {_ratio(margins)} over the next"


def winners_sentence(cmp: Mapping[str, Any]) -> str:
    """Who wins where, by how much (the runner-up's RMS over the winner's)."""
    parts = []
    for g in _runs(cmp["levels"], lambda r: r["winner"]):
        parts.append(f"{g[0]['winner']} at {_span([r['tv'] for r in g])}"
                     f"{_by([r['margin'] for r in g if r['margin'] is not None])}")
    return "; ".join(parts) if parts else "no front reaches any level"


def loses_sentence(cmp: Mapping[str, Any], name: str) -> str:
    """Where ``name`` loses (its RMS over the winner's), wins or ties (within :data:`TIE`), or does
    not reach the level."""
    rows = cmp["levels"]
    if name not in cmp["fronts"]:
        return f"{name}: not tuned"
    mine = [r for r in rows if r["rms"][name] is not None]
    lost = [r for r in mine if r["rms"][name] > (1.0 + TIE) * r["rms"][r["winner"]]]
    won = [r["tv"] for r in mine if r["winner"] == name and (r["margin"] is None or r["margin"] > 1.0 + TIE)]
    tied = [r["tv"] for r in mine if r not in lost and r["tv"] not in won]
    missing = [r["tv"] for r in rows if r["rms"][name] is None]
    out = []
    if lost:
        out.append(f"loses at {_span([r['tv'] for r in lost])} ({_ratio(r['rms'][name] / r['rms'][r['winner']] for r in lost)} "
                   "the winner's RMS)")
    if won:
        out.append(f"wins at {_span(won)}")
    if tied:
        out.append(f"ties for the lowest at {_span(tied)}")
    if missing:
        out.append(f"does not reach {_span(missing)}" if cmp["fronts"][name] else "has no clean held-out set")
    return f"{name} " + ", ".join(out) if out else f"{name}: no level"


def levels_markdown(cmp: Mapping[str, Any], controllers: Sequence[str]) -> list[str]:
    """The comparison table: RMS tracking [mm] of each front at each level (``*``: its last point,
    at less TV than the level), the winner, the margin."""
    lines = ["| TV(tau) [N m] | " + " | ".join(controllers) + " | winner | margin |",
             "|---|" + "---|" * (len(controllers) + 2)]
    for r in cmp["levels"]:
        cells = ["not reached" if r["rms"][c] is None
                 else f"{r['rms'][c] * 1e3:.3g}{'*' if c in r['below'] else ''}" for c in controllers]
        margin = "-" if r["margin"] is None else f"{r['margin']:.2f}x over {r['runner_up']}"
        lines.append(f"| {r['tv']:g} | " + " | ".join(cells) + f" | {r['winner']} | {margin} |")
    return lines


def breaks_sentence(points: Sequence[Mapping[str, Any]], controllers: Sequence[str]) -> str:
    """Per controller, its sets that are not clean (failed, unbounded or saturating held-out runs)."""
    parts = []
    for c in controllers:
        mine = [p for p in points if p["controller"] == c]
        bad = [p for p in mine if not clean(p)]
        if not bad:
            continue
        runs = sum(p["n"] for p in bad)
        sat = sum(p["saturated"] for p in bad)
        fail = sum(p["failed"] + p["unbounded"] for p in bad)
        dflt = " (the default gains among them)" if any(p["w_tv"] is None for p in bad) else ""
        parts.append(f"{c} {len(bad)} of {len(mine)} sets{dflt}: {sat} saturating and {fail} failed or unbounded "
                     f"of their {runs} runs")
    return "; ".join(parts) if parts else "none: every set clean on every held-out run"


# ----------------------------------------------------------------------- paired on the same plants

#: a set "at equal TV" to another uses at most this much more TV(tau) (median)
TV_SLACK = 0.10
#: TV(tau) that varies less than this across every clean set: the comparison ranks RMS at fixed TV
FIXED_TV = 0.10


def paired_answer(points: Sequence[Mapping[str, Any]], controllers: Sequence[str]) -> dict[str, Any]:
    """One condition and noise level, on the same held-out plants (each point's ``runs``:
    per plant ``sample``, ``rms_e``, ``tv_tau``, ``status``, ``saturated``).

    The winner is the clean set with the lowest median RMS tracking; every other controller
    is represented by its clean set of lowest median RMS among those using at most
    :data:`TV_SLACK` more median TV(tau) than the winner's (none: it "needs more TV"). Each
    is compared with the winner plant by plant (:func:`rapm_cosim.study.paired.paired`:
    wins, median ratio, bootstrap interval; an interval including 1 is a tie). The
    runner-up is the closest of them. ``fixed_tv``: TV(tau) varies by less than
    :data:`FIXED_TV` across every clean set, so this ranks RMS at (about) fixed TV.
    Without per-plant runs (a ``tune.json`` written before they were recorded) every margin
    is ``n/a``."""
    from rapm_cosim.study.paired import count_text, paired, tv_spread

    ok = [p for p in points if clean(p)]
    out: dict[str, Any] = {"winner": None, "others": {}, "runner_up": None, "fixed_tv": False,
                           "tv_spread": math.nan, "paired": all("runs" in p for p in points)}
    if not ok:
        return out
    win = min(ok, key=lambda p: p["rms_e"])
    spread = tv_spread([p["tv_tau"] for p in ok])
    n_runs = len(win.get("runs", ())) or win["n"]
    out.update(winner={"controller": win["controller"], "label": win["label"], "w_tv": win["w_tv"],
                       "rms_e": win["rms_e"], "tv_tau": win["tv_tau"],
                       "saturated": count_text(int(win["saturated"]), int(n_runs))},
               tv_spread=spread, fixed_tv=bool(math.isfinite(spread) and spread < FIXED_TV))
    for c in controllers:
        if c == win["controller"]:
            continue
        mine = [p for p in ok if p["controller"] == c and p["tv_tau"] <= (1 + TV_SLACK) * win["tv_tau"]]
        sat_all = [p for p in points if p["controller"] == c]
        if not mine:
            out["others"][c] = {"label": None, "margin": "needs more TV(tau)", "verdict": "n/a", "ratio": math.nan,
                                "ci": [math.nan, math.nan], "wins": 0, "n": 0,
                                "saturated": saturation(sat_all)}
            continue
        best = min(mine, key=lambda p: p["rms_e"])
        pr = paired(win.get("runs", ()), best.get("runs", ()), win["label"], best["label"])
        # a = the winner, b = this set: ratio = RMS_this / RMS_winner (> 1: the winner tracks better)
        verdict = {"a": "loses", "b": "beats the winner", "tie": "ties", "n/a": "n/a"}[pr.verdict]
        margin = (("n/a (no per-plant runs)" if not out["paired"] else f"n/a ({pr.n} plants paired, fewer than 2)")
                  if pr.verdict == "n/a" else
                  f"{_x(pr.ratio)}x [{_x(pr.ci[0])}, {_x(pr.ci[1])}], winner better on {pr.wins_a} of {pr.n}")
        out["others"][c] = {"label": best["label"], "w_tv": best["w_tv"], "tv_tau": best["tv_tau"],
                            "rms_e": best["rms_e"], "ratio": pr.ratio, "ci": list(pr.ci), "wins": pr.wins_a,
                            "n": pr.n, "left_out": pr.left_out, "verdict": verdict, "margin": margin,
                            "saturated": saturation(sat_all)}
    ranked = [c for c, o in out["others"].items() if math.isfinite(o["ratio"])]
    if ranked:
        out["runner_up"] = min(ranked, key=lambda c: out["others"][c]["ratio"])
    elif out["others"]:
        out["runner_up"] = min(out["others"], key=lambda c: out["others"][c].get("rms_e", math.inf))
    return out


def _x(ratio: float) -> str:
    """A ratio with the digits that tell it from 1 (1.003, 0.539, 36.9)."""
    return f"{ratio:.3f}" if abs(ratio) < 10 else f"{ratio:.3g}"


def saturation(points: Sequence[Mapping[str, Any]]) -> str:
    """The saturating held-out runs of a controller's sets, with the interval of each nonzero count."""
    from rapm_cosim.study.paired import count_text

    bad = [p for p in points if p["saturated"]]
    if not bad:
        return "none"
    return "; ".join(f"{'default' if p['w_tv'] is None else 'w_tv ' + format(p['w_tv'], 'g')}: "
                     f"{count_text(int(p['saturated']), int(p['n']))}" for p in bad)


def paired_sentence(pa: Mapping[str, Any]) -> str:
    """The winner and its margin over the runner-up, in words (a tie said as one)."""
    w = pa.get("winner")
    if not w:
        return "no clean set"
    ru = pa.get("runner_up")
    fixed = (f" (TV(tau) varies by {pa['tv_spread']:.0%} across the sets: RMS at fixed TV)"
             if pa.get("fixed_tv") else "")
    if ru is None:
        return f"{w['label']} (no other controller's set to compare){fixed}"
    o = pa["others"][ru]
    if o["verdict"] == "ties":
        return f"{w['label']} and {o['label']} tie ({o['margin']}){fixed}"
    return f"{w['label']} over {o['label'] or ru}: {o['margin']}{fixed}"
