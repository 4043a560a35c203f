"""TOML case files: geometry, material, initial field, source, conditions per tag, numerics, time, output.

A case names what its run uses: nothing defaults unseen (a transient needs the conductivity, density, heat
capacity and ``initial``; a steady one, ``[time] steady = true``, the conductivity). Values are in SI units; a
mesh drawn in another unit of length says so (``[geometry] unit = "mm"``).

Values may be numbers or expressions of x, y, z and t (``"1 + 0.5*sin(pi*x)"``), parsed into a
whitelisted syntax tree (numbers, those names, arithmetic, comparisons and a few numpy functions),
never evaluated with bare ``eval``. Every error names the offending key; typos get a suggestion.
See ``examples/*.toml``.
"""
import ast
import difflib
import pathlib
import sys

import numpy as np

from . import expressions, geometry
from .conditions import ContactResistance
from .geometry import mesh as meshes
from .particles import ParticleSet
from .registry import available, get
from .problem import HeatProblem
from .references import REFERENCES

if sys.version_info >= (3, 11):
    import tomllib
else:   # pragma: no cover
    import tomli as tomllib


class CaseError(ValueError):
    """A case file that cannot be used; the message names the key and how to fix it."""


def expression(text, dim, key, temperature=False):
    """:func:`sphbc.expressions.expression`, its ValueError turned into a CaseError (it names ``key``)."""
    try:
        return expressions.expression(text, dim, key, temperature)
    except ValueError as exc:
        raise CaseError(str(exc)) from None


def _check_keys(table, allowed, where, required=()):
    if not isinstance(table, dict):
        raise CaseError(f"[{where}] must be a table; got {table!r}")
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1)
            raise CaseError(f"unknown key {key!r} in [{where}]" + (f"; did you mean {hint[0]!r}?" if hint else
                            f"; allowed: {', '.join(sorted(allowed))}"))
    for key in required:
        if key not in table:
            raise CaseError(f"[{where}] needs the key {key!r}")


def _choice(value, options, key):
    """``value`` if it is one of the names ``options``; else CaseError with the closest name."""
    if not isinstance(value, str) or value not in options:
        hint = difflib.get_close_matches(value, options, n=1) if isinstance(value, str) else []
        raise CaseError(f"{key} {value!r} is unknown" + (f"; did you mean {hint[0]!r}?" if hint else "")
                        + f" (available: {', '.join(options)})")
    return value


def _number(value, key, positive=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise CaseError(f"{key} must be a finite number; got {value!r}")
    if integer and int(value) != value:
        raise CaseError(f"{key} must be an integer; got {value!r}")
    if positive and value <= 0:
        raise CaseError(f"{key} must be positive; got {value!r}")
    return int(value) if integer else float(value)


def _vector(value, key, dim=None):
    if not isinstance(value, list) or not value or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                          for v in value):
        raise CaseError(f"{key} must be a list of numbers; got {value!r}")
    if dim is not None and len(value) != dim:
        raise CaseError(f"{key} must have {dim} entries; got {len(value)}")
    return [float(v) for v in value]


def _value(value, dim, key, temperature=False):
    """A number stays a number; a string becomes an expression f(x, t) (f(x, t, T) where ``temperature``
    allows T), or a number if it is constant (so that, for example, a constant Robin h keeps the operator
    time-independent)."""
    if isinstance(value, str):
        f = expression(value, dim, key, temperature)
        return f if f.variables else float(f(np.zeros((1, dim)), 0.0)[0])
    return _number(value, key)


GEOMETRY_KEYS = {"line": ("x0", "x1", "dx"), "box": ("lower", "upper", "dx"), "disc": ("center", "radius", "dx"),
                 "annulus": ("center", "r_inner", "r_outer", "dx"), "ball": ("center", "radius", "dx"),
                 "polygon": ("outer", "dx"), "mesh": ("path", "dx"), "csg": ("parts", "expression", "dx"),
                 "points": ("path",), "file": ("path",)}
GEOMETRY_OPTIONS = {"polygon": ("holes", "tags", "relax"),
                    "mesh": ("tags", "tag_where", "feature_angle", "relax", "unit"),
                    "csg": ("relax",), "points": ("dx",), "file": ("dx",)}
