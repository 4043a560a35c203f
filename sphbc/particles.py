"""Particle sets: positions, volumes, and boundary particles lying on the boundary with their faces."""
import numpy as np

from .frozen import Immutable
from .messages import plain
from .neighbours import as_positions, find_neighbours, query_neighbours


class ParticleSet(Immutable):
    """Interior and boundary particles (METHOD.md section 2).

    Parameters
    ----------
    positions : (N, d) array
    volumes : float or (N,) array
        Particle volumes, > 0 (inside dx^d; truncated shares on faces, edges and corners).
    boundary : (N,) bool array, optional
        Which particles lie on the boundary (default: none).
    normals : (N, d) array, optional
        Outward normals of the boundary particles (rows of interior particles are ignored);
        normalised here, zero normals rejected.
    tags : (N,) array of str, optional
        Boundary tag of each boundary particle (which condition applies); ``"a+b"`` puts a particle on
        two faces that share its normal. Interior rows are ignored.
    dx : float, optional
        Mean particle spacing; default the median volume to the power 1/d. Of a graded set, its finest spacing.
    spacing : (N,) array, optional
        The local particle spacing of a graded set (:mod:`sphbc.geometry.graded`); default dx everywhere.
    planes : tuple (row, normal), optional
        The wall planes the face rows stand for, each (P,) a face row and (P, d) its plane's normal, where a row is
        more than one plane (the faces of one interface at a sharp edge, one row along their mean normal for the
        closures: :func:`sphbc.geometry.bodies`); the control volumes mirror across the planes. Default: one plane
        a row, its normal.
    faces : tuple (particle, tag, normal) or (particle, tag, normal, area), optional
        Face table of the boundary particles, one row per (particle, face); generators use it to give
        corner and edge particles the normal of each face, and the share of the face's area (length in
        2D, 1 in 1D) each row stands for. Overrides ``tags``. Without areas each row gets
        :math:`2 V_b / dx` (exact on lattices, where a boundary particle's cell is half as deep as an
        interior one's; an estimate elsewhere).
    material : str or (N,) array of str, optional
        Material of each particle (default ``"body"``).
    interface_pairs : (M, 2) int array, optional
        Interfaces between materials: pairs (i, j) of boundary particles at one point, one of each
        material, each with a face row tagged ``"a|b"`` (the two materials, sorted; its outward normal
        and area); :func:`sphbc.geometry.bodies` makes them. Where three or more materials meet, the
        particles at the point (one of each) are pairwise in interface pairs. Interface tags are not
        boundary tags.
    """

    INTERFACE = "|"          # interface tags are "a|b"

    def __init__(self, positions, volumes, boundary=None, normals=None, tags=None, dx=None, faces=None,
                 material=None, interface_pairs=None, spacing=None, planes=None):
        x = as_positions(positions, "positions")
        n, d = x.shape
        if n == 0:
            raise ValueError("positions is empty; a particle set needs at least one particle")
        vol = np.broadcast_to(np.asarray(volumes, dtype=float), (n,)).copy() if np.ndim(volumes) == 0 \
            else np.asarray(volumes, dtype=float)
        if vol.shape != (n,) or not (np.isfinite(vol).all() and vol.min() > 0):
            raise ValueError(f"volumes must be a positive finite scalar or array of shape ({n},)")
        mask = np.zeros(n, bool) if boundary is None else np.asarray(boundary, dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"boundary must be a bool mask of shape ({n},); got shape {mask.shape}")
        if dx is None:
            dx = float(np.median(vol)) ** (1.0 / d)
        if not (np.isfinite(dx) and dx > 0):
            raise ValueError(f"dx={plain(dx)} must be a positive finite spacing")
        x, vol, mask = (a.copy() if a is given else a                 # the caller's arrays stay theirs
                        for a, given in ((x, positions), (vol, volumes), (mask, boundary)))
        self.x, self.volume, self.is_boundary, self.dx = x, vol, mask, float(dx)
        self.spacing = np.full(n, self.dx) if spacing is None else np.array(spacing, dtype=float)
        if self.spacing.shape != (n,) or not (np.isfinite(self.spacing).all() and self.spacing.min() > 0):
            raise ValueError(f"spacing must be a positive finite array of shape ({n},), one local spacing a particle")
        self.face_particle, self.face_tag, self.face_normal, self.face_area = (
            self._faces_from_arrays(normals, tags) if faces is None else self._check_faces(*faces))
        self.normal = np.zeros((n, d))
        np.add.at(self.normal, self.face_particle, self.face_normal)
        length = np.linalg.norm(self.normal[mask], axis=1)
        if length.size and length.min() < 1e-12:
            bad = int(np.flatnonzero(mask)[np.argmin(length)])
            raise ValueError(f"boundary particle {bad} has a zero normal (its face normals cancel); "
                             f"give it an outward unit normal")
        self.normal[mask] /= length[:, None]
        self.tag = np.full(n, "", dtype=object)
        for i, name in zip(self.face_particle, self.face_tag):
            self.tag[i] = f"{self.tag[i]}+{name}" if self.tag[i] else name
        material = "body" if material is None else material
        self.material = np.broadcast_to(np.asarray(material, dtype=object), (n,)).copy()
        if not all(isinstance(m, str) and m and self.INTERFACE not in m for m in set(self.material.tolist())):
            raise ValueError("material must be a non-empty string without '|' or one such string per particle")
        self.plane_row, self.plane_normal = self._check_planes(planes)
        self.interface_pairs = self._check_interfaces(interface_pairs)
        self._check_distinct()
        self.index = np.arange(n)        # the particles' numbers in the set they were taken from (:meth:`subset`)
        for array in (self.x, self.volume, self.spacing, self.is_boundary, self.normal, self.tag, self.material,
                      self.index, self.plane_row, self.plane_normal,
                      self.face_particle, self.face_tag, self.face_normal, self.face_area, self.interface_pairs):
            array.flags.writeable = False            # a set is immutable: problems and systems are built from it

    def _faces_from_arrays(self, normals, tags):
        mask, (n, d) = self.is_boundary, self.x.shape
        if not mask.any():
            return np.zeros(0, int), np.zeros(0, dtype=object), np.zeros((0, d)), np.zeros(0)
        if normals is None or tags is None:
            raise ValueError("boundary particles need `normals` (N, d) and `tags` (N,) strings")
        nrm = np.asarray(normals, dtype=float)
        if nrm.shape != (n, d):
            raise ValueError(f"normals must have shape ({n}, {d}); got {nrm.shape}")
        tg = np.asarray(tags, dtype=object)
        if tg.shape != (n,):
            raise ValueError(f"tags must have shape ({n},); got {tg.shape}")
        particle, tag, normal = [], [], []
        for i in np.flatnonzero(mask):
            names = [t for t in str(tg[i] if tg[i] is not None else "").split("+") if t]
            if not names:
                raise ValueError(f"boundary particle {i} has no tag; give every boundary particle a tag")
            length = np.linalg.norm(nrm[i])
            if not np.isfinite(length) or length < 1e-12:
                raise ValueError(f"boundary particle {i} has normal {nrm[i]}; give it a non-zero outward normal")
            for name in names:
                particle.append(i), tag.append(name), normal.append(nrm[i] / length)
        return self._check_faces(particle, tag, normal)

    def _check_faces(self, particle, tag, normal, area=None):
        particle = np.asarray(particle, dtype=int)
        normal = np.asarray(normal, dtype=float).reshape(len(particle), self.dim)
        if len(particle) and not self.is_boundary[particle].all():
            raise ValueError("faces name particles that are not boundary particles")
        missing = np.setdiff1d(np.flatnonzero(self.is_boundary), particle)
        if missing.size:
            raise ValueError(f"boundary particle {missing[0]} has no face")
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        if length.size and not (np.isfinite(length).all() and length.min() > 1e-12):
            raise ValueError("face normals must be finite and non-zero")
        if area is None:
            area = 2 * self.volume[particle] / self.dx if self.dim > 1 else np.ones(len(particle))
        area = np.asarray(area, dtype=float)
        if area.shape != particle.shape or not (np.isfinite(area).all() and (area > 0).all()):
            raise ValueError(f"face areas must be positive finite numbers, one per face row ({len(particle)})")
        return particle, np.asarray(tag, dtype=object), normal / np.maximum(length, 1e-300), area

    def _check_distinct(self):
        indptr, indices = find_neighbours(self.x, 1e-9 * self.dx)
        if len(indices):
            i = np.repeat(np.arange(self.n), np.diff(indptr))
            pair = np.sort(np.stack([i, indices], axis=1), axis=1)
            known = {tuple(p) for p in np.sort(self.interface_pairs, axis=1).tolist()}
            extra = [tuple(p) for p in pair.tolist() if tuple(p) not in known]
            if extra:
                raise ValueError(f"particles {extra[0][0]} and {extra[0][1]} coincide; remove duplicated particles")

    def _check_planes(self, planes):
        """(row, normal) of the wall planes: one a face row by default; else each row covered, normals of unit
        length."""
        rows = len(self.face_particle)
        if planes is None:
            return np.arange(rows), self.face_normal.copy()
        row, normal = np.asarray(planes[0], dtype=int), np.asarray(planes[1], dtype=float).reshape(-1, self.dim)
        if row.shape != (len(normal),) or (row.size and (row.min() < 0 or row.max() >= rows)) \
                or len(np.unique(row)) != rows:
            raise ValueError(f"planes must name the face rows 0..{rows - 1}, each at least once, with one normal a "
                             f"plane")
        return row, normal / np.linalg.norm(normal, axis=1, keepdims=True)

    @property
    def planes(self):
        """(row, normal) of the wall planes, as ``ParticleSet(planes=...)`` takes them."""
        return self.plane_row, self.plane_normal

    def _check_interfaces(self, pairs):
        """The (M, 2) interface pairs, checked: boundary particles of two materials at one point, each with
        a face row of the interface's tag."""
        if pairs is None:
            return np.zeros((0, 2), int)
        pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= self.n):
            raise ValueError(f"interface_pairs name particles outside 0..{self.n - 1}")
        rows = set(zip(self.face_particle.tolist(), self.face_tag.tolist()))
        for i, j in pairs.tolist():
            name = self.interface_name(self.material[i], self.material[j])
            if self.material[i] == self.material[j] or not (self.is_boundary[i] and self.is_boundary[j]):
                raise ValueError(f"interface pair ({i}, {j}) must join boundary particles of two materials")
            if np.linalg.norm(self.x[i] - self.x[j]) > 1e-9 * self.dx:
                raise ValueError(f"interface pair ({i}, {j}) must be at one point")
            for k in (i, j):
                if (k, name) not in rows:
                    raise ValueError(f"interface particle {k} at {plain(np.round(self.x[k], 12))} needs a face row "
                                     f"tagged {name!r} (the interface between its two materials)")
        return pairs

    @classmethod
    def interface_name(cls, a, b):
        """The tag of the interface between materials a and b: ``"a|b"``, sorted."""
        return cls.INTERFACE.join(sorted((str(a), str(b))))

    @property
    def n(self):
        """Number of particles."""
        return len(self.x)

    @property
    def dim(self):
        """Space dimension."""
        return self.x.shape[1]

    @property
    def graded(self):
        """Whether the local spacing varies (more than 1 % about dx): a graded set."""
        return bool(self.spacing.max() > 1.01 * self.spacing.min())

    @property
    def interior(self):
        """Indices of the interior particles."""
        return np.flatnonzero(~self.is_boundary)

    @property
    def material_group(self):
        """(N,) ints numbering the materials, or None for a single material (neighbours are taken within one)."""
        materials, group = np.unique(self.material, return_inverse=True)
        return group if len(materials) > 1 else None

    @property
    def boundary(self):
        """Indices of the boundary particles."""
        return np.flatnonzero(self.is_boundary)

    @property
    def tag_names(self):
        """Sorted boundary tags present in the set (external faces; not the interfaces)."""
        return tuple(sorted(t for t in set(self.face_tag) if self.INTERFACE not in t))

    @property
    def interfaces(self):
        """The pairs of materials that touch, sorted: (("a", "b"), ...)."""
        return tuple(sorted({tuple(sorted((self.material[i], self.material[j])))
                             for i, j in self.interface_pairs.tolist()}))

    @property
    def faces(self):
        """The face table (particle, tag, normal, area), as ``ParticleSet(faces=...)`` takes it."""
        return self.face_particle, self.face_tag, self.face_normal, self.face_area

    def faces_of(self, i):
        """(tags, normals) of the faces boundary particle i lies on."""
        rows = np.flatnonzero(self.face_particle == i)
        return tuple(self.face_tag[rows]), self.face_normal[rows]

    def subset(self, index):
        """The particles ``index`` (sorted, unique) of this set, their faces and the interfaces within them;
        ``index`` of the result holds their numbers here."""
        index = np.asarray(index, dtype=int)
        local = np.full(self.n, -1)
        local[index] = np.arange(len(index))
        rows = np.flatnonzero(local[self.face_particle] >= 0)
        renumber = np.full(len(self.face_particle), -1)
        renumber[rows] = np.arange(len(rows))
        planes = renumber[self.plane_row] >= 0
        pairs = local[self.interface_pairs]
        out = ParticleSet(self.x[index], self.volume[index], self.is_boundary[index], dx=self.dx,
                          faces=(local[self.face_particle[rows]], self.face_tag[rows], self.face_normal[rows],
                                 self.face_area[rows]),
                          material=self.material[index], interface_pairs=pairs[(pairs >= 0).all(axis=1)],
                          spacing=self.spacing[index],
                          planes=(renumber[self.plane_row[planes]], self.plane_normal[planes]))
        numbers = self.index[index]
        numbers.flags.writeable = False
        object.__setattr__(out, "index", numbers)
        return out

    def check_normals(self, radius):
        r"""Refuse a face whose normal points inwards: the centroid :math:`c_b` of the interior particles of the
        same material within ``radius`` of a boundary particle b must lie on the inner side of each of its
        faces, :math:`(c_b - x_b)\cdot n_f < 0`. Particles with no such neighbours are left to the closures."""
        owner = np.unique(self.face_particle)
        interior = self.interior
        indptr, local = query_neighbours(np.ascontiguousarray(self.x[owner]), np.full(len(owner), float(radius)),
                                         np.ascontiguousarray(self.x[interior]), np.zeros(len(interior)))
        neighbour = interior[local]
        row = np.repeat(np.arange(len(owner)), np.diff(indptr))
        same = self.material[neighbour] == self.material[owner[row]]
        counts = np.bincount(row[same], minlength=len(owner))
        offset = np.zeros((len(owner), self.dim))
        np.add.at(offset, row[same], self.x[neighbour[same]] - self.x[owner[row[same]]])
        at = np.searchsorted(owner, self.face_particle)
        inward = (counts[at] > 0) & (np.einsum("fd,fd->f", offset[at], self.face_normal) >= 0)
        if inward.any():
            f = int(np.argmax(inward))
            i = int(self.face_particle[f])
            raise ValueError(f"the interior particles near boundary particle {i} at {plain(np.round(self.x[i], 12))} "
                             f"lie on the outer side of its face {self.face_tag[f]!r} (normal "
                             f"{plain(np.round(self.face_normal[f], 6))}; {int(inward.sum())} faces are so): either "
                             f"the normal points into the body (boundary normals must point outwards: flip it) or "
                             f"the part is too thin there for dx = {plain(self.dx)} (no interior particle of its own "
                             f"inside that face: use a smaller dx)")

    def perturbed(self, eps=0.2, seed=0):
        """Copy with interior particles moved uniformly by up to ``eps`` times their spacing per coordinate."""
        if not (0 <= eps < 0.5):
            raise ValueError(f"eps={plain(eps)} must lie in [0, 0.5) (a fraction of the particles' spacing)")
        rng = np.random.default_rng(seed)
        x = self.x.copy()
        inner = ~self.is_boundary
        x[inner] += rng.uniform(-eps, eps, size=(inner.sum(), self.dim)) * self.spacing[inner, None]
        return ParticleSet(x, self.volume, self.is_boundary, dx=self.dx, faces=self.faces, material=self.material,
                           interface_pairs=self.interface_pairs, spacing=self.spacing, planes=self.planes)

    def __repr__(self):
        return (f"ParticleSet(n={self.n}, dim={self.dim}, boundary={int(self.is_boundary.sum())}, "
                f"dx={self.dx:g}, tags={self.tag_names})")
