"""ISO 10077-2 Annex D, case D.4 (a wooden window frame section with EPDM gaskets, an insulation panel and air
cavities), as data.

Source (read, not from memory): the public SPHinXsys repository, tests/2d_examples/
test_2d_windows_frame_diffusion_D4/windows_frame_diffusion_D4.h (geometry in m, conductivities, the equivalent
conductivity of the air cavities from their dimensions with the constants C1, C3, C4, the surface resistances and
where the increased internal one applies). Coordinates: x along the section (0 .. 0.3 m, both ends adiabatic cut
planes), y across it (external surfaces below, internal ones above). The standard's own reference values are not
in that source; sphbc compares with a finite-element reference computed by benchmarks/vs_fem_sections.py.
"""
import math

C1, C3, C4 = 0.025, 1.57, 2.11          # W/(m K), W/(m2 K), W/(m K)


def cavity_conductivity(b, d, area):
    """The equivalent conductivity of an unventilated air cavity of width b (across the heat flow), depth d (along
    it) and area A: b' = sqrt(A b / d), d' = sqrt(A d / b), h_a = C1 / d' (at least C3 from b' >= 5 mm),
    h_r = C4 (1 - d'/b' + sqrt(1 + (d'/b')^2)), k = d' (h_a + h_r)."""
    b_eq, d_eq = math.sqrt(area * b / d), math.sqrt(area * d / b)
    ha = C1 / d_eq if b_eq < 0.005 else max(C1 / d_eq, C3)
    hr = C4 * (1 - d_eq / b_eq + math.sqrt(1 + (d_eq / b_eq) ** 2))
    return d_eq * (ha + hr)


WOOD, EPDM, PANEL = 0.13, 0.25, 0.035
parts = {   # name: (k W/(m K), polygon in m)
    "wood_1": (WOOD, [(0.0, 0.005), (0.0, 0.071), (0.042, 0.071), (0.042, 0.020), (0.063, 0.020), (0.063, 0.005)]),
    "wood_2": (WOOD, [(0.068, 0.005), (0.068, 0.023), (0.048, 0.023), (0.048, 0.074), (0.026, 0.074), (0.026, 0.088),
                      (0.110, 0.088), (0.110, 0.054), (0.090, 0.054), (0.090, 0.020), (0.110, 0.020),
                      (0.110, 0.005)]),
    "epdm_1": (EPDM, [(0.026, 0.071), (0.026, 0.074), (0.042, 0.074), (0.042, 0.071)]),
    "epdm_2": (EPDM, [(0.048, 0.020), (0.048, 0.023), (0.063, 0.023), (0.063, 0.020)]),
    "epdm_3": (EPDM, [(0.095, 0.051), (0.095, 0.054), (0.110, 0.054), (0.110, 0.051)]),
    "epdm_4": (EPDM, [(0.095, 0.020), (0.095, 0.023), (0.110, 0.023), (0.110, 0.020)]),
    "panel": (PANEL, [(0.095, 0.023), (0.095, 0.051), (0.300, 0.051), (0.300, 0.023)]),
    "cavity_1": (cavity_conductivity(0.006, 0.054, 0.006 * 0.054),
                 [(0.042, 0.020), (0.042, 0.074), (0.048, 0.074), (0.048, 0.020)]),
    "cavity_2": (cavity_conductivity(0.005, 0.034, 0.005 * 0.034),
                 [(0.090, 0.020), (0.090, 0.054), (0.095, 0.054), (0.095, 0.020)]),
    "cavity_open": (2 * cavity_conductivity(0.005, 0.018, 0.005 * 0.018),     # slightly ventilated: twice
                    [(0.063, 0.005), (0.063, 0.023), (0.068, 0.023), (0.068, 0.005)]),
}
internal = [(0.0, 0.071), (0.026, 0.071), (0.026, 0.088), (0.110, 0.088), (0.110, 0.051), (0.300, 0.051)]
external = [(0.0, 0.005), (0.110, 0.005), (0.110, 0.023), (0.300, 0.023)]     # polylines of the surfaces
T_internal, T_external = 20.0, 0.0
R_internal, R_internal_increased, R_external = 0.13, 0.20, 0.04                # m2 K / W
increased = [[(0.009, 0.071), (0.026, 0.088), (0.026, 0.071)],                 # where R_internal_increased holds
             [(0.110, 0.051), (0.110, 0.088), (0.140, 0.051)]]

# Not from the standard: the heat flow (W/m, into the internal surface) of a finite-element reference computed by
# `python benchmarks/vs_fem_sections.py --case iso10077_d4` (scikit-fem P2 on an aligned grid, h = 0.5 mm; P2 at
# h = 1 mm gives 6.915815, P1 at 0.5 mm 6.916064).
reference_heat_flow_W_per_m = 6.915713