# parts of a csg geometry: the shape class, its required and optional keys
PARTS = {"box": ("Box", ("lower", "upper"), ("tag",)), "disc": ("Disc", ("center", "radius"), ("tag",)),
         "polygon": ("Polygon", ("outer",), ("holes", "tag")), "sphere": ("Sphere", ("center", "radius"), ("tag",)),
         "cylinder": ("Cylinder", ("p0", "p1", "radius"), ("tag",)), "mesh": ("Mesh", ("path",), ("tag", "unit"))}


def _ring(value, key):
    if not isinstance(value, list) or len(value) < 3:
        raise CaseError(f"{key} must be a list of at least 3 [x, y] vertices; got {value!r}")
    return [_vector(v, f"{key}[{k}]", 2) for k, v in enumerate(value)]


def _rings(value, key):
    if not isinstance(value, list):
        raise CaseError(f"{key} must be a list of vertex lists (one per hole); got {value!r}")
    return [_ring(r, f"{key}[{k}]") for k, r in enumerate(value)]


def _ring_tags(value, key):
    """Polygon tags: a list with, per ring, a string or a list of strings (one per edge)."""
    ok = isinstance(value, list) and all(isinstance(t, str) or (isinstance(t, list) and all(isinstance(e, str)
                                                                                           for e in t)) for t in value)
    if not ok:
        raise CaseError(f"{key} must be a list with one entry per ring (outer first): a tag or a list of tags, one "
                        f"per edge; got {value!r}")
    return value


def _flag(value, key):
    if not isinstance(value, bool):
        raise CaseError(f"{key} must be true or false; got {value!r}")
    return value


def _group_tags(value, key):
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise CaseError(f"{key} must be a table of physical group = tag (strings); got {value!r}")
    return value


def _tag_where(table, key):
    """Triangle tags from a table of tag = expression of x, y, z (the triangle's centroid): the first true one."""
    if not isinstance(table, dict) or not table or not all(isinstance(v, str) for v in table.values()):
        raise CaseError(f"{key} must be a table of tag = expression of x, y, z (true on the triangles of that tag), "
                        f"e.g. base = \"y < 1e-6\"; got {table!r}")
    tests = [(tag, expression(text, 3, f"{key}.{tag}")) for tag, text in table.items()]

    def tags(centroids, normals):
        out = np.full(len(centroids), None, dtype=object)
        for tag, test in reversed(tests):
            out[np.broadcast_to(test(centroids, 0.0), (len(centroids),)) != 0] = tag
        return out

    return tags


def _part(name, table, base):
    """One named part of a csg geometry as a sphbc.geometry shape."""
    where = f"geometry.parts.{name}"
    if not isinstance(table, dict) or "type" not in table:
        raise CaseError(f"[{where}] must be a table with a 'type' ({', '.join(PARTS)})")
    kind = _choice(table["type"], list(PARTS), f"{where}.type")
    cls, needed, optional = PARTS[kind]
    _check_keys(table, {"type", "material", *needed, *optional}, where, required=needed)
    args = {}
    for key in (*needed, *optional):
        if key not in table:
            continue
        value, k = table[key], f"{where}.{key}"
        if key == "radius":
            args[key] = _number(value, k, positive=True)
        elif key == "outer":
            args[key] = _ring(value, k)
        elif key == "holes":
            args[key] = _rings(value, k)
        elif key == "tag":
            if not isinstance(value, str) or not value:
                raise CaseError(f"{k} must be a non-empty string; got {value!r}")
            args[key] = value
        elif key == "path":
            args["mesh"] = str(base / value)
        elif key == "unit":
            args[key] = str(value)
        else:
            args[key] = _vector(value, k)
    shape = getattr(geometry, cls)(**args)
    if "material" not in table:
        return shape
    try:
        return shape.of(table["material"])
    except ValueError as exc:
        raise CaseError(f"{where}.{exc}") from None


