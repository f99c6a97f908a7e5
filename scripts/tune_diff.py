"""Every statement of a tuning's answer that changed between two ``tune.json`` documents,
old -> new, as Markdown bullets for the CHANGELOG (issue 31: each changed statement with its
old and new numbers).

    python scripts/tune_diff.py docs/studies/tune.json out/tune/tune.json

Per condition and noise level it compares the answer's sentences (who wins at each TV(tau)
level, where each RAFSMSC variant stands, where each set breaks); per search (controller,
condition, weight of TV(tau)) the training J, the status and the evaluations; and the search
settings (method, stop rule, population). Nothing is printed for what is equal.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

NOISE = {False: "no noise", True: "noise"}


def _found(r: Mapping[str, Any]) -> str:
    """Where the answer came from when another weight's search evaluated it."""
    return "" if r.get("found_by") is None else f"; a point of the w_tv {r['found_by']:g} search"


def _answers(doc: Mapping[str, Any]) -> dict[tuple[str, bool], Mapping[str, Any]]:
    return {(a["condition"], bool(a["noise"])): a for a in doc["answer"]}


def _searches(doc: Mapping[str, Any]) -> dict[tuple[str, str, float], Mapping[str, Any]]:
    return {(r["controller"], r["condition"], float(r["w_tv"])): r for r in doc["results"]}


def diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The changed statements, one Markdown bullet each."""
    lines = []
    for key in ("method", "stop_rule", "popsize", "maxiter", "held_out", "training"):
        was, now = old.get(key, "de" if key == "method" else None), new.get(key, "de" if key == "method" else None)
        if was != now:
            lines.append(f"- {key}: {was} -> {now}")
    a_old, a_new = _answers(old), _answers(new)
    for k in sorted(set(a_old) | set(a_new)):
        where = f"{(a_new.get(k) or a_old[k])['describe']}, {NOISE[k[1]]}"
        if k not in a_old or k not in a_new:
            lines.append(f"- {where}: {'added' if k not in a_old else 'removed'}")
            continue
        o, n = a_old[k], a_new[k]
        if o["winners"] != n["winners"]:
            lines.append(f"- {where}, who wins: \"{o['winners']}\" -> \"{n['winners']}\"")
        for so, sn in zip(o["rafsmsc"], n["rafsmsc"]):
            if so != sn:
                lines.append(f"- {where}: \"{so}\" -> \"{sn}\"")
        if o["breaks"] != n["breaks"]:
            lines.append(f"- {where}, breaks: \"{o['breaks']}\" -> \"{n['breaks']}\"")
    s_old, s_new = _searches(old), _searches(new)
    for k in sorted(set(s_old) & set(s_new)):
        o, n = s_old[k], s_new[k]
        if (o["objective"], o["status"]) != (n["objective"], n["status"]):
            lines.append(f"- search {k[0]} {k[1]} w_tv {k[2]:g}: J {o['objective']:.4g} ({o['status']}, "
                         f"{o['evaluations']} evaluations) -> {n['objective']:.4g} ({n['status']}, "
                         f"{n['evaluations']} evaluations{_found(n)})")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", type=Path, help="the tune.json before")
    p.add_argument("new", type=Path, help="the tune.json after")
    args = p.parse_args()
    lines = diff(json.loads(args.old.read_text()), json.loads(args.new.read_text()))
    print("\n".join(lines) if lines else "no statement changed")


if __name__ == "__main__":
    main()
