"""The application: shipped systems, runs, export, comparison, paper, plots, check-swap, the CLI.

May import every other layer. Only the command line (:mod:`rapm_cosim.app.cli` and its
``cli_*`` modules) prints to the user and chooses exit codes; the other modules return results
or raise the package's exceptions.
"""
