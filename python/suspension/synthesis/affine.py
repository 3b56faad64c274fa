"""Affine matrix expressions, so that the block builders of :mod:`.blocks` emit conic data directly.

An :class:`Aff` is F(x) = C[0] + sum_i x_i C[i+1], its coefficients stored as one
dense array ``C`` of shape (N, r, c), N = 1 + the number of scalar variables. It
supports exactly what the block builders do with their variables: ``@`` with a
constant on either side, ``.T``, ``+``/``-`` with constants or other ``Aff``, a
product with a scalar (or of a 1 x 1 ``Aff`` with a constant matrix), slicing, and
``lib.bmat`` (:class:`AffOps`). So the builders are called unchanged with ``Aff``
variables, and the solved LMIs and the numpy re-check stay the same code.

:func:`svec_rows` turns a block into the rows of Clarabel's ``A x + s = b``,
``s`` in the PSD cone (upper triangle by columns, off-diagonals times sqrt 2).
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np

from .blocks import NumpyOps, make_variables

__all__ = ["Aff", "AffOps", "VarLayout", "svec_index", "svec_rows"]


class Aff:
    """An affine matrix expression C[0] + sum_i x_i C[i + 1] of the scalar variables x.

    Parameters
    ----------
    C : numpy.ndarray
        (N, r, c) coefficients [-]; index 0 holds the constant term.
    """

    __array_ufunc__ = None  # numpy defers ndarray @ Aff, ndarray + Aff, ... to Aff
    __slots__ = ("C",)

    def __init__(self, C: np.ndarray):
        self.C = C

    @property
    def shape(self) -> tuple[int, ...]:
        """(r, c), the shape of the matrix."""
        return tuple(self.C.shape[1:])

    @property
    def T(self) -> Aff:
        """The transposed expression."""
        return Aff(self.C.transpose(0, 2, 1))

    def __getitem__(self, key: Any) -> Aff:
        if not isinstance(key, tuple):
            key = (key,)
        return Aff(self.C[(slice(None),) + key])

    def __matmul__(self, other: Any) -> Aff:
        if isinstance(other, Aff):
            raise TypeError("Aff @ Aff is not affine")
        return Aff(self.C @ np.asarray(other, float))

    def __rmatmul__(self, other: Any) -> Aff:
        return Aff(np.asarray(other, float) @ self.C)

    def __add__(self, other: Any) -> Aff:
        if isinstance(other, Aff):
            return Aff(self.C + other.C)
        if np.isscalar(other) and other == 0:
            return self
        C = self.C.copy()
        C[0] = C[0] + np.asarray(other, float)
        return Aff(C)

    __radd__ = __add__

    def __neg__(self) -> Aff:
        return Aff(-self.C)

    def __sub__(self, other: Any) -> Aff:
        return self + (-other)

    def __rsub__(self, other: Any) -> Aff:
        return (-self) + other

    def __mul__(self, other: Any) -> Aff:
        if isinstance(other, Aff):
            raise TypeError("Aff * Aff is not affine")
        if np.isscalar(other):
            return Aff(self.C * float(other))  # type: ignore[arg-type]
        return Aff(self.C * np.asarray(other, float)[None])  # elementwise, broadcast (1 x 1 times a matrix)

    __rmul__ = __mul__


class AffOps:
    """The ``lib`` of the block builders over :class:`Aff` expressions (constants stay numpy).

    Parameters
    ----------
    N : int
        Number of coefficients of every expression [-] (1 + the number of scalar variables).
    """

    zeros = staticmethod(NumpyOps.zeros)
    eye = staticmethod(NumpyOps.eye)

    def __init__(self, N: int):
        self.N = N

    def _coef(self, v: Any) -> np.ndarray:
        if isinstance(v, Aff):
            return v.C
        a = np.atleast_2d(np.asarray(v, float))
        C = np.zeros((self.N, *a.shape))
        C[0] = a
        return C

    def bmat(self, rows: Any) -> Aff:
        """A block matrix of :class:`Aff` expressions and numpy constants.

        Parameters
        ----------
        rows : list of list
            The blocks, row by row, with matching shapes.

        Returns
        -------
        Aff
        """
        return Aff(np.block([[self._coef(v) for v in row] for row in rows]))


class _Recorder:
    """Stands in for the cvxpy module in :func:`~.blocks.make_variables`: records each variable's spec."""

    def __init__(self) -> None:
        self.specs: list[tuple[tuple[int, int], bool]] = []

    def Variable(self, shape: tuple[int, int], symmetric: bool = False, name: str = "") -> int:
        self.specs.append((tuple(shape), bool(symmetric)))  # type: ignore[arg-type]
        return len(self.specs) - 1


