"""The validator vocabulary (ddfilter_lite._checks): messages name the argument; the matrix helpers
agree with a second route (the characteristic polynomial, the transpose)."""

import ast
from pathlib import Path

import numpy as np
import pytest

from ddfilter_lite import _checks


def test_finite_scalar_names_the_argument():
    assert _checks.finite_scalar("2.5", "g") == 2.5
    with pytest.raises(TypeError, match="g must be a real number; got 'a'"):
        _checks.finite_scalar("a", "g")
    with pytest.raises(ValueError, match="dt must be finite"):
        _checks.finite_scalar(np.inf, "dt")


def test_finite_names_the_argument_and_the_rows():
    with pytest.raises(ValueError, match=r"^y contains NaN or inf \(rows \[2\]\)$"):
        _checks.finite(np.array([[0.0], [1.0], [np.nan]]), "y", rows=True)
    with pytest.raises(ValueError, match="^M contains NaN or inf entries$"):
        _checks.finite(np.array([np.inf]), "M", suffix=" entries")
    with pytest.raises(ValueError, match=r"^z contains NaN or inf \(entries \[0, 2\]\)$"):  # a 1-D array has entries
        _checks.finite(np.array([np.nan, 1.0, np.inf]), "z", rows=True)


def test_finite_values_drops_failures_and_counts_the_rest():
    np.testing.assert_array_equal(_checks.finite_values([[1.0, np.nan], [np.inf, 2.0]], "x"), [1.0, 2.0])
    with pytest.raises(ValueError, match="^fit needs at least 3 finite values; got 2$"):
        _checks.finite_values([1.0, np.nan, 2.0], "fit", 3)


def test_series_promotes_a_vector_and_checks_the_length():
    assert _checks.series([1.0, 2.0], "e").shape == (2, 1)
    with pytest.raises(ValueError, match=r"e must have shape \(N,\) or \(N, n\) with N >= 2; got \(1,\)"):
        _checks.series([1.0], "e", min_rows=2)
    with pytest.raises(ValueError, match="e contains NaN"):
        _checks.series([1.0, np.nan], "e")
    assert np.isnan(_checks.series([1.0, np.nan], "e", check_finite=False)[1, 0])


def test_matrix_of_a_shape_and_square():
    assert _checks.matrix(np.zeros((2, 3)), "B", (2, None)).shape == (2, 3)
    with pytest.raises(ValueError, match=r"B must have shape \(2, 1\); got \(2, 3\)"):
        _checks.matrix(np.zeros((2, 3)), "B", (2, 1))
    with pytest.raises(ValueError, match=r"M must be a square matrix of shape \(n, n\); got shape \(2, 3\)"):
        _checks.matrix(np.zeros((2, 3)), "M", square=True)
    with pytest.raises(ValueError, match="must be a 2-D matrix"):
        _checks.matrix(np.zeros(3), "C")


def test_covariance_symmetric_psd():
    M = np.array([[2.0, 1.0], [1.0 + 1e-14, 2.0]])
    out = _checks.covariance(M, "Q")
    np.testing.assert_array_equal(out, out.T)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        _checks.covariance([[1.0, 0.5], [0.0, 1.0]], "Q")
    with pytest.raises(ValueError, match="R must be positive semidefinite"):
        _checks.covariance([[1.0, 2.0], [2.0, 1.0]], "R")
    with pytest.raises(ValueError, match="P0 must be positive definite"):
        _checks.covariance([[1.0, 1.0], [1.0, 1.0]], "P0", definite=True)