def _csg(expression_text, parts, base):
    """The shape of an expression of part names with |, & and - (and parentheses)."""
    if not isinstance(parts, dict) or not parts:
        raise CaseError("geometry.parts must be a table of named parts, e.g. [geometry.parts.plate]")
    shapes = {name: _part(name, table, base) for name, table in parts.items()}
    try:
        tree = ast.parse(str(expression_text).strip(), mode="eval").body
    except SyntaxError:
        raise CaseError(f"geometry.expression {expression_text!r} is not an expression of part names with "
                        f"|, & and -") from None
    operators = {ast.BitOr: "__or__", ast.BitAnd: "__and__", ast.Sub: "__sub__"}

    def build(node):
        if isinstance(node, ast.Name):
            if node.id not in shapes:
                hint = difflib.get_close_matches(node.id, list(shapes), n=1)
                raise CaseError(f"geometry.expression names the part {node.id!r}, which is not in [geometry.parts]"
                                + (f"; did you mean {hint[0]!r}?" if hint else f" (parts: {', '.join(shapes)})"))
            return shapes[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in operators:
            return getattr(build(node.left), operators[type(node.op)])(build(node.right))
        raise CaseError(f"geometry.expression may use part names, |, &, - and parentheses only; got {expression_text!r}")

    return build(tree)


def _source(kind, table, base):
    """What a mesh or csg geometry is made from, read or built once for the estimate and the particles."""
    if kind == "mesh":
        return meshes.read_mesh(str(base / table["path"]))
    if kind == "csg":
        return _csg(table["expression"], table["parts"], base)
    return None


def load_particles(path, dx=None):
    """A ParticleSet from .npz (arrays x, volume[, boundary, normal, tag, dx, face_particle, face_tag,
    face_normal[, face_area]]: what sphbc writes) or .csv (header x[,y[,z]],volume,boundary,nx[,ny[,nz]],tag); see the
    README for both formats."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CaseError(f"geometry.path: no file {str(path)!r}")
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            missing = {"x", "volume"} - set(data.files)
            if missing:
                raise CaseError(f"geometry.path: {path.name} lacks the arrays {sorted(missing)}")
            arrays = {k: data[k] for k in data.files}
        face_keys = ("face_particle", "face_tag", "face_normal")
        present = [k for k in face_keys if k in arrays]
        if present and len(present) < 3:
            raise CaseError(f"geometry.path: {path.name} has {', '.join(present)} but not "
                            f"{', '.join(sorted(set(face_keys) - set(present)))}; a face table needs all three")
        faces = tuple(arrays[k] for k in face_keys) + ((arrays["face_area"],) if "face_area" in arrays else ()) \
            if present else None
        return ParticleSet(arrays["x"], arrays["volume"], boundary=arrays.get("boundary"),
                           normals=arrays.get("normal"), tags=arrays.get("tag"),
                           dx=float(arrays["dx"]) if "dx" in arrays else dx, faces=faces)
    if path.suffix == ".csv":
        table = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
        names = table.dtype.names or ()
        axes = [a for a in "xyz" if a in names]
        need = set(axes) | {"volume", "boundary", "tag"} | {f"n{a}" for a in axes}
        if not axes or need - set(names):
            raise CaseError(f"geometry.path: {path.name} needs the columns {sorted(need) if axes else 'x, ...'}")
        x = np.stack([table[a] for a in axes], axis=1)
        normals = np.stack([table[f"n{a}"] for a in axes], axis=1)
        tags = np.array(["" if t is None else str(t) for t in table["tag"]], dtype=object)
        return ParticleSet(x, table["volume"], boundary=table["boundary"].astype(bool), normals=normals,
                           tags=tags, dx=dx)
    raise CaseError(f"geometry.path: use a .npz or .csv particle file; got {path.name}")


def load_cloud(path, dx=None):
    """:func:`sphbc.geometry.from_points` of a .npz (array x[, volume]) or .csv (columns x, y[, z][, volume])."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CaseError(f"geometry.path: no file {str(path)!r}")
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            if "x" not in data.files:
                raise CaseError(f"geometry.path: {path.name} lacks the array 'x' (positions)")
            x, volume = data["x"], data["volume"] if "volume" in data.files else None
    elif path.suffix == ".csv":
        table = np.genfromtxt(path, delimiter=",", names=True)
        names = table.dtype.names or ()
        axes = [a for a in "xyz" if a in names]
        if len(axes) < 2:
            raise CaseError(f"geometry.path: {path.name} needs the columns x, y[, z] (and optionally volume)")
        x = np.stack([table[a] for a in axes], axis=1)
        volume = table["volume"] if "volume" in names else None
    else:
        raise CaseError(f"geometry.path: use a .npz or .csv point file; got {path.name}")
    return geometry.from_points(x, dx=dx, volumes=volume)


def _generate(kind, table, base, source):
    """The ParticleSet of a checked [geometry] table (``source``: see :func:`_source`)."""
    dx = _number(table["dx"], "geometry.dx", positive=True) if "dx" in table else None
    relax = _flag(table.get("relax", False), "geometry.relax")
    if kind == "file":
        return load_particles(base / table["path"], dx)
    if kind == "points":
        return load_cloud(base / table["path"], dx)
    if kind == "line":
        return geometry.line(_number(table["x0"], "geometry.x0"), _number(table["x1"], "geometry.x1"), dx)
    if kind == "box":
        return geometry.box(_vector(table["lower"], "geometry.lower"), _vector(table["upper"], "geometry.upper"), dx)
    if kind == "annulus":
        return geometry.annulus(_vector(table["center"], "geometry.center", 2),
                                _number(table["r_inner"], "geometry.r_inner", positive=True),
                                _number(table["r_outer"], "geometry.r_outer", positive=True), dx)
    if kind in ("disc", "ball"):
        return getattr(geometry, kind)(_vector(table["center"], "geometry.center", 2 if kind == "disc" else 3),
                                       _number(table["radius"], "geometry.radius", positive=True), dx)
    if kind == "polygon":
        tags = _ring_tags(table["tags"], "geometry.tags") if "tags" in table else None
        return geometry.polygon(_ring(table["outer"], "geometry.outer"), dx, holes=_rings(table.get("holes", []),
                                "geometry.holes"), tags=tags, relax=relax)
    if kind == "mesh":
        if "tags" in table and "tag_where" in table:
            raise CaseError("[geometry] takes tags (physical groups of a .msh) or tag_where (expressions), not both")
        tags = _group_tags(table["tags"], "geometry.tags") if "tags" in table else \
            _tag_where(table["tag_where"], "geometry.tag_where") if "tag_where" in table else None
        return geometry.from_mesh(source, dx, tags=tags, relax=relax, unit=table.get("unit", "m"),
                                  feature_angle=_number(table.get("feature_angle", 30.0), "geometry.feature_angle"))
    return source.particles(dx, relax=relax)


def build_bodies(table, base):
    """The particles of [geometry] type = "bodies": one geometry table per material in [geometry.bodies.NAME],
    joined where they touch (:func:`sphbc.geometry.bodies`)."""
    _check_keys(table, {"type", "bodies", "perturb", "seed"}, "geometry", required=("bodies",))
    parts = table["bodies"]
    if not (isinstance(parts, dict) and len(parts) >= 2 and all(isinstance(p, dict) for p in parts.values())):
        raise CaseError("[geometry] of type 'bodies' needs two or more tables [geometry.bodies.MATERIAL], each a "
                        "geometry (e.g. type = \"box\")")
    sets = []
    for name, part in parts.items():
        if part.get("type") == "bodies":
            raise CaseError(f"[geometry.bodies.{name}] cannot itself be of type 'bodies'")
        try:
            ps = build_particles(part, base)
            sets.append(ParticleSet(ps.x, ps.volume, ps.is_boundary, dx=ps.dx, faces=ps.faces, material=name))
        except ValueError as exc:
            raise CaseError(f"[geometry.bodies.{name}]: {exc}") from None
    try:
        return geometry.bodies(*sets)
    except ValueError as exc:
        raise CaseError(f"[geometry] of type 'bodies': {exc}") from None


def build_particles(table, base=pathlib.Path(".")):
    if isinstance(table, dict) and table.get("type") == "bodies":
        return _perturbed(build_bodies(table, base), table)
    keys = {k for v in GEOMETRY_KEYS.values() for k in v} | {k for v in GEOMETRY_OPTIONS.values() for k in v}
    _check_keys(table, keys | {"type", "perturb", "seed"}, "geometry", required=("type",))
    kind = _choice(table["type"], list(GEOMETRY_KEYS) + ["bodies"], "geometry.type")
    needed, optional = GEOMETRY_KEYS[kind], GEOMETRY_OPTIONS.get(kind, ())
    extra = set(table) - set(needed) - set(optional) - {"type", "perturb", "seed"}
    if extra:
        raise CaseError(f"[geometry] of type {kind!r} takes {', '.join(needed + optional)}; "
                        f"remove {', '.join(sorted(extra))}")
    for key in needed:
        if key not in table:
            raise CaseError(f"[geometry] of type {kind!r} needs the key {key!r}")
    try:
        ps = _generate(kind, table, base, _source(kind, table, base))    # the builders refuse too many particles
    except CaseError:
        raise
    except ValueError as exc:
        raise CaseError(f"[geometry]: {exc}") from None
    return _perturbed(ps, table)


def _perturbed(ps, table):
    """The particles disordered as [geometry] perturb and seed ask (unchanged without them)."""
    if "perturb" in table:
        eps = _number(table["perturb"], "geometry.perturb")
        seed = _number(table.get("seed", 0), "geometry.seed", integer=True)
        try:
            ps = ps.perturbed(eps, seed)
        except ValueError as exc:
            raise CaseError(f"geometry.perturb: {exc}") from None
    return ps


BUILT_IN_CONDITIONS = {"dirichlet": (("value",), ()), "neumann": (("q",), ()), "robin": (("h", "T_inf"), ()),
                       "radiation": (("emissivity", "T_env"), ("sigma", "h", "T_inf"))}   # (required, optional)


def build_condition(name, table, dim):
    where = f"boundary.{name}"
    if not isinstance(table, dict) or "type" not in table:
        raise CaseError(f"[{where}] must be a table with a 'type' (one of {', '.join(available('boundary_condition'))})")
    kind = _choice(table["type"], available("boundary_condition"), f"{where}.type")
    params = {k: v for k, v in table.items() if k != "type"}
    if kind in BUILT_IN_CONDITIONS:
        required, optional = BUILT_IN_CONDITIONS[kind]
        _check_keys(params, set(required) | set(optional) | {"closure"}, where, required=required)
    if "closure" in params:
        _choice(params["closure"], available("closure"), f"{where}.closure")
    kwargs = {k: (v if k == "closure" else _value(v, dim, f"{where}.{k}")) for k, v in params.items()}
    try:
        return get("boundary_condition", kind, **kwargs)
    except TypeError as exc:
        raise CaseError(f"[{where}]: {exc}") from None
    except ValueError as exc:
        raise CaseError(f"[{where}]: {exc}") from None


PROPERTIES = {"conductivity": "W/(m K)", "density": "kg/m^3", "heat_capacity": "J/(kg K)"}   # [material], SI


def _needed(case, steady):
    """The [material] table, once the case is seen to name what its run uses: the conductivity always, and the
    density, the heat capacity and the initial field in a transient run (nothing defaults to 1 or 0 unseen)."""
    run = "a steady case" if steady else "a transient case (steady = true in [time] for the steady state)"
    needed = ["conductivity"] if steady else list(PROPERTIES)
    material = case.get("material")
    if material is None:
        raise CaseError(f"the case has no [material]: {run} needs " + ", ".join(f"{k} ({PROPERTIES[k]})"
                        for k in needed) + " there, e.g. [material] conductivity = 1.0")
    _check_keys(material, set(PROPERTIES), "material")
    missing = [k for k in needed if k not in material]
    if missing:
        raise CaseError(f"[material] needs {' and '.join(repr(k) for k in missing)} ("
                        + ", ".join(PROPERTIES[k] for k in missing) + f"): {run} uses them")
    if not steady and "initial" not in case:
        raise CaseError("the case has no 'initial' (the temperature at t = 0): a transient case needs it, a number or "
                        "an expression of x, y, z, as a top-level key before the first [section]")
    return {k: material[k] for k in PROPERTIES if k in material}


SECTIONS = {"name", "geometry", "material", "initial", "source", "boundary", "interfaces", "numerics", "time",
            "output", "reference"}


def read(path=None, text=None):
    """The case as a dict, from a TOML file or string; CaseError on syntax errors."""
    if text is None:
        path = pathlib.Path(path)
        if not path.is_file():
            raise CaseError(f"no case file {str(path)!r}")
        text = path.read_text(encoding="utf-8")
    try:
        case = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path or 'case'} is not valid TOML: {exc}") from None
    _check_keys(case, SECTIONS, "case file (top level)", required=("geometry", "boundary", "time"))
    case["_text"] = text
    case["_base"] = str(pathlib.Path(path).resolve().parent) if path else "."
    return case


