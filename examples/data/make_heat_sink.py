"""Writes heat_sink.stl: an aluminium heat sink, a 40 x 6 mm base with four 4 x 14 mm fins, 20 mm deep.

The profile is a polygon in the x-y plane (y up, the base's bottom at y = 0), extruded along z.
Run: python examples/data/make_heat_sink.py
"""
import pathlib

import shapely
import trimesh

WIDTH, BASE, FIN_WIDTH, FIN_HEIGHT, DEPTH, FINS = 0.040, 0.006, 0.004, 0.014, 0.020, 4


def profile():
    """The comb-shaped cross-section (metres)."""
    pitch = (WIDTH - FIN_WIDTH) / (FINS - 1)
    fins = [shapely.box(k * pitch, 0.0, k * pitch + FIN_WIDTH, BASE + FIN_HEIGHT) for k in range(FINS)]
    return shapely.union_all([shapely.box(0.0, 0.0, WIDTH, BASE), *fins]).simplify(0.0).normalize()


def main(path=pathlib.Path(__file__).with_name("heat_sink.stl")):
    mesh = trimesh.creation.extrude_polygon(profile(), DEPTH)
    assert mesh.is_watertight and mesh.is_winding_consistent
    mesh.export(path)
    print(f"wrote {path} ({len(mesh.faces)} triangles, volume {mesh.volume * 1e6:.3f} cm^3)")


if __name__ == "__main__":
    main()
