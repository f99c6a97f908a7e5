"""The help pages of the command line: one example per subcommand, defaults shown.

Kept apart from :mod:`rapm_cosim.app.cli` so the parser stays a list of arguments. Every
subcommand parser takes ``**subcommand(name)``: its help line, its description, an epilog
with examples, and :class:`HelpFormatter` (examples kept as typed, every option's default
appended to its help).
"""

from __future__ import annotations

import argparse
from typing import Any


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Descriptions and epilogs as typed; ``(default: ...)`` after each option's help.

    A required option gets none; an option whose default is None says in its help what
    happens then (``default: the system's``); a repeatable option's default is ``none``; a
    flag's is ``off``.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or action.default is argparse.SUPPRESS or not action.option_strings:
            return text
        if action.required or action.default is None or "default" in text:
            return text  # nothing to add, or the help says its default itself
        if isinstance(action.default, list):
            shown = " ".join(str(v) for v in action.default).replace("%", "%%")
            return text + f" (default: {shown or 'none'})"
        if action.default is False and action.nargs == 0:
            return text + " (default: off)"
        return text + " (default: %(default)s)"


#: the main help page
MAIN_DESCRIPTION = """\
A planar 2-DOF parallel manipulator with three actuated 2R chains, a computed-torque
controller (CTC) and the robust adaptive fuzzy sliding-mode synchronous controller
(RAFSMSC), as FMI 2.0 (and FMI 3.0) co-simulation FMUs run by an fmpy-based SSP master."""
MAIN_EPILOG = """\
quick start:
  rapm-cosim paper --out out/paper        # builds ./fmus if needed, runs the paper's comparison
  rapm-cosim run rose-rafsmsc --scenario uncertain --out out/run
  rapm-cosim run rose-ctc --fmu plant=RapmPlantNative.fmu --out out/native

Run 'rapm-cosim COMMAND --help' for a command's options and examples.
Exit codes: 0 done, 1 a run failed (partial results kept), 2 invalid input."""


#: subcommand -> (one-line help, examples)
PAGES: dict[str, tuple[str, str]] = {
    "simulate": ("one in-process closed-loop run (no FMI)",
                 "  rapm-cosim simulate --controller rafsmsc --scenario uncertain --out out/sim\n"
                 "  rapm-cosim simulate --controller ctc --scenario offset --stop-time 1 --out out/ctc-offset"),
    "compare": ("every controller and ablation in every scenario (in process), metrics table",
                "  rapm-cosim compare --out out/compare\n"
                "  rapm-cosim compare --out out/quick --stop-time 1"),
    "build": ("build the FMUs and the shipped .ssd systems into one folder",
              "  rapm-cosim build\n"
              "  rapm-cosim build --out /shared/fmus\n"
              "  rapm-cosim build --fmi-version 3   # the FMI 3.0 builds, <model>-fmi3.fmu, beside them"),
    "run": ("co-simulate a shipped system, an .ssd/.ssp or one .fmu alone with the fmpy master",
            "  rapm-cosim run rose-rafsmsc --scenario uncertain --out out/run\n"
            "  rapm-cosim run rose-ctc --fmu plant=RapmPlantNative.fmu --out out/native\n"
            "  rapm-cosim run rose-rafsmsc-native --scenario offset --out out/all-native   # any system 'build' writes\n"
            "  rapm-cosim run fmus/rose-ctc-offset.ssd --algorithm jacobi --out out/jacobi\n"
            "  rapm-cosim run rose-ctc --param controller.kp_x=400 --stop-time 2 --out out/kp\n"
            "  rapm-cosim run fmus/RoseTrajectory.fmu --out out/alone   # one FMU, its DefaultExperiment"),
    "paper": ("the paper's comparison by co-simulation: results, table, every figure",
              "  rapm-cosim paper --out out/paper\n"
              "  rapm-cosim paper --out out/paper-short --stop-time 1"),
    "export": ("write a self-contained .ssp (system, scenario parameters, FMUs, the step for libcosim, Ecos and "
               "OMSimulator)",
               "  rapm-cosim export rose-rafsmsc --scenario disturbance --out out/rose-rafsmsc-disturbance.ssp\n"
               "  rapm-cosim export fmus/rose-ctc-offset.ssd --out out/rose-ctc-offset.ssp"),
    "check-swap": ("can B.fmu replace A.fmu in the shipped systems? "
                   "(exit 0 yes, 1 no: every blocking difference listed, 2 bad arguments)",
                   "  rapm-cosim check-swap fmus/RapmPlant.fmu fmus/RapmPlantNative.fmu\n"
                   "  rapm-cosim check-swap fmus/RapmPlant.fmu Their.fmu --rename tau_a1=tau1 "
                   "--write-mapping out/their.ssd"),
    "describe": ("a component's ports and parameters: units, defaults, ranges (values are SI)",
                 "  rapm-cosim describe plant\n"
                 "  rapm-cosim describe rafsmsc-sampled\n"
                 "  rapm-cosim describe fmus/RapmPlantNative.fmu"),
    "fuzzy-table": ("(development) build or check the shipped fuzzy control surface",
                    "  rapm-cosim fuzzy-table --check\n"
                    "  rapm-cosim fuzzy-table --regenerate --output /tmp/surface.npz"),
    "study": ("batch studies: Monte Carlo, sweeps, fair comparison, any study file",
              "  rapm-cosim study montecarlo --out out/montecarlo --workers 2\n"
              "  rapm-cosim study sweep --kind h omega --out out/sweep --workers 2\n"
              "  rapm-cosim study fair --out out/fair --workers 2\n"
              "  rapm-cosim study run my_study.toml --out out/mine --scheduler tcp://127.0.0.1:8786"),
    "tune": ("tune the five controllers with one search and one budget (default CMA-ES) per condition (h, omega), "
             ".ssv, held-out fronts, who wins at equal TV(tau)",
             "  rapm-cosim tune --out out/tune --workers 2\n"
             "  rapm-cosim tune --out out/tune-ctc --controller ctc ctc-sampled --condition 0.004 1 --weights 1\n"
             "  rapm-cosim run rose-rafsmsc --parameter-set out/tune/tuned-rafsmsc-h1ms-omega1-w_tv1.ssv "
             "--stop-time 3.14159 --out out/tuned"),
    "tune-check": ("check the tuner's answer: a dense grid for the CTC family, restarts from other seeds for the "
                   "others (within 5 %%, or the report says not converged)",
                   "  rapm-cosim tune-check --out out/tune-check --workers 2\n"
                   "  rapm-cosim tune-check --out out/check-ctc --controller ctc --condition 0.001 1 --weights 1 "
                   "--grid-points 5"),
    "study montecarlo": ("the paper's claim over sampled plants: CTC, RAFSMSC and the ablations on the same draws",
                         "  rapm-cosim study montecarlo --out out/montecarlo --workers 2\n"
                         "  rapm-cosim study montecarlo --out out/mc-quick --runs 5 --controllers ctc rafsmsc"),
    "study sweep": ("sensitivity sweeps (h, omega, noise, payload): median and p95 bands, where each controller breaks",
                    "  rapm-cosim study sweep --out out/sweep --workers 2\n"
                    "  rapm-cosim study sweep --kind h omega --plants 3 --out out/sweep-h-omega"),
    "study fair": ("RAFSMSC against a CTC with its linearised poles (computed from M_e and the gains)",
                   "  rapm-cosim study fair --out out/fair --workers 2"),
    "study grid": ("the h x omega grid over sampled plants: saturation counts, p95, CIs, where RAFSMSC loses",
                   "  rapm-cosim study grid --out out/grid --workers 2\n"
                   "  rapm-cosim study grid --out out/grid-quick --plants 5 --controllers rafsmsc ctc-matched"),
    "study run": ("any study file (.toml or .json; docs/studies/README.md): one row per run, summary, figures",
                  "  rapm-cosim study run docs/studies/example.toml --out out/example\n"
                  "  rapm-cosim study run my_study.toml --out out/mine --scheduler tcp://127.0.0.1:8786"),
    "port-tables": ("(development) the FMU port tables of docs/reference.md, from the interfaces",
                    "  rapm-cosim port-tables\n"
                    "  rapm-cosim port-tables --write docs/reference.md"),
}


def subcommand(name: str) -> dict[str, Any]:
    """The keyword arguments of ``add_parser(name, ...)``: help, description, epilog, formatter.

    Parameters
    ----------
    name : str
        A key of :data:`PAGES`.

    Returns
    -------
    dict[str, Any]
        For ``argparse._SubParsersAction.add_parser``.
    """
    line, examples = PAGES[name]
    return {"help": line, "description": line[0].upper() + line[1:] + ".",
            "epilog": "examples:\n" + examples, "formatter_class": HelpFormatter}