class Case:
    """A validated case: the particles, the problem, the run settings (``steady``, or ``t_end`` and the output
    times) and the outputs it asks for."""

    def __init__(self, case, n_threads=None):
        self.text = case.get("_text", "")
        self.name = str(case.get("name", "case"))
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise CaseError(f"name {self.name!r} must be letters, digits, '-' and '_' (it names the output files)")
        timing = case["time"]
        _check_keys(timing, {"steady", "t_end", "output_times", "n_outputs"}, "time")
        self.steady = _flag(timing.get("steady", False), "time.steady")
        material = _needed(case, self.steady)
        self.particles = ps = build_particles(case["geometry"], pathlib.Path(case.get("_base", ".")))
        dim = ps.dim
        props = {k: self._material(v, f"material.{k}") for k, v in material.items()}
        numerics = case.get("numerics", {})
        _check_keys(numerics, {"kernel", "hdx", "laplacian", "closure", "integrator", "dt", "rtol", "atol",
                               "linear_solver", "order"}, "numerics")
        order = _number(numerics.get("order", 2), "numerics.order", integer=True)
        for kind in ("kernel", "laplacian", "closure", "integrator", "linear_solver"):
            if kind in numerics:
                _choice(numerics[kind], available(kind), f"numerics.{kind}")
        boundary = case["boundary"]
        if not isinstance(boundary, dict):
            raise CaseError("[boundary] must hold one table per boundary tag, e.g. [boundary.xmin]")
        unknown = sorted(set(boundary) - set(ps.tag_names))
        if unknown:
            hint = difflib.get_close_matches(unknown[0], ps.tag_names, n=1)
            raise CaseError(f"[boundary.{unknown[0]}]: the geometry has no tag {unknown[0]!r}"
                            + (f"; did you mean {hint[0]!r}?" if hint else "") + f" (tags: {', '.join(ps.tag_names)})")
        missing = sorted(set(ps.tag_names) - set(boundary))
        if missing:
            raise CaseError(f"[boundary] has no condition for the tags {missing}; add [boundary.{missing[0]}]")
        conditions = {tag: build_condition(tag, table, dim) for tag, table in boundary.items()}
        source = case.get("source")
        if isinstance(source, dict):
            source = {m: _value(v, dim, f"source.{m}", temperature=True) for m, v in source.items()}
        elif source is not None:
            source = _value(source, dim, "source", temperature=True)
        interfaces = self._interfaces(case.get("interfaces", {}))
        try:
            self.problem = HeatProblem(
                ps, initial=self._at_particles(case.get("initial", 0.0), "initial"), source=source,
                boundary=conditions, kernel=numerics.get("kernel", "cubic_spline"),
                hdx=_number(numerics["hdx"], "numerics.hdx", positive=True) if "hdx" in numerics else None,
                laplacian=numerics.get("laplacian"), closure=numerics.get("closure"), order=order,
                linear_solver=numerics.get("linear_solver", "auto"), interfaces=interfaces,
                n_threads=n_threads, **props)
        except CaseError:
            raise
        except ValueError as exc:
            raise CaseError(str(exc)) from None
        self.integrator = numerics.get("integrator", "backward_euler")
        self.dt = None if "dt" not in numerics else _number(numerics["dt"], "numerics.dt", positive=True)
        self.tolerances = {k: _number(numerics[k], f"numerics.{k}") for k in ("rtol", "atol") if k in numerics}
        if self.tolerances and self.dt is not None:
            raise CaseError("[numerics] takes dt (uniform steps) or rtol/atol (adaptive steps of an implicit "
                            "integrator), not both")
        self._times(timing, numerics)
        output = case.get("output", {})
        _check_keys(output, {"folder", "vtu", "npz", "png", "probes", "checkpoint_every", "temperature_unit"},
                    "output")
        unit = output.get("temperature_unit", "K")
        if not (isinstance(unit, str) and 0 < len(unit) <= 8):
            raise CaseError(f"output.temperature_unit must be a short name such as \"K\" or \"°C\"; got {unit!r}")
        self.output = {"folder": str(output.get("folder", "sphbc-output")), "vtu": bool(output.get("vtu", True)),
                       "temperature_unit": unit,
                       "npz": bool(output.get("npz", True)), "png": bool(output.get("png", True)),
                       "checkpoint_every": _number(output.get("checkpoint_every", 60.0), "output.checkpoint_every",
                                                   positive=True)}
        probes = output.get("probes", [])
        if not isinstance(probes, list):
            raise CaseError("output.probes must be a list of points, e.g. [[0.5, 0.5]]")
        self.probes = np.array([_vector(p, f"output.probes[{i}]", dim) for i, p in enumerate(probes)]).reshape(-1, dim)
        self.reference = self._reference(case.get("reference"))

    def _times(self, timing, numerics):
        """t_end and the output times of a transient [time] (t = 0 first); a steady one takes no times."""
        if self.steady:
            given = sorted(set(timing) - {"steady"}) + [f"numerics.{k}" for k in ("integrator", "dt", "rtol", "atol")
                                                         if k in numerics]
            if given:
                raise CaseError(f"a steady case ([time] steady = true) has no time steps: remove {', '.join(given)}")
            self.t_end, self.output_times = 0.0, [0.0]
            return
        if "t_end" not in timing:
            raise CaseError("[time] needs the key 't_end' (the end of the run, in s), or steady = true for the "
                            "steady state")
        self.t_end = _number(timing["t_end"], "time.t_end", positive=True)
        if "output_times" in timing and "n_outputs" in timing:
            raise CaseError("[time] takes output_times or n_outputs, not both")
        if "n_outputs" in timing:
            n = _number(timing["n_outputs"], "time.n_outputs", positive=True, integer=True)
            if n > 10_000:
                raise CaseError(f"time.n_outputs={n} is too many; use at most 10000")
            self.output_times = list(np.linspace(self.t_end / n, self.t_end, n))
        else:
            times = timing.get("output_times", [self.t_end])
            self.output_times = _vector(times, "time.output_times")
            if not (all(0 <= t <= self.t_end for t in self.output_times) and np.all(np.diff(self.output_times) > 0)):
                raise CaseError("time.output_times must be increasing times in [0, t_end]")
        if self.output_times[0] > 0:
            self.output_times.insert(0, 0.0)               # the initial state is always the first output

    def _at_particles(self, value, key):
        """A number, or an expression evaluated at the particles at t = 0."""
        value = _value(value, self.particles.dim, key)
        return value(self.particles.x, 0.0) if callable(value) else value

    def _interfaces(self, table):
        """{(a, b): ContactResistance} from [interfaces."a|b"] tables with R."""
        if not isinstance(table, dict):
            raise CaseError('[interfaces] holds one table per interface, e.g. [interfaces."copper|steel"] with R')
        out = {}
        for name, entry in table.items():
            where = f'interfaces."{name}"'
            if name.count(ParticleSet.INTERFACE) != 1 or not isinstance(entry, dict):
                raise CaseError(f'[{where}] must name two materials as "a|b" and be a table with R')
            _check_keys(entry, {"R"}, where, required=("R",))
            try:
                R = _value(entry["R"], self.particles.dim, f"{where}.R")
                out[tuple(name.split(ParticleSet.INTERFACE))] = ContactResistance(R)
            except ValueError as exc:
                raise CaseError(f"[{where}]: {exc}") from None
        return out

    def _material(self, value, key):
        """A number, an expression of x, y, z, t and T (checked where it is evaluated), or for the conductivity
        a tensor as a nested list of numbers; a table {material: value} gives each material its own."""
        if isinstance(value, dict):
            return {m: self._material(v, f"{key}.{m}") for m, v in value.items()}
        if isinstance(value, list) and key.startswith("material.conductivity"):
            d = self.particles.dim
            if not (len(value) == d and all(isinstance(row, list) and len(row) == d and
                                             all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
                                             for row in value)):
                raise CaseError(f"{key}: a conductivity tensor is a list of {d} rows of {d} numbers, e.g. "
                                f"{[[1.0 if i == j else 0.0 for j in range(d)] for i in range(d)]}")
            return np.array(value, dtype=float)
        value = _value(value, self.particles.dim, key, temperature=True)
        if not callable(value) and value <= 0:
            raise CaseError(f"{key} must be positive everywhere")
        return value

    def _reference(self, table):
        """The analytical solution T(x, t) to compare with, or None."""
        if table is None:
            return None
        _check_keys(table, {"solution"} | {k for _, keys in REFERENCES.values() for k in keys}, "reference",
                    required=("solution",))
        name = _choice(table["solution"], list(REFERENCES), "reference.solution")
        fn, keys = REFERENCES[name]
        extra = set(table) - {"solution"} - set(keys)
        if extra:
            raise CaseError(f"reference {name!r} takes {', '.join(keys)}; remove {', '.join(sorted(extra))}")
        if name == "expression":
            f = expression(str(table.get("T", "")), self.particles.dim, "reference.T")
            return lambda x, t: f(x, t)
        kwargs = {k: (v if isinstance(v, (int, float)) else _vector(v, f"reference.{k}")) for k, v in table.items()
                  if k != "solution"}
        return lambda x, t: fn(x, t, **kwargs)