def test_a_one_by_one_covariance_is_judged_as_the_eigenvalue_route_judges_it():
    def by_eigenvalues(M, name, definite):   # the general route, applied to a 1 x 1 matrix
        M = np.asarray(M, dtype=float)
        if not np.all(np.isfinite(M)):
            raise ValueError(f"{name} contains NaN or inf")
        scale = max(np.max(np.abs(M)), 1e-300)
        lam = np.linalg.eigvalsh(_checks.symmetrize(M))
        tol = 1e-12 * scale
        if definite and lam[0] <= tol:
            raise ValueError(f"{name} must be positive definite; smallest eigenvalue {lam[0]:.3g}")
        if lam[0] < -tol:
            raise ValueError(f"{name} must be positive semidefinite; smallest eigenvalue {lam[0]:.3g}")
        return _checks.symmetrize(M)

    for v in (2.0, 0.3, 1e-300, 0.0, -0.0, -1e-20, -1e-13, -1.0, 1e300, np.nan, np.inf, -np.inf):
        for definite in (False, True):
            outcomes = []
            for route in (lambda M, definite=definite: _checks.covariance(M, "Q", definite=definite),
                          lambda M, definite=definite: by_eigenvalues(M, "Q", definite)):
                try:
                    outcomes.append(route(np.array([[v]])))
                except ValueError as exc:
                    outcomes.append(str(exc))
            if isinstance(outcomes[0], str) or isinstance(outcomes[1], str):
                assert outcomes[0] == outcomes[1], (v, definite, outcomes)
            else:
                np.testing.assert_array_equal(outcomes[0], outcomes[1])


def test_symmetrize_and_spectral_radius_against_second_routes():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(4, 4))
    S = _checks.symmetrize(M)
    np.testing.assert_array_equal(S, S.T)
    np.testing.assert_allclose(S - M, 0.5 * (M.T - M))
    # the roots of the characteristic polynomial give the same largest modulus
    assert _checks.spectral_radius(M) == pytest.approx(np.max(np.abs(np.roots(np.poly(M)))), rel=1e-8)
    assert _checks.spectral_radius(np.zeros((0, 0))) == 0.0
    assert _checks.spectral_radius([[0.0, 1.0], [-1.0, 0.0]]) == pytest.approx(1.0)
    stack = rng.normal(size=(3, 2, 4, 4))
    radii = _checks.spectral_radii(stack)
    assert radii.shape == (3, 2)
    assert all(radii[i, j] == _checks.spectral_radius(stack[i, j]) for i in range(3) for j in range(2))
    assert _checks.worker_count(2.0) == 2 and isinstance(_checks.worker_count(2.0), int)
    with pytest.raises(ValueError, match="n_workers must be at least 1; got 0"):
        _checks.worker_count(0)
    with pytest.raises(ValueError, match=r"stack of square matrices, shape \(\.\.\., n, n\); got \(3, 4\)"):
        _checks.spectral_radii(np.ones((3, 4)))


# -- no module outside the vocabulary writes its own -------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("ddfilter_lite", "book/booktools")
# Files where a pattern is justified, each with its reason. Numba kernels (functions decorated with a ``jit``)
# are exempt by construction, below: compiled code cannot call the Python helpers, so a kernel writes
# ``0.5 * (P + P.T)`` itself (direct/barrier.py's Lyapunov kernels). Docstrings are not code: a doctest that
# writes the spectral radius out is the independent check a reader can follow.
ALLOWED = {
    "ddfilter_lite/_checks.py": "the vocabulary itself",
}


def _docstrings(tree):
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def _kernels(tree):
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and any("jit" in ast.unparse(d) for d in node.decorator_list):
            out.update(id(n) for n in ast.walk(node))
    return out


def _calls(node, names):
    return isinstance(node, ast.Call) and ast.unparse(node.func) in names


def _symmetrizes(node):
    """``0.5 * (X + X.T)``, ``(X + X.T) * 0.5`` or ``(X + X.T) / 2``."""
    if not isinstance(node, ast.BinOp):
        return False
    if isinstance(node.op, ast.Mult):
        half, other = (node.left, node.right) if isinstance(node.left, ast.Constant) else (node.right, node.left)
        halves = (0.5,)
    elif isinstance(node.op, ast.Div):
        other, half, halves = node.left, node.right, (2,)
    else:
        return False
    if not (isinstance(half, ast.Constant) and half.value in halves):
        return False
    if not (isinstance(other, ast.BinOp) and isinstance(other.op, ast.Add)):
        return False
    a, b = ast.unparse(other.left), ast.unparse(other.right)
    return b == f"{a}.T" or a == f"{b}.T"


