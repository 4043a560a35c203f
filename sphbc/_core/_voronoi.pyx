"""Voronoi cells by clipping (private; :func:`sphbc.voronoi.cell_faces` is the public layer).

A site's cell starts as a cube (a square in 2D) of half-side ``box`` about it and is cut by the bisector plane
:math:`(y - x_i)\\cdot e_{ij} = |x_j - x_i| / 2` of each candidate j in order of distance, until the next
candidate is farther than twice the cell's farthest vertex (no farther point can cut it). A vertex within
``1e-10 |x_j - x_i|`` of a plane counts as on its inner side, so cospherical points (a lattice) make no
faces of zero area. In 3D the cell is a list of polygons (each face's own copy of its vertices): a cut clips
every polygon (Sutherland-Hodgman) and closes the cell with the polygon of the cut points in angular order; an
edge's cut point is found from its inner to its outer vertex in both faces that share it, so it is the same
point. In 2D the cell is one polygon whose edges carry their neighbour.
"""
import numpy as np

from cython.parallel cimport prange
from libc.math cimport INFINITY, atan2, fabs, sqrt
from libc.stdlib cimport free, malloc

from ._typedefs cimport float64_t, offset_t

cdef enum:
    FACES = 256             # faces a 3D cell may have (the box's six among them)
    CORNERS = 128           # vertices a face (3D) or a cell (2D) may have
    BLOCKS = 64             # blocks of sites a thread's share is cut into

cdef enum:
    COMPLETE = 0
    CANDIDATES_LEFT = 1     # the candidates ran out before the cell was safe
    OVERFLOW = 2
    COINCIDENT = 3          # a point other than the site lies at the site


cdef struct Scratch:
    float64_t* vertex       # (FACES, CORNERS, 3) the faces' vertices, relative to the site
    int* count              # (FACES,) vertices of each face
    int* label              # (FACES,) the candidate of each face, -1 for the box
    float64_t* polygon      # (CORNERS + 2, 3) a clipped face
    float64_t* cut          # (2 FACES, 3) the cut points
    float64_t* height       # (CORNERS,) the vertices' heights above the plane
    float64_t* angle        # (2 FACES,)
    int* order              # (2 FACES,)


cdef inline float64_t dot(const float64_t* a, const float64_t* b, int d) noexcept nogil:
    cdef float64_t s = 0.0
    cdef int c
    for c in range(d):
        s += a[c] * b[c]
    return s


cdef inline void crossing(const float64_t* inner, float64_t hi, const float64_t* outer, float64_t ho,
                          float64_t* out, int d) noexcept nogil:
    """The point where the edge from ``inner`` (height hi <= tol) to ``outer`` (ho > tol) meets the plane."""
    cdef float64_t t = hi / (hi - ho)
    cdef int c
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    for c in range(d):
        out[c] = inner[c] + t * (outer[c] - inner[c])


cdef enum:
    PLANE = 0               # the candidate's bisector plane may cut the cell
    NO_PLANE = 1            # the candidate is the site or out of range
    FAR = 2                 # the candidate is farther than twice the cell's farthest vertex: none after it cuts
    AT_SITE = 3             # the candidate lies at the site


cdef inline int bisector(const float64_t* points, offset_t n_points, offset_t site, offset_t j, int d, float64_t r2,
                         float64_t* normal, float64_t* half, float64_t* tol) noexcept nogil:
    """The bisector plane of the site and point j: its unit ``normal``, its distance ``half`` from the site and
    the ``tol`` of a vertex's height above it (``r2`` the squared distance of the cell's farthest vertex); PLANE,
    NO_PLANE, FAR or AT_SITE."""
    cdef float64_t rr = 0.0, rn
    cdef int c
    if j == site or j < 0 or j >= n_points:
        return NO_PLANE
    for c in range(d):
        normal[c] = points[j * d + c] - points[site * d + c]
        rr += normal[c] * normal[c]
    if rr == 0.0:
        return AT_SITE
    if rr > 4.0 * r2 * (1.0 + 1e-12):
        return FAR
    rn = sqrt(rr)
    for c in range(d):
        normal[c] /= rn
    half[0] = 0.5 * rn
    tol[0] = 1e-10 * rn
    return PLANE