class VarLayout:
    """The scalar layout of a method's matrix variables (those of :func:`~.blocks.make_variables`), then delta.

    A symmetric n x n matrix takes n (n + 1) / 2 scalars (its upper triangle, by columns),
    a general r x c one r c scalars (by rows); ``Aff`` index i + 1 is scalar x_i.

    Parameters
    ----------
    method : str
        The LMI method.
    n, m, nw, r : int
        Numbers of states, inputs, disturbances and vertices [-].

    Attributes
    ----------
    spec : dict of str to (int, (int, int), bool)
        Offset, shape and symmetry of each variable ("delta" last, 1 x 1).
    m : int
        Number of scalar variables [-].
    """

    def __init__(self, method: str, n: int, m: int, nw: int, r: int):
        rec = _Recorder()
        index = make_variables(rec, method, n, m, nw, r)  # the same names, shapes and symmetry as the cvxpy path
        self.spec: dict[str, tuple[int, tuple[int, int], bool]] = {}
        self.m = 0
        for name, i in index.items():
            self._add(name, *rec.specs[i])
        self._add("delta", (1, 1), False)

    @classmethod
    def of(cls, specs: list[tuple[str, tuple[int, int], bool]]) -> VarLayout:
        """A layout of the given variables (name, shape, symmetric), in order, then delta.

        Parameters
        ----------
        specs : list of (str, (int, int), bool)
            Each variable's name, shape and symmetry.

        Returns
        -------
        VarLayout
        """
        out = cls.__new__(cls)
        out.spec, out.m = {}, 0
        for name, shape, sym in specs:
            out._add(name, shape, sym)
        out._add("delta", (1, 1), False)
        return out

    def _add(self, name: str, shape: tuple[int, int], symmetric: bool) -> None:
        r, c = shape
        self.spec[name] = (self.m, (r, c), symmetric)
        self.m += r * (r + 1) // 2 if symmetric else r * c

    @property
    def N(self) -> int:
        """Number of coefficients of an expression, 1 + ``m``."""
        return self.m + 1

    def aff(self, name: str) -> Aff:
        """The variable ``name`` as an :class:`Aff` over all ``N`` coefficients.

        Parameters
        ----------
        name : str
            A key of ``spec``.

        Returns
        -------
        Aff
        """
        off, (r, c), sym = self.spec[name]
        C = np.zeros((self.N, r, c))
        if sym:
            ii, jj, _ = svec_index(r)
            k = off + 1 + np.arange(len(ii))
            C[k, ii, jj] = 1.0
            C[k, jj, ii] = 1.0
        else:
            ii, jj = np.divmod(np.arange(r * c), c)
            C[off + 1 + np.arange(r * c), ii, jj] = 1.0
        return Aff(C)

    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The matrix variables at the scalar vector x.

        Parameters
        ----------
        x : numpy.ndarray
            (m,) solver vector [-] (scaled units).

        Returns
        -------
        dict of str to numpy.ndarray
            Every variable of ``spec``, "delta" included (1 x 1).
        """
        out = {}
        for name, (off, (r, c), sym) in self.spec.items():
            if sym:
                ii, jj, _ = svec_index(r)
                M = np.zeros((r, r))
                M[ii, jj] = x[off : off + len(ii)]
                M[jj, ii] = x[off : off + len(ii)]
            else:
                M = np.array(x[off : off + r * c], float).reshape(r, c)
            out[name] = M
        return out


@cache
def svec_index(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and weights of Clarabel's scaled svec of an n x n symmetric matrix.

    ``PSDTriangleConeT(n)`` holds the upper triangle by columns, (0,0), (0,1), (1,1),
    (0,2), ..., the off-diagonal entries times sqrt 2, so that <svec X, svec Y> = tr(X Y).

    Parameters
    ----------
    n : int
        Size of the matrix [-].

    Returns
    -------
    rows, cols : numpy.ndarray
        (n (n + 1) / 2,) indices, i <= j.
    weights : numpy.ndarray
        1 on the diagonal, sqrt 2 elsewhere [-].
    """
    jj, ii = (np.array(v) for v in zip(*[(j, i) for j in range(n) for i in range(j + 1)]))
    w = np.where(ii == jj, 1.0, math.sqrt(2.0))
    for a in (ii, jj, w):
        a.setflags(write=False)
    return ii, jj, w


def svec_rows(M: Aff) -> tuple[np.ndarray, np.ndarray]:
    """The rows (A, b) of  -sym(M(x)) in the PSD cone, in Clarabel's form ``A x + s = b``.

    With F(x) = F0 + sum_i x_i F_i = sym(M(x)) and s = svec(-F(x)) = b - A x:
    b = -svec(F0) and A[:, i] = svec(F_i). A margin t (``-F - t I``) subtracts t on the diagonal rows of b.

    Parameters
    ----------
    M : Aff
        A square block.

    Returns
    -------
    A : numpy.ndarray
        (d, m) dense rows, d = n (n + 1) / 2 [-].
    b : numpy.ndarray
        (d,) right-hand side [-].
    """
    C = M.C
    ii, jj, w = svec_index(C.shape[1])
    S = 0.5 * (C[:, ii, jj] + C[:, jj, ii]) * w[None, :]  # (N, d)
    return S[1:].T, -S[0]
