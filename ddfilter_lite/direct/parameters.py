"""How many parameters the direct filter has (thesis Section 6.3, Eqs. 6.26 and 6.28).

The reference equation (6.18) is :math:`\\hat z_k = A_1 \\hat z_{k-1} + B_{y0} y_k + B_{u1} u_{k-1}`,
so its parameter matrix :math:`\\theta = [A_1, B_{y0}, B_{u1}]` has
:math:`n_x (n_x + n_y + n_u)` free entries (6.26). Written as the polynomial model
:math:`A(q^{-1}) \\hat z = B_y(q^{-1}) y + B_u(q^{-1}) u` it also carries the fixed leading
terms :math:`A^{[0]} = I` and :math:`B_u^{[0]} = 0`; counting them too gives
:math:`n_x (2 n_x + n_y + 2 n_u)` (6.28). A model that gives each of the :math:`n_x (n_y + n_u)`
input-to-state transfer functions its own order-:math:`n_x` denominator and numerator
(no shared :math:`A_1`) needs :math:`2 n_x` coefficients for each of them.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["ParameterCounts", "parameter_counts"]


class ParameterCounts(NamedTuple):
    """Parameter counts of the direct filter with ``nx`` states, ``ny`` outputs, ``nu`` inputs.

    Examples
    --------
    >>> counts = parameter_counts(1, 1)
    >>> counts.shared, counts.with_fixed, counts.separate
    (2, 3, 2)
    """

    shared: int
    """Free entries of theta = [A1, By0, Bu1], one denominator det(I - A1 q^-1) shared (6.26)."""
    with_fixed: int
    """The same with the fixed terms A[0] = I and Bu[0] = 0 counted (6.28)."""
    separate: int
    """Separate order-nx denominator and numerator for every input-to-state transfer function."""


def parameter_counts(nx, ny, nu=0):
    """The parameter counts (6.26), (6.28) and the separate-denominator count.

    Parameters
    ----------
    nx, ny : int
        States (the desired variable's size) and outputs, at least 1.
    nu : int, default 0
        Inputs.

    Returns
    -------
    ParameterCounts
        ``shared`` :math:`= n_x(n_x + n_y + n_u)` (6.26b), ``with_fixed``
        :math:`= n_x(2n_x + n_y + 2n_u)` (6.28b), ``separate`` :math:`= 2n_x^2(n_y + n_u)`.

    Raises
    ------
    ValueError
        For a non-integer, ``nx < 1``, ``ny < 1`` or ``nu < 0``.

    Examples
    --------
    Three states, one output, one input: :math:`3(3 + 1 + 1) = 15`, :math:`3(6 + 1 + 2) = 27`,
    :math:`2 \\cdot 3^2 (1 + 1) = 36`:

    >>> parameter_counts(3, 1, 1)
    ParameterCounts(shared=15, with_fixed=27, separate=36)
    """
    for name, value, low in (("nx", nx, 1), ("ny", ny, 1), ("nu", nu, 0)):
        if int(value) != value or value < low:
            raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    nx, ny, nu = int(nx), int(ny), int(nu)
    return ParameterCounts(shared=nx * (nx + ny + nu), with_fixed=nx * (2 * nx + ny + 2 * nu),
                           separate=nx * (ny + nu) * (nx + nx))
