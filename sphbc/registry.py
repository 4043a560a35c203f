"""Plug-in registry: ``register``, ``get`` and ``available`` for the five plug-in kinds.

Built-ins register explicitly with the decorator when sphbc is imported; third-party plug-ins are
read from the entry-point groups below, lazily, only when a name is not found (numcodecs/fsspec style).
"""
from importlib import metadata
from types import MappingProxyType

GROUPS = MappingProxyType({
    "kernel": "sphbc.kernels",
    "laplacian": "sphbc.laplacians",
    "closure": "sphbc.closures",
    "boundary_condition": "sphbc.boundary_conditions",
    "integrator": "sphbc.integrators",
    "linear_solver": "sphbc.linear_solvers",
})
BASES = MappingProxyType({                  # the public name of the class every plug-in of a kind derives from
    "kernel": "Kernel", "laplacian": "Laplacian", "closure": "Closure", "boundary_condition": "BoundaryCondition",
    "integrator": "Integrator", "linear_solver": "LinearSolver"})
_bases = {}                                 # kind -> that class, as it declares itself (:func:`plugin_base`)
_registry = {kind: {} for kind in GROUPS}


def _check_kind(kind):
    if kind not in GROUPS:
        raise ValueError(f"kind={kind!r} is not a plug-in kind; use one of {', '.join(GROUPS)}")


def plugin_base(kind):
    """Class decorator of the base class of a plug-in kind (``@plugin_base("kernel") class Kernel``)."""
    _check_kind(kind)

    def decorator(cls):
        _bases[kind] = cls
        return cls

    return decorator


def is_plugin(kind, spec):
    """Whether ``spec`` is a subclass or an instance of the base class of ``kind``."""
    base = _bases[kind]
    return issubclass(spec, base) if isinstance(spec, type) else isinstance(spec, base)


def checked(kind, spec):
    """``spec`` itself if it can give a plug-in of ``kind``: a registered name (or an entry point's), a subclass
    of the kind's base class or an instance of one; ValueError saying what it must be otherwise."""
    _check_kind(kind)
    if isinstance(spec, str):
        lookup(kind, spec)
    elif spec is None or not is_plugin(kind, spec):
        raise ValueError(f"the {kind} must be a name ({', '.join(available(kind))}), a subclass of "
                         f"sphbc.{BASES[kind]} or an instance of one; got "
                         + ("nothing" if spec is None else type(spec).__name__))
    return spec


def plugin_name(spec):
    """The name of a plug-in spec: the name itself, or the ``name`` of its class or instance."""
    return spec if isinstance(spec, str) else getattr(spec, "name", None) or getattr(spec, "__name__", repr(spec))


def register(kind, *, replace=False):
    """Class decorator registering ``cls`` under ``cls.name`` for ``kind``.

    A name already taken by another class raises ValueError unless ``replace=True``; a redefinition of
    the same class (same module and qualified name: a re-run notebook cell, a reloaded module) replaces it.
    """
    _check_kind(kind)

    def decorator(cls):
        _check_plugin(kind, cls)
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{cls.__qualname__} needs a class attribute `name` (a non-empty str) to be registered")
        taken = _registry[kind].get(name)
        redefined = taken is not None and (taken.__module__, taken.__qualname__) == (cls.__module__, cls.__qualname__)
        if taken is not None and taken is not cls and not (replace or redefined):
            raise ValueError(f"{kind} {name!r} is already registered ({taken.__module__}.{taken.__qualname__}); "
                             f"pass replace=True to override it")
        _registry[kind][name] = cls
        return cls

    return decorator


def _check_plugin(kind, cls):
    """A plug-in must be a concrete subclass of its kind's base class: what would fail later fails here."""
    base_name = BASES[kind]
    if not (isinstance(cls, type) and is_plugin(kind, cls)):
        raise ValueError(f"{getattr(cls, '__qualname__', cls)!s} cannot be registered as a {kind}: it must subclass "
                         f"sphbc.{base_name} (write `class {getattr(cls, '__name__', 'Mine')}(sphbc.{base_name})`), "
                         f"which supplies what the solver calls on top of the methods you write")
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise ValueError(f"{cls.__qualname__} cannot be registered as a {kind}: it does not implement "
                         f"{', '.join(missing)}")


def _entry_points(kind):
    return {ep.name: ep for ep in metadata.entry_points(group=GROUPS[kind])}


def registered(kind):
    """Read-only view of the classes registered for ``kind`` so far (entry points not loaded)."""
    _check_kind(kind)
    return MappingProxyType(_registry[kind])


def available(kind):
    """Names available for ``kind``: registered ones and entry-point plug-ins, sorted."""
    _check_kind(kind)
    return tuple(sorted(set(_registry[kind]) | set(_entry_points(kind))))


def _load(kind, name):
    ep = _entry_points(kind).get(name)
    if ep is None:
        raise ValueError(f"unknown {kind} {name!r}; available: {', '.join(available(kind))}")
    cls = ep.load()
    if getattr(cls, "name", None) != name:
        raise ValueError(f"entry point {name!r} in group {GROUPS[kind]} loads {cls!r}, whose `name` is "
                         f"{getattr(cls, 'name', None)!r}; make them equal")
    return register(kind)(cls)


def lookup(kind, name):
    """The class registered as ``name`` for ``kind``, loading its entry point on first use."""
    _check_kind(kind)
    cls = _registry[kind].get(name)
    return cls if cls is not None else _load(kind, name)


def get(kind, spec, **kwargs):
    """Instance for ``spec``: a name, a class (instantiated with ``kwargs``) or an instance (returned).

    An instance made for another space dimension than the ``dim`` asked for (a 2D kernel given to 3D
    particles) is refused: its normalisation sigma_d / h^d would be wrong.
    """
    checked(kind, spec)
    if isinstance(spec, str):
        return lookup(kind, spec)(**kwargs)
    if isinstance(spec, type):
        return spec(**kwargs)
    made_for, asked = getattr(spec, "dim", None), kwargs.get("dim")
    if made_for is not None and asked is not None and made_for != asked:
        raise ValueError(f"the {kind} {type(spec).__name__}(dim={made_for}) was made for {made_for}D, but the "
                         f"particles are {asked}D; make it with dim={asked}, or pass its name "
                         f"{getattr(spec, 'name', None)!r} and sphbc makes it")
    return spec
