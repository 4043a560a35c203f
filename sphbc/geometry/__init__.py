"""Particle sets of shapes: primitives, polygons, constructive solid geometry, surface meshes, point clouds."""
from .bodies import bodies
from .csg import Box, Cylinder, Disc, Mesh, Polygon, Shape, Sphere
from .mesh import from_mesh
from .points import from_points
from .polygon import polygon
from .primitives import annulus, ball, box, disc, line
from .units import metres_per

__all__ = ["Box", "Cylinder", "Disc", "Mesh", "Polygon", "Shape", "Sphere",
           "annulus", "ball", "bodies", "box", "disc", "from_mesh", "from_points", "line", "metres_per", "polygon"]
