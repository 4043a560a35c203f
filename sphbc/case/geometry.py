"""The [geometry] of a case file: the particles of a shape, a csg expression of parts, a mesh, a point cloud, a
particle file, or several bodies (one per material), perturbed if asked."""
import ast
import difflib
import pathlib

import numpy as np

from .. import geometry
from ..geometry import mesh as meshes
from ..particles import ParticleSet
from .schema import CaseError, check_keys, choice, expression, flag, number, vector


GEOMETRY_KEYS = {"line": ("x0", "x1", "dx"), "box": ("lower", "upper", "dx"), "disc": ("center", "radius", "dx"),
                 "annulus": ("center", "r_inner", "r_outer", "dx"), "ball": ("center", "radius", "dx"),
                 "polygon": ("outer", "dx"), "mesh": ("path", "dx"), "csg": ("parts", "expression", "dx"),
                 "points": ("path",), "file": ("path",)}
GEOMETRY_OPTIONS = {"polygon": ("holes", "tags", "relax"),
                    "mesh": ("tags", "tag_where", "feature_angle", "relax", "unit"),
                    "csg": ("relax", "grading"), "points": ("dx",), "file": ("dx",)}
# parts of a csg geometry: the shape class, its required and optional keys
PARTS = {"box": ("Box", ("lower", "upper"), ("tag",)), "disc": ("Disc", ("center", "radius"), ("tag",)),
         "polygon": ("Polygon", ("outer",), ("holes", "tag")), "sphere": ("Sphere", ("center", "radius"), ("tag",)),
         "cylinder": ("Cylinder", ("p0", "p1", "radius"), ("tag",)), "mesh": ("Mesh", ("path",), ("tag", "unit"))}


def _ring(value, key):
    if not isinstance(value, list) or len(value) < 3:
        raise CaseError(f"{key} must be a list of at least 3 [x, y] vertices; got {value!r}")
    return [vector(v, f"{key}[{k}]", 2) for k, v in enumerate(value)]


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
    kind = choice(table["type"], list(PARTS), f"{where}.type")
    cls, needed, optional = PARTS[kind]
    check_keys(table, {"type", "material", *needed, *optional}, where, required=needed)
    args = {}
    for key in (*needed, *optional):
        if key not in table:
            continue
        value, k = table[key], f"{where}.{key}"
        if key == "radius":
            args[key] = number(value, k, positive=True)
        elif key == "outer":
            args[key] = _ring(value, k)
        elif key == "holes":
            args[key] = _rings(value, k)
        elif key == "tag" and kind == "polygon" and isinstance(value, list):
            args[key] = _ring_tags(value, k)                # a tag per edge, as [geometry] type = "polygon" takes
        elif key == "tag":
            if not isinstance(value, str) or not value:
                raise CaseError(f"{k} must be a non-empty string; got {value!r}")
            args[key] = value
        elif key == "path":
            args["mesh"] = str(base / value)
        elif key == "unit":
            args[key] = str(value)
        else:
            args[key] = vector(value, k)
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


def _spacing(kind, table):
    """The [geometry] dx: a number, or for a csg geometry graded, a table {material: spacing} or an expression of
    x, y and z (:mod:`sphbc.geometry.graded`; z is 0 in 2D)."""
    given = table.get("dx")
    if isinstance(given, (dict, str)):
        if kind != "csg":
            raise CaseError(f"a graded dx (a table of materials or an expression of x, y, z) is for [geometry] type = "
                            f"\"csg\"; type {kind!r} takes a number dx")
        if isinstance(given, dict):
            return {m: number(v, f"geometry.dx.{m}", positive=True) for m, v in given.items()}
        f = expression(given, 3, "geometry.dx")
        return lambda p: f(np.column_stack([p, np.zeros((len(p), 3 - p.shape[1]))]), 0.0)
    if "grading" in table:
        raise CaseError("geometry.grading is the growth of a graded dx: give dx as a table of materials or an "
                        "expression of x, y, z, or remove grading")
    return number(given, "geometry.dx", positive=True) if given is not None else None


def _generate(kind, table, base, source):
    """The ParticleSet of a checked [geometry] table (``source``: see :func:`_source`)."""
    dx = _spacing(kind, table)
    relax = flag(table.get("relax", False), "geometry.relax")
    if kind == "file":
        return load_particles(base / table["path"], dx)
    if kind == "points":
        return load_cloud(base / table["path"], dx)
    if kind == "line":
        return geometry.line(number(table["x0"], "geometry.x0"), number(table["x1"], "geometry.x1"), dx)
    if kind == "box":
        return geometry.box(vector(table["lower"], "geometry.lower"), vector(table["upper"], "geometry.upper"), dx)
    if kind == "annulus":
        return geometry.annulus(vector(table["center"], "geometry.center", 2),
                                number(table["r_inner"], "geometry.r_inner", positive=True),
                                number(table["r_outer"], "geometry.r_outer", positive=True), dx)
    if kind in ("disc", "ball"):
        return getattr(geometry, kind)(vector(table["center"], "geometry.center", 2 if kind == "disc" else 3),
                                       number(table["radius"], "geometry.radius", positive=True), dx)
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
                                  feature_angle=number(table.get("feature_angle", 30.0), "geometry.feature_angle"))
    if callable(dx) or isinstance(dx, dict):
        return source.particles(dx, relax=relax, grading=number(table.get("grading", 1.3), "geometry.grading"))
    return source.particles(dx, relax=relax)


def build_bodies(table, base):
    """The particles of [geometry] type = "bodies": one geometry table per material in [geometry.bodies.NAME],
    joined where they touch (:func:`sphbc.geometry.bodies`)."""
    check_keys(table, {"type", "bodies", "perturb", "seed"}, "geometry", required=("bodies",))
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
            sets.append(ParticleSet(ps.x, ps.volume, ps.is_boundary, dx=ps.dx, faces=ps.faces, material=name,
                                    spacing=ps.spacing, planes=ps.planes))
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
    check_keys(table, keys | {"type", "perturb", "seed"}, "geometry", required=("type",))
    kind = choice(table["type"], list(GEOMETRY_KEYS) + ["bodies"], "geometry.type")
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


def resampled(table, dx):
    """A copy of the [geometry] ``table`` with every particle spacing set to ``dx`` (a resolution study; a graded
    table of spacings scaled so that its finest is dx); CaseError for particles read from a file, whose spacing is
    theirs."""
    if table.get("type") in ("points", "file"):
        raise CaseError(f"[report] resolutions sample the geometry at each dx: particles of [geometry] type "
                        f"{table['type']!r} are read from a file; give the shape instead (e.g. type = \"mesh\")")
    if table.get("type") == "bodies":
        return dict(table, bodies={name: resampled(body, dx) for name, body in table["bodies"].items()})
    if isinstance(table.get("dx"), str):
        raise CaseError("[report] resolutions of a graded dx scale a table of materials (the finest spacing becomes "
                        "each resolution); an expression of x and y cannot be scaled: give dx as a table")
    if isinstance(table.get("dx"), dict):
        finest = min(table["dx"].values())
        return dict(table, dx={m: v * dx / finest for m, v in table["dx"].items()})
    return dict(table, dx=dx)


def _perturbed(ps, table):
    """The particles disordered as [geometry] perturb and seed ask (unchanged without them)."""
    if "perturb" in table:
        eps = number(table["perturb"], "geometry.perturb")
        seed = number(table.get("seed", 0), "geometry.seed", integer=True)
        try:
            ps = ps.perturbed(eps, seed)
        except ValueError as exc:
            raise CaseError(f"geometry.perturb: {exc}") from None
    return ps
