"""Objects that cannot change once made: a condition, a function given as data or a problem changed after a
solve would leave the discrete system built from it stale; a variant is a new object (``problem.replace``)."""
import abc


class Frozen(abc.ABCMeta):
    """Makes the instances of its classes immutable once made: a condition changed after a problem used it
    would leave the problem's discrete system stale."""

    def __call__(cls, *args, **kwargs):
        obj = super().__call__(*args, **kwargs)
        object.__setattr__(obj, "_frozen", True)
        return obj


class Immutable(metaclass=Frozen):
    """Base of objects that cannot change after they are made (:class:`Frozen`)."""

    def __setattr__(self, key, value):
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is immutable: make a new one, and a variant of the problem "
                                 f"with it, e.g. problem.replace(boundary={{..., 'xmax': sphbc.Robin(h=10.0, "
                                 f"T_inf=0.0)}})")
        object.__setattr__(self, key, value)

    def data(self):
        """{name: value} of what was given (for repr and checks)."""
        return {k: v for k, v in vars(self).items() if k != "_frozen"}