def hand_written_checks(source):
    """``(line, what)`` for each "NaN or inf" message, spectral radius or symmetrization written out in code."""
    tree = ast.parse(source)
    docs, kernels = _docstrings(tree), _kernels(tree)
    # the one model type check, foundations.models.check_model, writes its own message
    own = {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef) and f.name == "check_model"
           for n in ast.walk(f)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and "NaN or inf" in node.value \
                and id(node) not in docs:
            found.append((node.lineno, "a 'NaN or inf' message (use _checks.finite)"))
        if _calls(node, ("abs", "np.abs", "np.absolute")) and node.args \
                and _calls(node.args[0], ("np.linalg.eigvals", "sla.eigvals", "scipy.linalg.eigvals")):
            found.append((node.lineno, "a spectral radius (use _checks.spectral_radius)"))
        if _symmetrizes(node) and id(node) not in kernels:
            found.append((node.lineno, "0.5 * (X + X.T) (use _checks.symmetrize)"))
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            if "must be a LinearStateSpace" in node.value and id(node) not in own:
                found.append((node.lineno, "a model type check (use foundations.models.check_model)"))
            if "n_workers must be at least" in node.value:
                found.append((node.lineno, "a worker-count check (use _checks.worker_count)"))
    return sorted(found)


def test_the_scanner_finds_each_pattern_and_spares_kernels_and_docstrings():
    source = '''
def f(y, A, P):
    """Raises ValueError if y has NaN or inf.

    >>> max(abs(np.linalg.eigvals(A)))
    """
    if not np.all(np.isfinite(y)):
        raise ValueError(f"{name} contains NaN or inf")
    rho = max(abs(np.linalg.eigvals(A)))
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    return 0.5 * (P + P.T), (P.T + P) / 2, 0.5 * (P + Q.T)

@njit(cache=True)
def kernel(P):
    return 0.5 * (P + P.T)
'''
    assert [line for line, _ in hand_written_checks(source)] == [8, 9, 10, 11, 11]
    typed = '''
def g(model, n_workers):
    """model must be a LinearStateSpace (documented, not checked here)."""
    if not isinstance(model, LinearStateSpace):
        raise TypeError(f"model must be a LinearStateSpace; got {type(model).__name__}")
    if n_workers < 1:
        raise ValueError(f"n_workers must be at least 1; got {n_workers}")
'''
    assert [what.split(" (")[0] for _, what in hand_written_checks(typed)] == ["a model type check",
                                                                              "a worker-count check"]


def test_no_module_writes_its_own_validator_message_spectral_radius_or_symmetrize():
    offences = []
    for root in SCANNED:
        for path in sorted((ROOT / root).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in ALLOWED:
                continue
            offences += [f"{rel}:{line}: {what}" for line, what in hand_written_checks(path.read_text(encoding="utf-8"))]
    assert not offences, "\n".join(offences)


# -- complex input is refused at every door (float() would drop the imaginary part) ----------------------------------

def test_complex_input_is_refused_with_a_clear_error_not_truncated():
    from ddfilter_lite.foundations.gh import gh_filter
    from ddfilter_lite.foundations.kalman import kalman_filter
    from ddfilter_lite.foundations.models import LinearStateSpace

    with pytest.raises(TypeError, match=r"A must be real; got complex entries"):
        LinearStateSpace(A=np.array([[0.95j]]), C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    with pytest.raises(TypeError, match=r"Q must be real"):
        LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=np.array([[1.0 + 0j]]), R=[[1.0]])
    model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    with pytest.raises(TypeError, match=r"y must be real"):
        kalman_filter(model, np.ones((3, 1)) * 1j)
    with pytest.raises(TypeError, match=r"z \(the measurements\) must be real"):
        gh_filter(np.array([1.0, 2.0j]), x0=0.0, dx0=1.0, g=0.4, h=0.1)
    for check in (_checks.series, _checks.vector, _checks.matrix, _checks.covariance):
        with pytest.raises(TypeError, match="M must be real"):
            check(np.eye(2) * (1 + 1j), "M")
    assert _checks.real_array([1, 2], "x").dtype.kind == "i"   # a real array passes unchanged
