"""The ``sphbc`` command: its arguments, and the commands run, list and verify."""
import argparse
import importlib.resources
import logging
import pathlib
import re
import shlex
import signal
import sys

from .. import __version__, io
from ..case import Case, CaseError, read
from ..registry import GROUPS, available
from ..integrators import StabilityError
from ..linear_solvers import petsc
from ..communicator import launched_rank, world
from .run import Run, Steady, header, report, same_case


def default_case_text():
    return (importlib.resources.files("sphbc") / "data" / "plate_robin.toml").read_text(encoding="utf-8")


def command_run(args):
    comm = world()
    case = comm.collective(lambda: Case(read(args.case) if args.case else read(text=default_case_text()),
                                         n_threads=args.threads))
    same_case(comm, case)
    if args.output:
        case.output["folder"] = args.output
    folder = pathlib.Path(case.output["folder"])
    missing = io.missing_extras(case.output["vtu"], case.output["png"] or case.report is not None)
    if case.report is not None and case.report["resolutions"] and comm.size > 1:
        raise CaseError("[report] resolutions run on one rank: run the study without mpiexec, or remove resolutions")
    if missing:
        raise CaseError("this case writes outputs that need packages not installed: " + "; ".join(missing)
                        + ". Install them (pip install \"sphbc[all]\") or switch those outputs off in [output]")
    comm.collective(lambda: io.prepare_folder(folder))
    if not args.quiet and launched_rank() == 0:
        print(header(case), flush=True)
    if case.steady:
        if args.restart:
            raise CaseError("--restart continues a transient run; a steady case ([time] steady = true) has no "
                            "checkpoints: run it without --restart")
        return report(case, Steady(case, folder), folder, args.quiet)
    run = Run(case, folder, quiet=args.quiet, checkpoint_every=args.checkpoint_every)
    if args.restart:
        run.restore(args.restart)
    try:
        done = run.advance(max_steps=args.stop_after_steps)
    except KeyboardInterrupt:
        if run.main:
            print(f"\ninterrupted at t = {run.sim.integrator.t:.6g}; continue with: "
                  f"{continue_command(args.argv, run.checkpoint_path)}", file=sys.stderr)
        return 130
    except StabilityError as exc:
        raise StabilityError(f"{exc}. The last good state (t = {run.sim.integrator.t:.6g}) is in "
                             f"{run.checkpoint_path}") from None
    if not done:
        if run.main:
            print(f"stopped after {args.stop_after_steps} steps; checkpoint {run.checkpoint_path}", file=sys.stderr)
        return 0
    return report(case, run, folder, args.quiet)


def continue_command(argv, checkpoint):
    """The command line that continues an interrupted run: the same arguments, ``--restart checkpoint``."""
    kept, skip = [], False
    for word in argv:
        if skip:
            skip = False
        elif word in ("--restart", "--stop-after-steps"):
            skip = True
        elif not word.startswith(("--restart=", "--stop-after-steps=")):
            kept.append(word)
    return shlex.join(["sphbc"] + kept + ["--restart", str(checkpoint)])


def command_list(args):
    for kind in GROUPS:
        print(f"{kind}: {', '.join(available(kind))}")
    return 0


def command_verify(args):
    if args.suite == "iso10211":
        return _conformity()
    from ..verify import run_all
    rows = run_all()
    print(f"{'case':<18} {'closure':<10} {'dx':>7} {'max error':>10} {'bound':>9} {'result':>6} {'s':>5}")
    failed = 0
    for name, description, closure, dx, error, bound, seconds in rows:
        ok = error <= bound
        failed += not ok
        print(f"{name:<18} {closure:<10} {dx:>7.4f} {error:>10.3e} {bound:>9.1e} {'ok' if ok else 'FAIL':>6} "
              f"{seconds:>5.1f}")
    print(f"{len(rows) - failed} passed, {failed} failed")
    return 1 if failed else 0


def _conformity():
    """The standards' validation cases as a conformity table; 1 if a row fails."""
    from ..verify import iso10211_suite
    rows = iso10211_suite()
    print(f"{'case':<25} {'quantity':<38} {'value':>11} {'reference':>10} {'tolerance':>9} {'result':>6}")
    failed = 0
    for case, quantity, value, reference, tolerance, _ in rows:
        ok = abs(value - reference) <= tolerance
        failed += not ok
        print(f"{case:<25} {quantity:<38} {value:>11.4g} {reference:>10.4g} {tolerance:>9.2g} "
              f"{'pass' if ok else 'FAIL':>6}")
    print(f"{len(rows) - failed} passed, {failed} failed")
    return 1 if failed else 0


def parser():
    top = argparse.ArgumentParser(prog="sphbc", description="SPH heat conduction with Dirichlet, Neumann and "
                                  "Robin boundary conditions.")
    top.add_argument("--version", action="version", version=f"sphbc {__version__}")
    sub = top.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a case file (default: a 2D plate with Robin edges)",
                         description="Run CASE.toml (see examples/*.toml), or without it the default case: a 2D "
                         "plate with Robin edges at Bi = 1 against its analytical solution.")
    run.add_argument("case", nargs="?", help="TOML case file")
    run.add_argument("-o", "--output", help="output folder (default: the case's, else ./sphbc-output)")
    run.add_argument("-q", "--quiet", action="store_true", help="no table, no progress bar, warnings only")
    run.add_argument("-v", "--verbose", action="store_true", help="log every file written and checkpoint")
    run.add_argument("--threads", type=int, help="threads of the compiled loops (default: the CPUs, "
                     "shared by the MPI ranks on a node)")
    run.add_argument("--restart", help="continue from a checkpoint file written by an interrupted run")
    run.add_argument("--checkpoint-every", type=float, help="seconds between checkpoints (default 60)")
    run.add_argument("--stop-after-steps", type=int, help=argparse.SUPPRESS)   # tests: interrupt deterministically
    run.set_defaults(handler=command_run)
    lst = sub.add_parser("list", help="list every available plug-in, entry points included")
    lst.set_defaults(handler=command_list)
    ver = sub.add_parser("verify", help="run the verification cases against analytical solutions, or the "
                         "standards' validation cases")
    ver.add_argument("--suite", choices=("analytic", "iso10211"), default="analytic",
                     help="analytic (default): closed-form transients; iso10211: ISO 10211 cases 1 and 2 and the "
                     "ISO 10077-2 D.4 window frame against their tables, a conformity table")
    ver.set_defaults(handler=command_verify)
    return top


def petsc_split(argv):
    """(sphbc's arguments, PETSc's): PETSc options are single-dash words with an underscore (-ksp_type cg,
    -pc_type hypre, -ksp_monitor) and all that follows the first of them."""
    first = next((k for k, word in enumerate(argv) if re.fullmatch(r"-[a-z]+_\w+", word)), len(argv))
    return argv[:first], argv[first:]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    argv, petsc_options = petsc_split(argv)
    args = parser().parse_args(argv)
    args.argv = argv
    logging.basicConfig(level=logging.INFO if getattr(args, "verbose", False) else logging.WARNING,
                        format="%(levelname)s: %(message)s")
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if petsc_options:
            petsc(petsc_options)
        return args.handler(args)
    except ValueError as exc:            # CaseError and StabilityError included
        if launched_rank() == 0:         # every rank of a distributed run raises it; one says it
            print(f"sphbc: error: {exc}", file=sys.stderr)
        return 2