cdef int cell(const float64_t* points, offset_t n_points, int d, offset_t site, const offset_t* candidate, int k,
              float64_t box, int last, float64_t* area, Scratch* s) noexcept nogil:
    """The face areas (k,) of the cell of ``site`` with its candidates, in ``area`` (zeros: 0 where they share no
    face, or where the face reaches the box, an unbounded face); returns COMPLETE, CANDIDATES_LEFT, OVERFLOW or
    COINCIDENT. ``last``: 0, or 1 where the candidates are the last the cell gets (it keeps the faces no farther
    point can cut: those within half the farthest candidate's distance), or 2 where they are all the points."""
    cdef int size = start_3d(s, box) if d == 3 else start_2d(s, box), q, plane
    cdef float64_t r2 = d * box * box, half, tol, reach2 = INFINITY, farthest = 0.0
    cdef float64_t normal[3]
    cdef int status = CANDIDATES_LEFT
    for q in range(k):
        plane = bisector(points, n_points, site, candidate[q], d, r2, normal, &half, &tol)
        if plane == FAR:
            status = COMPLETE
            break
        if plane == AT_SITE:
            return COINCIDENT
        if plane == NO_PLANE:
            continue
        farthest = 4 * half * half
        size = cut_3d(s, size, normal, half, tol, q, &r2) if d == 3 else cut_2d(s, size, normal, half, tol, q, &r2)
        if size < 0:
            return OVERFLOW
    if status != COMPLETE and last:
        status = COMPLETE
        reach2 = farthest if last == 1 else INFINITY
    if d == 3:
        areas_3d(s, size, box, reach2, area)
    else:
        areas_2d(s, size, box, reach2, area)
    return status


