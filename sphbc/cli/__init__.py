"""The ``sphbc`` command: run a case, list the plug-ins, verify against analytical solutions.

The modules: ``commands`` (the arguments and the commands; its :func:`main` is the console script) and ``run``
(a case run with its outputs, checkpoints and interrupts, and what it prints).
"""
from .commands import (command_list, command_run, command_verify, continue_command, default_case_text, main, parser,
                       petsc_split)
from .run import HEAT_UNITS, Outputs, Run, Steady, balance_table, fingerprint, header, report, same_case

__all__ = ["HEAT_UNITS", "Outputs", "Run", "Steady", "balance_table", "command_list", "command_run", "command_verify",
           "continue_command", "default_case_text", "fingerprint", "header", "main", "parser", "petsc_split", "report",
           "same_case"]
