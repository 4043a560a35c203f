"""Expressions of x, y, z and t (and T, for properties) in case files (``"1 + 0.5*sin(pi*x)"``), compiled to
``f(x, t)`` or, where T is allowed, ``f(x, t, T)``.

The text is parsed into a syntax tree and checked against a whitelist (numbers, those names,
arithmetic, comparisons and a few numpy functions) before it is compiled: never evaluated as raw text.
Errors are ValueErrors that name the key the expression came from.
"""
import ast
import difflib

import numpy as np

FUNCTIONS = {name: getattr(np, name) for name in
             ("sin", "cos", "tan", "exp", "log", "sqrt", "abs", "tanh", "sinh", "cosh", "arctan", "arcsin",
              "arccos", "minimum", "maximum", "where")}
CONSTANTS = {"pi": np.pi, "e": np.e}
_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Load, ast.Call, ast.Compare,
          ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub, ast.UAdd, ast.Lt, ast.LtE, ast.Gt,
          ast.GtE)


def expression(text, dim, key, temperature=False):
    """Compile the expression ``text`` into ``f(x, t=0, T=None) -> (n,) array``; ValueError names ``key`` if it
    is bad. ``temperature`` allows the name T (the temperature); ``f.variables`` are the names it uses."""
    if len(text) > 2000:
        raise ValueError(f"{key}: the expression is longer than 2000 characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"{key}: {text!r} is not a valid expression ({exc.msg})") from None
    variables = ["x", "y", "z"][:dim] + ["t"] + (["T"] if temperature else [])
    for node in ast.walk(tree):
        if not isinstance(node, _NODES):
            raise ValueError(f"{key}: {type(node).__name__} is not allowed in {text!r}; use numbers, "
                            f"{', '.join(variables)}, + - * / ** %, comparisons and {', '.join(FUNCTIONS)}")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float)) or \
                isinstance(node, ast.Constant) and isinstance(node.value, bool):
            raise ValueError(f"{key}: only numbers may appear as constants in {text!r}")
        if isinstance(node, ast.Name) and node.id not in variables and node.id not in FUNCTIONS \
                and node.id not in CONSTANTS:
            hint = difflib.get_close_matches(node.id, variables + list(FUNCTIONS) + list(CONSTANTS), n=1)
            raise ValueError(f"{key}: unknown name {node.id!r} in {text!r}"
                            + (f"; did you mean {hint[0]!r}?" if hint else f"; use {', '.join(variables)}"))
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS
                                               and not node.keywords):
            called = node.func.id if isinstance(node.func, ast.Name) else ""
            hint = difflib.get_close_matches(called, FUNCTIONS, n=1)
            raise ValueError(f"{key}: only the functions {', '.join(FUNCTIONS)} may be called in {text!r}"
                            + (f"; did you mean {hint[0]!r}?" if hint else ""))
    for node in ast.walk(tree):   # float constants: 10**10**10 overflows to inf instead of running forever
        if isinstance(node, ast.Constant):
            node.value = float(node.value)
    code = compile(tree, f"<{key}>", "eval")

    used = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)} & set(variables)

    def evaluate(x, t=0.0, T=None):
        x = np.atleast_2d(np.asarray(x, dtype=float))
        names = dict(CONSTANTS, **FUNCTIONS, t=np.float64(t))
        names.update({v: x[:, a] for a, v in enumerate(["x", "y", "z"][:dim])})
        if "T" in used:
            names["T"] = np.asarray(T, dtype=float)
        try:
            with np.errstate(all="ignore"):
                out = np.broadcast_to(np.asarray(eval(code, {"__builtins__": {}}, names), dtype=float), (len(x),))
        except ArithmeticError as exc:     # float overflow or division by zero in constant parts
            raise ValueError(f"{key}: {text!r} is not finite ({exc})") from None
        if not np.isfinite(out).all():
            raise ValueError(f"{key}: {text!r} is not finite at t={t!r} (first at x={x[~np.isfinite(out)][0]})")
        return out.copy()

    evaluate.text = text
    evaluate.variables = used
    return evaluate
