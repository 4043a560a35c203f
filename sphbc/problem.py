r"""Heat problems on particles: :math:`\rho c\, dT/dt = \nabla\cdot(k\nabla T) + Q` with a condition per
boundary tag, and the checks of their properties (METHOD.md sections 1 and 2): the data of the physical problem
only, immutable once made. How it is discretised is a :class:`~sphbc.discretisation.Discretisation`."""
import copy
from types import MappingProxyType

import numpy as np

from .callables import Function
from .conditions import BoundaryCondition, ContactResistance
from .discretisation import DEFAULTS as NUMERICS, Discretisation
from .materials import conormal, property_of
from .messages import plain
from .particles import ParticleSet
from .registry import get


def _per_particle(value, n, name, positive=True):
    """``value`` as a finite (n,) float array (a scalar is broadcast); ValueError naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers, one per particle; got "
                         f"{plain(value)[:80]}") from None
    arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({n},); got shape {arr.shape}")
    if not np.isfinite(arr).all() or (positive and arr.min() <= 0):
        raise ValueError(f"{name} must be finite{' and positive' if positive else ''}; got min {plain(arr.min())}")
    return arr


def _readonly(array):
    """``array`` (a property's values, which may be its own) no longer writable."""
    array.flags.writeable = False
    return array


def _check_lengths(condition, n, where):
    """Per-particle data of ``condition`` must have one value for each of the n particles."""
    for name, value in condition.data().items():
        if isinstance(value, np.ndarray) and value.ndim == 1 and len(value) != n:
            raise ValueError(f"{where}.{name} has {len(value)} values; give a number, a function of x and t, or "
                             f"one value per particle of the set ({n})")


def _snapshot(value):
    """``value`` as the problem keeps it: an array as a read-only copy (in a dict too), anything else as given."""
    if isinstance(value, dict):
        return {k: _snapshot(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.copy()
        value.flags.writeable = False
    return value


def _discretisation(given, numerics):
    """The problem's discretisation: ``given``, or one made of the keywords ``numerics`` (not both)."""
    if given is None:
        return Discretisation(**numerics)
    if not isinstance(given, Discretisation):
        raise ValueError(f"discretisation must be a sphbc.Discretisation; got {type(given).__name__}")
    changed = sorted(name for name, value in numerics.items() if value != NUMERICS[name])
    if changed:
        raise ValueError(f"give the numerical method once: discretisation= or the keywords {', '.join(changed)}")
    return given


def _tag_faces(ps):
    """{tag: rows of the face table on that tag} (read-only)."""
    return MappingProxyType({tag: np.flatnonzero(ps.face_tag == tag) for tag in ps.tag_names})


class HeatProblem:
    r"""rho c dT/dt = div(k grad T) + Q on a particle set with conditions per boundary tag.

    Parameters
    ----------
    particles : ParticleSet
    conductivity, density, heat_capacity : float, (N,) array or a function of some of x, t and T, > 0
        Told apart by the names of the parameters (:mod:`sphbc.callables`). The conductivity
        may be a symmetric positive definite tensor, (d, d) or (N, d, d), or a callable of (x) or (x, t)
        returning those (the ``consistent`` and ``consistent4`` Laplacians; flux conditions act along
        the co-normal K n). Properties of t are
        honoured at every time (the operator is rebuilt); properties of T make the problem nonlinear:
        implicit steps and steady solves then use Newton's method. The attributes ``conductivity``,
        ``density`` and ``heat_capacity`` hold the values at t = 0 and the initial temperature;
        ``properties`` the :class:`~sphbc.materials.Property` objects.
        Each may also be a dict {material: value} (``ps.material``).
    initial : float, (N,) array or a function of x (and t, taken at t = 0)
    source : None, float, (N,) array or a function of some of x, t and T, volumetric heat source Q
    boundary : dict tag -> BoundaryCondition
        Every boundary tag of the particle set must be covered.
    interfaces : dict (material a, material b) -> :class:`~sphbc.conditions.ContactResistance`, optional
        The conditions of the interfaces ``ps.interfaces`` (:func:`sphbc.geometry.bodies`); perfect
        contact where none is given.
    discretisation : :class:`~sphbc.discretisation.Discretisation`, optional
    kernel, hdx, laplacian, closure, order, linear_solver, n_threads
        The problem's default numerical method (``discretisation``; the keywords are a shortcut that makes one),
        which ``sphbc.solve`` and ``sphbc.solve_steady`` take unless given another; checked against the problem
        here. It is not part of the physics: ``replace`` changes it without touching the data.
    """

    def __init__(self, particles, conductivity=1.0, density=1.0, heat_capacity=1.0, initial=0.0, source=None,
                 boundary=None, kernel="cubic_spline", hdx=None, laplacian=None, closure=None,
                 n_threads=None, linear_solver="auto", order=2, interfaces=None, discretisation=None):
        arguments = {name: _snapshot(value) for name, value in locals().items() if name not in ("self", "__class__")}
        self._arguments = arguments           # what replace() varies: the data as this problem holds them
        data = {name: value for name, value in arguments.items() if name not in NUMERICS and name != "discretisation"}
        self._setup(discretisation=_discretisation(discretisation, {name: arguments[name] for name in NUMERICS}),
                    **data)

    def _setup(self, particles, conductivity, density, heat_capacity, initial, source, boundary, interfaces,
               discretisation):
        if not isinstance(particles, ParticleSet):
            raise ValueError(f"particles must be a sphbc.ParticleSet; got {type(particles).__name__}")
        ps = self.particles = particles
        n = ps.n
        self.initial = Function(initial, "initial", ("x", "t"))(ps.x, 0.0) if callable(initial) else initial
        self.initial = _per_particle(self.initial, n, "initial", positive=False).copy()     # the caller's stays theirs
        self.initial.flags.writeable = False
        self.properties = MappingProxyType({
            name: property_of(value, ps.x, ps.material, name, tensor=name == "conductivity")
            for name, value in (("conductivity", conductivity), ("density", density),
                                ("heat_capacity", heat_capacity))})
        self.conductivity, self.density, self.heat_capacity = (_readonly(prop(0.0, self.initial))
                                                               for prop in self.properties.values())
        self.source = None if source is None else property_of(source, ps.x, ps.material, "source", positive=False)
        self.anisotropic = self.conductivity.ndim == 3
        if self.anisotropic and self.properties["conductivity"].temperature_dependent:
            raise ValueError("a conductivity tensor that depends on the temperature is not supported; give a tensor "
                             "of (x) or (x, t), or a scalar conductivity of T")
        self.boundary = MappingProxyType(self._check_boundary(boundary or {}))
        self.interfaces = MappingProxyType(self._check_interfaces(interfaces or {}))
        if not (~ps.is_boundary).any():
            raise ValueError("the particle set has no interior particles")
        self.tag_faces = _tag_faces(ps)
        self.discretisation = discretisation
        discretisation.check(self)
        self.temperature_scale = self._temperature_scale()
        self._frozen = True

    def __setattr__(self, key, value):
        if not key.startswith("_") and self.__dict__.get("_frozen"):
            raise AttributeError(f"a HeatProblem is immutable (its discrete systems are built from it); make a "
                                 f"variant with problem.replace({key}=...)")
        object.__setattr__(self, key, value)

    def replace(self, **changes):
        """A new problem with the constructor arguments ``changes`` replaced, e.g.
        ``problem.replace(boundary={**problem.boundary, "xmax": sphbc.Robin(h=10.0, T_inf=0.0)})``; the numerical
        method by ``discretisation=`` or by its keywords (``hdx=1.5``: the others as this problem has them)."""
        if self._arguments is None:
            raise ValueError("this is a rank's part of a problem (restricted); vary the whole problem instead")
        unknown = sorted(set(changes) - set(self._arguments))
        if unknown:
            raise ValueError(f"replace() takes the arguments of HeatProblem ({', '.join(self._arguments)}); got "
                             f"{unknown}")
        arguments = {**self._arguments, **changes}
        if "discretisation" in changes:                       # a method given whole replaces the keywords
            arguments.update({name: changes.get(name, default) for name, default in NUMERICS.items()})
        elif set(changes) & set(NUMERICS):                    # some keywords: the others as this problem's
            arguments.update({name: changes.get(name, getattr(self.discretisation, name)) for name in NUMERICS},
                             discretisation=None)
        return HeatProblem(**arguments)

    def _check_boundary(self, boundary):
        ps = self.particles
        unknown = sorted(set(boundary) - set(ps.tag_names))
        if unknown:
            raise ValueError(f"boundary names tags {unknown} that the particle set does not have; "
                             f"its tags are {list(ps.tag_names)}")
        missing = sorted(set(ps.tag_names) - set(boundary))
        if missing:
            raise ValueError(f"boundary conditions missing for tags {missing}; add an entry for each "
                             f"(e.g. sphbc.Neumann(q=0.0) for insulated)")
        for tag, bc in boundary.items():
            if not isinstance(bc, BoundaryCondition):
                raise ValueError(f"boundary[{tag!r}] must be a sphbc.BoundaryCondition; got {bc!r}")
            if bc.closure is not None:
                get("closure", bc.closure)
            _check_lengths(bc, ps.n, f"boundary[{tag!r}]")
        return dict(boundary)

    def _check_interfaces(self, interfaces):
        """{"a|b": ContactResistance} for every interface of the particle set (perfect contact by default)."""
        ps = self.particles
        out = {ps.interface_name(a, b): ContactResistance(0.0) for a, b in ps.interfaces}
        for key, contact in interfaces.items():
            if not (isinstance(key, tuple) and len(key) == 2):
                raise ValueError(f"interfaces are keyed by material pairs, e.g. ('copper', 'steel'); got {key!r}")
            name = ps.interface_name(*key)
            if name not in out:
                raise ValueError(f"no interface between {key[0]!r} and {key[1]!r}; the interfaces are "
                                 f"{list(ps.interfaces)}")
            if not isinstance(contact, ContactResistance):
                raise ValueError(f"interfaces[{key!r}] must be a sphbc.ContactResistance; got {contact!r}")
            _check_lengths(contact, ps.n, f"interfaces[{key!r}]")
            out[name] = contact
        return out

    def _temperature_scale(self):
        r"""S, the temperature differences the problem spans: the largest of the range of its initial, boundary
        and ambient temperatures, :math:`|Q| L^2 / k` and :math:`|q| L / k` (the rises its sources and
        prescribed fluxes drive across its size L), or 1 where all are 0 (a uniform field that stays so). The
        tolerances in T (Newton's, the adaptive steps', the difference steps) are relative to S, so results do
        not depend on the unit or the offset of T."""
        ps = self.particles
        alpha, beta, gamma = self.condition_coefficients(0.0)
        fixed, flux = alpha != 0, (alpha == 0) & (beta != 0)
        values = np.concatenate([self.initial, gamma[fixed] / alpha[fixed]])
        size = float(np.ptp(ps.x, axis=0).max())
        rises = [np.ptp(values), size * np.abs(gamma[flux] / beta[flux]).max(initial=0.0)]
        if self.source is not None:
            rises.append(size ** 2 * np.abs(self.source(0.0, self.initial)).max() / self._largest_conductivity().max())
        scale = float(max(rises))
        return scale if scale > 0 else 1.0

    @property
    def nonlinear(self):
        """True if a property, the source or a condition depends on the temperature."""
        return (any(p.temperature_dependent for p in self._varying()) or
                any(bc.nonlinear for bc in self.boundary.values()))

    @property
    def time_dependent_properties(self):
        """True if conductivity, density or heat capacity change in time (the operator is then rebuilt)."""
        return any(p.time_dependent for p in self.properties.values())

    def _varying(self):
        return list(self.properties.values()) + ([self.source] if self.source is not None else [])

    def heat_capacity_per_volume(self, t=0.0, T=None):
        """rho c (N,) at time t and temperatures T (default: the initial ones)."""
        T = self.initial if T is None else T
        return self.properties["density"](t, T) * self.properties["heat_capacity"](t, T)

    @property
    def diffusivity(self):
        """alpha = k / (rho c) per particle (the largest eigenvalue of a conductivity tensor)."""
        return self._largest_conductivity() / (self.density * self.heat_capacity)

    def _largest_conductivity(self):
        """k per particle at t = 0, or the largest eigenvalue of its conductivity tensor."""
        return np.linalg.eigvalsh(self.conductivity)[:, -1] if self.anisotropic else self.conductivity

    def restricted(self, index):
        """The problem on the particles ``index`` (sorted) of this one, its data and conditions unchanged: a
        rank's subdomain and halo. Conditions see the particles' numbers in the whole set
        (``particles.index``)."""
        local = copy.copy(self)
        ps = self.particles.subset(index)
        properties = MappingProxyType({name: prop.restricted(index, ps.x) for name, prop in self.properties.items()})
        initial = self.initial[index]
        local.__dict__.update(
            particles=ps, initial=initial, properties=properties,
            conductivity=properties["conductivity"](0.0, initial), density=properties["density"](0.0, initial),
            heat_capacity=properties["heat_capacity"](0.0, initial),
            source=None if self.source is None else self.source.restricted(index, ps.x),
            tag_faces=_tag_faces(ps), _arguments=None)
        return local

    def condition_coefficients(self, t, T=None):
        """(alpha, beta, gamma) of every row of the face table at time t and temperatures T (N,):
        alpha T + beta dT/dn = gamma (a nonlinear condition's coefficients at T)."""
        ps = self.particles
        T = self.initial if T is None else T
        conductivity = self.face_conductivity(t, T)[0]
        alpha, gamma = np.zeros(len(ps.face_particle)), np.zeros(len(ps.face_particle))
        beta = conductivity.copy()                          # interface faces: flux faces with g from the coupling
        for tag, faces in self.tag_faces.items():
            idx = ps.face_particle[faces]
            bc = self.boundary[tag]
            extra = (T[idx],) if bc.nonlinear else ()
            coefs = bc.coefficients(ps.x[idx], t, conductivity[faces], ps.index[idx], *extra)
            alpha[faces], beta[faces], gamma[faces] = (np.broadcast_to(np.asarray(c, float), (len(faces),))
                                                       for c in coefs)
        return alpha, beta, gamma

    def face_conductivity(self, t, T=None):
        """(k_f, m_f) of every row of the face table: the conductivity and direction of the flux conditions,
        k and the normal n, or for a tensor |K n| and the co-normal K n / |K n|
        (:func:`sphbc.materials.conormal`)."""
        ps = self.particles
        k = self.properties["conductivity"](t, self.initial if T is None else T)
        return conormal(k[ps.face_particle], ps.face_normal)