cdef int start_3d(Scratch* s, float64_t box) noexcept nogil:
    """The box as six faces (face f normal to axis f // 2, on side f % 2); returns their number."""
    cdef int f, v, a, b
    for f in range(6):
        s.count[f], s.label[f] = 4, -1
        a, b = (f // 2 + 1) % 3, (f // 2 + 2) % 3
        for v in range(4):
            s.vertex[(f * CORNERS + v) * 3 + f // 2] = box if f % 2 else -box
            s.vertex[(f * CORNERS + v) * 3 + a] = box if v in (1, 2) else -box
            s.vertex[(f * CORNERS + v) * 3 + b] = box if v >= 2 else -box
    return 6


cdef int cut_3d(Scratch* s, int faces, const float64_t* normal, float64_t half, float64_t tol, int q,
                float64_t* r2) noexcept nogil:
    """Cut the 3D cell of ``faces`` by the plane of candidate q (vertices higher than ``tol`` above it go); returns
    its faces now (-1: more than the scratch holds) and updates the farthest vertex's ``r2``."""
    cdef float64_t* V = s.vertex
    cdef int f, v, m, c, a, cuts, kept, w, best
    cdef float64_t u[3]
    cdef float64_t t[3]
    cdef float64_t centre[3]
    cdef float64_t hi, ho, x, y
    cdef bint out = False
    for f in range(faces):
        for v in range(s.count[f]):
            if dot(&V[(f * CORNERS + v) * 3], normal, 3) - half > tol:
                out = True
                break
        if out:
            break
    if not out:
        return faces
    cuts, f = 0, 0
    while f < faces:
        kept = 0
        for v in range(s.count[f]):
            s.height[v] = dot(&V[(f * CORNERS + v) * 3], normal, 3) - half
            kept += s.height[v] <= tol
        if kept == s.count[f]:
            f += 1
            continue
        m = 0
        if kept:
            for v in range(s.count[f]):
                w = (v + 1) % s.count[f]
                hi, ho = s.height[v], s.height[w]
                if hi <= tol:
                    for c in range(3):
                        s.polygon[m * 3 + c] = V[(f * CORNERS + v) * 3 + c]
                    m += 1
                    if ho > tol:
                        crossing(&V[(f * CORNERS + v) * 3], hi, &V[(f * CORNERS + w) * 3], ho, &s.polygon[m * 3], 3)
                        m += 1
                elif ho <= tol:
                    crossing(&V[(f * CORNERS + w) * 3], ho, &V[(f * CORNERS + v) * 3], hi, &s.polygon[m * 3], 3)
                    m += 1
                if m > CORNERS or cuts + 2 > 2 * FACES:
                    return -1
                if (hi <= tol) != (ho <= tol):
                    for c in range(3):
                        s.cut[cuts * 3 + c] = s.polygon[(m - 1) * 3 + c]
                    cuts += 1
        if m < 3:                           # the face is gone: the last face takes its place
            faces -= 1
            s.count[f], s.label[f] = s.count[faces], s.label[faces]
            for v in range(s.count[faces] * 3):
                V[f * CORNERS * 3 + v] = V[faces * CORNERS * 3 + v]
            continue
        s.count[f] = m
        for v in range(m * 3):
            V[f * CORNERS * 3 + v] = s.polygon[v]
        f += 1
    if cuts >= 3:
        if faces >= FACES:
            return -1
        c = 0 if fabs(normal[0]) < 0.6 else 1          # a basis (u, t) of the plane
        u[0], u[1], u[2] = 0.0, 0.0, 0.0
        u[c] = 1.0
        x = dot(u, normal, 3)
        for a in range(3):
            u[a] -= x * normal[a]
        x = sqrt(dot(u, u, 3))
        for a in range(3):
            u[a] /= x
        t[0] = normal[1] * u[2] - normal[2] * u[1]
        t[1] = normal[2] * u[0] - normal[0] * u[2]
        t[2] = normal[0] * u[1] - normal[1] * u[0]
        centre[0], centre[1], centre[2] = 0.0, 0.0, 0.0
        for v in range(cuts):
            for a in range(3):
                centre[a] += s.cut[v * 3 + a] / cuts
        for v in range(cuts):                  # insertion sort by angle
            x = (s.cut[v * 3] - centre[0]) * u[0] + (s.cut[v * 3 + 1] - centre[1]) * u[1] + \
                (s.cut[v * 3 + 2] - centre[2]) * u[2]
            y = (s.cut[v * 3] - centre[0]) * t[0] + (s.cut[v * 3 + 1] - centre[1]) * t[1] + \
                (s.cut[v * 3 + 2] - centre[2]) * t[2]
            s.angle[v] = atan2(y, x)
            w = v
            while w > 0 and s.angle[s.order[w - 1]] > s.angle[v]:
                s.order[w] = s.order[w - 1]
                w -= 1
            s.order[w] = v
        m = 0
        for v in range(cuts):                  # each cut point came from the two faces of its edge: once
            best = s.order[v]
            if m and s.cut[best * 3] == V[(faces * CORNERS + m - 1) * 3] and \
                    s.cut[best * 3 + 1] == V[(faces * CORNERS + m - 1) * 3 + 1] and \
                    s.cut[best * 3 + 2] == V[(faces * CORNERS + m - 1) * 3 + 2]:
                continue
            if m == CORNERS:
                return -1
            for a in range(3):
                V[(faces * CORNERS + m) * 3 + a] = s.cut[best * 3 + a]
            m += 1
        if m >= 3:
            s.count[faces], s.label[faces] = m, q
            faces += 1
    r2[0] = 0.0
    for f in range(faces):
        for v in range(s.count[f]):
            r2[0] = max(r2[0], dot(&V[(f * CORNERS + v) * 3], &V[(f * CORNERS + v) * 3], 3))
    return faces


cdef void areas_3d(Scratch* s, int faces, float64_t box, float64_t reach2, float64_t* area) noexcept nogil:
    """The area of each face of the 3D cell in ``area`` by its candidate, 0 where it reaches the box or a vertex
    of it lies beyond half the distance ``sqrt(reach2)`` (a farther point might cut it)."""
    cdef float64_t* V = s.vertex
    cdef float64_t r[3]
    cdef float64_t u[3]
    cdef float64_t total[3]
    cdef int f, v, c
    cdef bint on_box
    for f in range(faces):
        if s.label[f] < 0:
            continue
        on_box = False
        total[0], total[1], total[2] = 0.0, 0.0, 0.0
        for v in range(s.count[f]):
            for c in range(3):
                on_box = on_box or fabs(V[(f * CORNERS + v) * 3 + c]) >= box * (1 - 1e-9)
            on_box = on_box or 4 * dot(&V[(f * CORNERS + v) * 3], &V[(f * CORNERS + v) * 3], 3) >= reach2
            if 0 < v < s.count[f] - 1:
                for c in range(3):
                    r[c] = V[(f * CORNERS + v) * 3 + c] - V[f * CORNERS * 3 + c]
                    u[c] = V[(f * CORNERS + v + 1) * 3 + c] - V[f * CORNERS * 3 + c]
                total[0] += r[1] * u[2] - r[2] * u[1]
                total[1] += r[2] * u[0] - r[0] * u[2]
                total[2] += r[0] * u[1] - r[1] * u[0]
        area[s.label[f]] = 0.0 if on_box else 0.5 * sqrt(dot(total, total, 3))


cdef int start_2d(Scratch* s, float64_t box) noexcept nogil:
    """The box as a polygon (``s.polygon`` rows of (x, y), counterclockwise; its edge from vertex v to v + 1 is
    the face of ``s.label[v]``); returns its corners."""
    cdef int v
    for v in range(4):
        s.polygon[v * 2] = box if v in (1, 2) else -box
        s.polygon[v * 2 + 1] = box if v >= 2 else -box
        s.label[v] = -1
    return 4


cdef int cut_2d(Scratch* s, int corners, const float64_t* normal, float64_t half, float64_t tol, int q,
                float64_t* r2) noexcept nogil:
    """:func:`cut_3d` for the 2D cell of ``corners``: returns its corners now."""
    cdef float64_t* P = s.polygon
    cdef float64_t* Q = s.cut
    cdef int* label = s.label
    cdef int* fresh = s.count
    cdef int v, w, m = 0
    cdef float64_t hi, ho
    cdef bint out = False
    for v in range(corners):
        s.height[v] = dot(&P[v * 2], normal, 2) - half
        out = out or s.height[v] > tol
    if not out:
        return corners
    for v in range(corners):
        w = (v + 1) % corners
        hi, ho = s.height[v], s.height[w]
        if m + 2 > CORNERS:
            return -1
        if hi <= tol:
            Q[m * 2], Q[m * 2 + 1], fresh[m] = P[v * 2], P[v * 2 + 1], label[v]
            m += 1
            if ho > tol:
                crossing(&P[v * 2], hi, &P[w * 2], ho, &Q[m * 2], 2)
                fresh[m] = q
                m += 1
        elif ho <= tol:
            crossing(&P[w * 2], ho, &P[v * 2], hi, &Q[m * 2], 2)
            fresh[m] = label[v]
            m += 1
    r2[0] = 0.0
    for v in range(m):
        P[v * 2], P[v * 2 + 1], label[v] = Q[v * 2], Q[v * 2 + 1], fresh[v]
        r2[0] = max(r2[0], dot(&P[v * 2], &P[v * 2], 2))
    return m


cdef void areas_2d(Scratch* s, int corners, float64_t box, float64_t reach2, float64_t* area) noexcept nogil:
    """:func:`areas_3d` for the 2D cell: the length of each edge by its candidate."""
    cdef float64_t* P = s.polygon
    cdef int v, w
    for v in range(corners):
        w = (v + 1) % corners
        if s.label[v] >= 0:
            area[s.label[v]] += sqrt((P[w * 2] - P[v * 2]) ** 2 + (P[w * 2 + 1] - P[v * 2 + 1]) ** 2)
    for v in range(corners):               # a face that reaches the box is unbounded, one beyond the reach not safe
        w = (v + 1) % corners
        if s.label[v] >= 0 and (max(fabs(P[v * 2]), fabs(P[v * 2 + 1]), fabs(P[w * 2]), fabs(P[w * 2 + 1]))
                                >= box * (1 - 1e-9) or 4 * max(dot(&P[v * 2], &P[v * 2], 2),
                                                               dot(&P[w * 2], &P[w * 2], 2)) >= reach2):
            area[s.label[v]] = 0.0


cdef void clip_block(const float64_t* points, offset_t n_points, int d, const offset_t* sites,
                     const offset_t* candidates, int k, offset_t lo, offset_t hi, const float64_t* box, int last,
                     float64_t* area, signed char* status) noexcept nogil:
    """Cells lo..hi of ``sites``, with scratch of their own."""
    cdef Scratch s
    cdef offset_t c
    s.vertex = <float64_t*> malloc(FACES * CORNERS * 3 * sizeof(float64_t))
    s.count = <int*> malloc(FACES * sizeof(int))
    s.label = <int*> malloc(FACES * sizeof(int))
    s.polygon = <float64_t*> malloc((CORNERS + 2) * 3 * sizeof(float64_t))
    s.cut = <float64_t*> malloc(2 * FACES * 3 * sizeof(float64_t))
    s.height = <float64_t*> malloc(CORNERS * sizeof(float64_t))
    s.angle = <float64_t*> malloc(2 * FACES * sizeof(float64_t))
    s.order = <int*> malloc(2 * FACES * sizeof(int))
    if (s.vertex == NULL or s.count == NULL or s.label == NULL or s.polygon == NULL or s.cut == NULL
            or s.height == NULL or s.angle == NULL or s.order == NULL):
        for c in range(lo, hi):
            status[c] = -1
    else:
        for c in range(lo, hi):
            status[c] = cell(points, n_points, d, sites[c], &candidates[c * k], k, box[c], last,
                             &area[c * k], &s)
    free(s.vertex)
    free(s.count)
    free(s.label)
    free(s.polygon)
    free(s.cut)
    free(s.height)
    free(s.angle)
    free(s.order)


def clip_cells(const float64_t[:, ::1] points, const offset_t[::1] sites, const offset_t[:, ::1] candidates,
               const float64_t[::1] box, int last, int n_threads):
    """(area (m, k), status (m,)) of the cells of ``points[sites]`` (2D or 3D) cut by their ``candidates`` (m, k),
    each row in order of distance (the site itself and indices out of range are skipped): the area of the face
    with each candidate, and 0 where the cell is complete, 1 where the candidates ran out before it was, 2 where
    it has more faces or corners than this module holds, 3 where another point lies at its site, -1 where memory
    ran out. ``last``: 1 where these are the last candidates the cells get (a cell not safe keeps the faces no
    farther point can cut), 2 where they are all the points, else 0."""
    cdef int d = points.shape[1], k = candidates.shape[1]
    cdef offset_t m = sites.shape[0], blocks = max(1, min(m, BLOCKS * n_threads)), b
    if d not in (2, 3):
        raise ValueError(f"cells are clipped in 2D and 3D, not {d}D")
    if candidates.shape[0] != m or box.shape[0] != m:
        raise ValueError("clip_cells needs one row of candidates and one box a site")
    area = np.zeros((m, k))
    status = np.zeros(m, np.int8)
    cdef float64_t[:, ::1] a = area
    cdef signed char[::1] st = status
    if m == 0 or k == 0:
        return area, status
    for b in prange(blocks, nogil=True, schedule="dynamic", num_threads=n_threads):
        clip_block(&points[0, 0], points.shape[0], d, &sites[0], &candidates[0, 0], k, b * m // blocks,
                   (b + 1) * m // blocks, &box[0], last, &a[0, 0], &st[0])
    return area, status
