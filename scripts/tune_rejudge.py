"""Judge the shipped tuned sets again on held-out plants, keeping each run plant by plant, so
that the report's and the README's comparisons are paired (issue 31), without tuning again.

    python scripts/tune_rejudge.py docs/studies --work out/tune-rejudge --workers 1
    python scripts/tune_rejudge.py docs/studies --work out/tune-rejudge --held-out 30

It reads ``DIR/tune.json``, runs every set of it (the default gains and the tuned sets, as
they are) on the held-out plants (the document's, or the first N draws of the same seed),
and writes ``DIR/tune.json`` (each point with its ``runs``), ``DIR/tune.md`` and README.md's
section. It prints the largest relative difference of a held-out median from the
document's own (0: the same runs, bit for bit). The held-out runs are resumable in ``--work``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rapm_cosim.app.progress import Progress
from rapm_cosim.app.studies import Exec
from rapm_cosim.study.tune_report import markdown, with_readme_section
from rapm_cosim.study.tune_run import TUNE_JSON, rejudge

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("docs", type=Path, help="the folder of tune.json (docs/studies)")
    p.add_argument("--work", type=Path, required=True, help="where the held-out runs go (resumable)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--held-out", type=int, default=None, help="held-out plants (default: the document's)")
    p.add_argument("--readme", type=Path, default=ROOT / "README.md", help="the README whose section is rewritten")
    args = p.parse_args()
    doc = json.loads((args.docs / TUNE_JSON).read_text())
    bar = Progress("tune held-out")
    ex = Exec(base=doc["base"], workers=args.workers, progress=bar.runs, batches=bar.batch)
    try:
        with ex.session():
            new, diff = rejudge(doc, args.work, ex, args.held_out)
    finally:
        bar.close()
    (args.docs / TUNE_JSON).write_text(json.dumps(new, indent=2, sort_keys=True) + "\n")
    (args.docs / "tune.md").write_text(markdown(new))
    args.readme.write_text(with_readme_section(args.readme.read_text(), new))
    print(f"largest relative difference of a held-out median from the document's: {diff:.3g}")
    print(f"wrote {args.docs / TUNE_JSON}, {args.docs / 'tune.md'}, {args.readme}")


if __name__ == "__main__":
    main()
