import pytest

import sphbc
from sphbc import registry

BUILT_IN = {
    "kernel": {"cubic_spline", "quintic_spline", "wendland_c2", "wendland_c4"},
    "laplacian": {"consistent", "brookshaw", "fatehi_manzari", "consistent4"},
    "closure": {"esmaili", "esmaili_corrected", "mls1d", "lsq2", "ghost", "lsq4"},
    "boundary_condition": {"dirichlet", "neumann", "robin"},
    "integrator": {"forward_euler", "rk2", "ssp_rk3", "rk4", "backward_euler", "bdf2", "crank_nicolson",
                   "exponential"},
    "linear_solver": {"direct", "krylov", "amg", "auto"},
}


@pytest.mark.parametrize("kind", sorted(BUILT_IN))
def test_built_ins_available(kind):
    assert BUILT_IN[kind] <= set(sphbc.available(kind))


def test_get_accepts_name_class_instance():
    k = sphbc.get("kernel", "cubic_spline", dim=2)
    assert k.name == "cubic_spline" and k.dim == 2
    assert isinstance(sphbc.get("kernel", type(k), dim=3), type(k))
    assert sphbc.get("kernel", k) is k and sphbc.get("kernel", k, dim=2) is k


def test_an_instance_made_for_another_dimension_is_refused():
    kernel, solver = sphbc.get("kernel", "quintic_spline", dim=3), sphbc.get("linear_solver", "auto", dim=2)
    with pytest.raises(ValueError, match=r"kernel QuinticSpline\(dim=3\) was made for 3D, but the particles are 1D"):
        sphbc.get("kernel", kernel, dim=1)
    with pytest.raises(ValueError, match=r"linear_solver Auto\(dim=2\) was made for 2D, but the particles are 3D"):
        sphbc.get("linear_solver", solver, dim=3)
    assert sphbc.get("linear_solver", sphbc.get("linear_solver", "direct"), dim=3).dim is None   # no dim: any


def test_unknown_name_lists_available():
    with pytest.raises(ValueError, match="available: .*cubic_spline"):
        sphbc.get("kernel", "no_such_kernel", dim=1)
    with pytest.raises(ValueError, match="not a plug-in kind"):
        sphbc.available("kernels")


def test_clash_raises_unless_replace():
    class Mine(sphbc.kernels.CubicSpline):
        name = "cubic_spline"

    with pytest.raises(ValueError, match="already registered"):
        sphbc.register("kernel")(Mine)
    original = registry.lookup("kernel", "cubic_spline")
    try:
        sphbc.register("kernel", replace=True)(Mine)
        assert isinstance(sphbc.get("kernel", "cubic_spline", dim=1), Mine)
    finally:
        sphbc.register("kernel", replace=True)(original)


def test_register_needs_name():
    with pytest.raises(ValueError, match="class attribute `name`"):
        sphbc.register("closure")(type("Nameless", (sphbc.closures.Esmaili,), {"name": None}))


def test_registry_view_is_read_only():
    view = registry.registered("kernel")
    with pytest.raises(TypeError):
        view["x"] = object


def test_entry_points_load_lazily(fake_plugin):
    assert "fake_gaussian" not in registry.registered("kernel")
    assert "fake_gaussian" in sphbc.available("kernel")
    k = sphbc.get("kernel", "fake_gaussian", dim=1)
    assert k.name == "fake_gaussian" and k.c_kernel is None
    assert "fake_gaussian" in registry.registered("kernel")
    bc = sphbc.get("boundary_condition", "fake_fixed_flux", q=2.0)
    assert isinstance(bc, sphbc.Neumann) and bc.q == 2.0


def test_import_does_not_load_plugins(fake_plugin):
    import sys
    sphbc.available("kernel")
    assert "sphbc_fake_plugin" not in sys.modules


def test_plugins_that_would_fail_later_are_refused_at_registration():
    """The review's case: a kernel written as a plain class with w and dw_dq registered, then solve failed."""
    class PlainKernel:
        name, radius_scale = "plain", 2.0

        def w(self, q):
            return q

        def dw_dq(self, q):
            return q

    with pytest.raises(ValueError, match=r"cannot be registered as a kernel: it must subclass sphbc.Kernel"):
        sphbc.register("kernel")(PlainKernel)

    class Unfinished(sphbc.Kernel):
        name, radius_scale, sigma = "unfinished", 2.0, {1: 1.0}

        def w(self, q):
            return q

    with pytest.raises(ValueError, match="does not implement dw_dq"):
        sphbc.register("kernel")(Unfinished)
    with pytest.raises(ValueError, match="must subclass sphbc.BoundaryCondition"):
        sphbc.register("boundary_condition")(sphbc.kernels.CubicSpline)
    assert "plain" not in sphbc.available("kernel") and "unfinished" not in sphbc.available("kernel")
