"""The modules of sphbc import one way: each from its own floor or a lower one (README "Layout"), with no\ncircles."""
import ast
import functools
import pathlib

import sphbc

ROOT = pathlib.Path(sphbc.__file__).parent
FLOORS = [                                       # top to bottom, as the README's table; a module by its first part
    {"__main__", "cli", "verify"},                                                          # command line
    {"case"},                                                                               # case files
    {"simulation", "steady", "step_control", "result", "quantities"},                       # running
    {"assembly", "distributed", "newton", "system", "control_volume", "faces", "stability", "heat_flow"},  # system
    {"problem", "discretisation"},                                                          # the problem
    {"operators", "closures", "conditions", "stencils", "integrators", "ode", "materials", "particles", "geometry",
     "references", "voronoi", "standards", "cavities"},                                     # the pieces
    {"communicator", "linear_solvers", "kernels", "neighbours", "callables", "analytic", "registry", "io",
     "expressions", "messages", "frozen", "parallel", "polynomials", "report", "_core"},     # foundations
]
FLOOR = {name: level for level, names in enumerate(FLOORS) for name in names}


@functools.cache
def imports():
    """{module (dotted, under sphbc): set of sphbc modules it imports}, read from the source."""
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        module = parts[:-1] if parts[-1] == "__init__" else parts
        package = module if parts[-1] == "__init__" else module[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package[:len(package) - node.level + 1]
                if node.module:
                    found.add(base + tuple(node.module.split(".")))
                else:
                    found.update(base + (alias.name,) for alias in node.names)
        out[".".join(module)] = {".".join(m) for m in found if m and m != ("__version__",)}
    return out


def test_every_module_has_a_floor():
    assert {m.split(".")[0] for m in imports() if m} <= set(FLOOR)


def test_imports_go_down_or_stay_on_the_floor():
    upward = [(m, d) for m, deps in imports().items() if m for d in deps
              if FLOOR[d.split(".")[0]] < FLOOR[m.split(".")[0]]]
    assert not upward, f"modules importing from a higher floor: {upward}"


def test_no_import_circles():
    modules = imports()
    graph = {m: {d for d in deps if d in modules} for m, deps in modules.items()}
    state = {}

    def visit(m, path):
        if state.get(m) == "open":
            raise AssertionError(f"import circle: {' -> '.join(path + [m])}")
        if state.get(m) is None:
            state[m] = "open"
            for d in graph[m]:
                visit(d, path + [m])
            state[m] = "done"

    for m in graph:
        visit(m, [])


def test_the_problem_knows_no_system_and_the_time_loop_no_mpi():
    deps = imports()
    assert not {"system", "newton", "heat_flow", "assembly"} & deps["problem"]
    assert not {"distributed", "communicator"} & deps["simulation"]
    assert not {"distributed"} & deps["integrators"]
