"""The commands of the command line that build, pack and inspect files: ``build``, ``export``,
``check-swap``, ``describe``, ``fuzzy-table`` and ``port-tables`` (parsers in
:mod:`rapm_cosim.app.cli`)."""

from __future__ import annotations

import argparse
import sys

from rapm_cosim.app.cli_errors import _say


def _cmd_build(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    written = api.build(args.out, fmi_version=args.fmi_version)
    print(f"wrote {len(written)} files into {args.out}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from rapm_cosim.app import api

    extra = None
    if getattr(args, "parameter_set", None) is not None:
        from rapm_cosim.master.ssp import read_parameter_values

        extra = read_parameter_values(args.parameter_set)
    path = api.export(args.system, args.out, scenario=args.scenario, fmu_dir=args.fmu_dir, parameters=extra)
    print(f"wrote {path}")
    return 0


def _cmd_check_swap(args: argparse.Namespace) -> int:
    from rapm_cosim.app.check_swap import check_swap, parse_renames, write_mapping
    from rapm_cosim.master.ssp.writer import linked_fmu_dir

    report = check_swap(args.a, args.b, component=args.component, renames=parse_renames(args.rename))
    print(report.format())
    if not report.ok:
        if args.write_mapping is not None:
            print(f"{args.write_mapping} not written: B cannot replace A", file=sys.stderr)
        return 1
    if args.write_mapping is not None:
        path = write_mapping(report, args.write_mapping, system=args.system, scenario=args.scenario,
                             fmu_dir=args.fmu_dir)
        linked = linked_fmu_dir(path)
        print(f"wrote {path} (system {args.system or report.systems[0]}, scenario {args.scenario}, "
              f"{report.component} = {args.b})"
              + (f"; FMUs from outside its folder linked into {linked}/" if path.suffix.lower() == ".ssd"
                 and f'source="{linked.name}/' in path.read_text() else ""))
    return 0


def _cmd_describe(args: argparse.Namespace) -> int:
    from rapm_cosim.app.describe import describe_text

    print(describe_text(args.target))
    return 0


def _cmd_fuzzy_table(args: argparse.Namespace) -> int:
    from rapm_cosim.control.fuzzy.builder import check_table, regenerate_table

    if args.check:
        path, err = check_table(args.output, args.grid_size)
        print(f"{path}: fingerprint ok, max |table - vectorised build| = {err:.3e}")
        return 0 if err <= 1e-12 else 1

    def progress(done: int, total: int) -> None:
        if done % 16 == 0 or done == total:
            _say(f"  row {done}/{total}")

    path, seconds, surf = regenerate_table(args.grid_size, args.method, args.output, progress)
    print(f"wrote {path} ({args.grid_size} x {args.grid_size}, {args.method}, {seconds:.1f} s, "
          f"max |eps_n| {abs(surf.eps_table).max():.6f}, max |k_n| {abs(surf.k_table).max():.6f})")
    return 0


def _cmd_port_tables(args: argparse.Namespace) -> int:
    from rapm_cosim.fmu.port_tables import markdown_tables, replace_tables

    if args.write is None:
        print(markdown_tables())
        return 0
    args.write.write_text(replace_tables(args.write.read_text()))
    print(f"wrote the port tables into {args.write}")
    return 0
