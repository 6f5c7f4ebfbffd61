"""Small LAPACK-backed linear algebra for kernels, in numpy's and scipy's forms.

Matrices are C-ordered numpy arrays; each wrapper copies its input into column-major order
for LAPACK (models/lapack.py) and returns C-ordered results, as scipy's wrappers do, so the
numbers are those scipy.linalg.lapack gives, on both backends.
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.models import lapack
from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel

CHAR_N, CHAR_V, CHAR_U, CHAR_T, CHAR_E, CHAR_S = 78, 86, 85, 84, 69, 83  # option letters


@kernel
def char(c: int) -> np.ndarray:
    a = np.empty(1, dtype=np.uint8)
    a[0] = c
    return a


@kernel
def int32(v: int) -> np.ndarray:
    a = np.empty(1, dtype=np.int32)
    a[0] = v
    return a


@kernel
def fortran(M: FloatArray) -> FloatArray:
    """A C-ordered buffer holding M in column-major order (its transpose), always a copy:
    LAPACK overwrites it (np.ascontiguousarray returns M.T itself where that is already
    C-ordered, a 1 x k or k x 1 M, and LAPACK would overwrite the caller's array)."""
    out = np.empty((M.shape[1], M.shape[0]))
    out[:, :] = M.T
    return out


@kernel
def alive(a: object, b: object, c: object) -> None:
    """Keeps the arrays whose addresses a LAPACK call took referenced until after the call
    (numba frees an array after its last use, which `a.ctypes.data` would be)."""


@kernel
def fro(X: FloatArray) -> float:
    """Frobenius norm as `riccati._fro` takes it: sqrt(vdot(X, X)) (BLAS ddot)."""
    a = np.ascontiguousarray(X).ravel()
    return math.sqrt(np.vdot(a, a))


@kernel
def real_schur(M: FloatArray) -> tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]:
    """dgees of M (k x k), Schur vectors on, no sorting: (info, a, vs, wr, wi), with a and
    vs LAPACK's column-major buffers of T and Z (C arrays holding T' and Z') and wr, wi the
    eigenvalues' real and imaginary parts."""
    k = M.shape[0]
    a = fortran(M)
    wr = np.empty(k)
    wi = np.empty(k)
    vs = np.empty((k, k))
    lwork = max(3 * k, 1)
    work = np.empty(lwork)
    bwork = np.empty(k, dtype=np.int32)
    sdim = int32(0)
    info = int32(0)
    kk = int32(k)
    jobvs, sort, lw = char(CHAR_V), char(CHAR_N), int32(lwork)
    lapack.dgees(
        jobvs.ctypes.data, sort.ctypes.data, 0, kk.ctypes.data, a.ctypes.data,
        kk.ctypes.data, sdim.ctypes.data, wr.ctypes.data, wi.ctypes.data, vs.ctypes.data,
        kk.ctypes.data, work.ctypes.data, lw.ctypes.data, bwork.ctypes.data,
        info.ctypes.data,
    )  # fmt: skip
    alive((jobvs, sort, lw, kk, sdim, info), (a, wr, wi, vs, work), bwork)
    return info[0], a, vs, wr, wi


@kernel
def schur(H: FloatArray) -> tuple[int, FloatArray, FloatArray, FloatArray, FloatArray, int]:
    """dgees (no sorting) of H (k x k), then dtrsen with the eigenvalues Re < 0 first.

    Returns (info, T, Z, wr, wi, sdim): T and Z as C arrays of the mathematical matrices, wr
    and wi the eigenvalues in the reordered order; info != 0 when either routine failed.
    """
    k = H.shape[0]
    status, a, vs, wr, wi = real_schur(H)
    if status != 0:
        return status, a.T.copy(), vs.T.copy(), wr, wi, 0
    info = int32(0)
    kk = int32(k)
    select = np.empty(k, dtype=np.int32)
    for i in range(k):
        select[i] = 1 if wr[i] < 0.0 else 0
    m = int32(0)
    s = np.empty(1)
    sep = np.empty(1)
    work2 = np.empty(max(1, k))
    iwork = np.empty(1, dtype=np.int32)
    job, compq, lw2, liw = char(CHAR_N), char(CHAR_V), int32(max(1, k)), int32(1)
    lapack.dtrsen(
        job.ctypes.data, compq.ctypes.data, select.ctypes.data, kk.ctypes.data,
        a.ctypes.data, kk.ctypes.data, vs.ctypes.data, kk.ctypes.data, wr.ctypes.data,
        wi.ctypes.data, m.ctypes.data, s.ctypes.data, sep.ctypes.data, work2.ctypes.data,
        lw2.ctypes.data, iwork.ctypes.data, liw.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((job, compq, lw2, liw, kk, m, info), (a, vs, wr, wi, s, sep, work2), (select, iwork))
    return info[0], a.T.copy(), vs.T.copy(), wr, wi, m[0]


@kernel
def gesv(A: FloatArray, Bm: FloatArray) -> tuple[int, FloatArray]:
    """X with A X = Bm (A (n x n), Bm (n x k)) by LAPACK dgesv; (info, X)."""
    n = A.shape[0]
    k = Bm.shape[1]
    a = fortran(A)
    b = fortran(Bm)
    ipiv = np.empty(n, dtype=np.int32)
    info = int32(0)
    nn = int32(n)
    kk = int32(k)
    lapack.dgesv(
        nn.ctypes.data, kk.ctypes.data, a.ctypes.data, nn.ctypes.data, ipiv.ctypes.data,
        b.ctypes.data, nn.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((nn, kk, ipiv, info), (a, b), nn)
    return info[0], b.T.copy()


@kernel
def positive_definite(M: FloatArray) -> bool:
    """True when the Cholesky factorization (dpotrf, upper) of symmetric M succeeds."""
    n = M.shape[0]
    a = fortran(M)
    info = int32(0)
    nn = int32(n)
    uplo = char(CHAR_U)
    lapack.dpotrf(uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
                  info.ctypes.data)  # fmt: skip
    alive((nn, info), a, uplo)
    return info[0] == 0


@kernel
def inv_lu(S: FloatArray) -> tuple[int, FloatArray]:
    """(info, S^-1) by LU (dgetrf, dgetri) of S (n x n); info != 0 when S is singular."""
    n = S.shape[0]
    a = fortran(S)
    ipiv = np.empty(max(1, n), dtype=np.int32)
    info = int32(0)
    nn = int32(n)
    lapack.dgetrf(nn.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
                  ipiv.ctypes.data, info.ctypes.data)  # fmt: skip
    alive((nn, info), a, ipiv)
    if info[0] != 0:
        return info[0], np.zeros((n, n))
    lwork = max(1, 64 * n)
    work = np.empty(lwork)
    lw = int32(lwork)
    lapack.dgetri(nn.ctypes.data, a.ctypes.data, nn.ctypes.data, ipiv.ctypes.data,
                  work.ctypes.data, lw.ctypes.data, info.ctypes.data)  # fmt: skip
    alive((nn, info, lw), (a, work), ipiv)
    return info[0], a.T.copy()


@kernel
def inv_as_scipy(S: FloatArray) -> tuple[int, FloatArray]:
    """(info, S^-1) as scipy.linalg.inv (1.17) computes S^-1 for a square S: the
    reciprocals when S is diagonal; Cholesky (dpotrf, dpotri on the upper triangle,
    mirrored) when it is exactly symmetric and positive definite; else LU (dgetrf, dgetri).
    info != 0 where scipy raises LinAlgError (S singular); every routine is called by
    address (models/lapack.py), so both backends give the same bits."""
    n = S.shape[0]
    diagonal = True
    for i in range(n):
        for j in range(n):
            if i != j and S[i, j] != 0.0:
                diagonal = False
    if diagonal:
        out = np.zeros((n, n))
        for i in range(n):
            if S[i, i] == 0.0:
                return i + 1, out
            out[i, i] = 1.0 / S[i, i]
        return 0, out
    symmetric = True
    for i in range(n):
        for j in range(i):
            if S[i, j] != S[j, i]:
                symmetric = False
    if not symmetric:
        return inv_lu(S)
    a = fortran(S)
    info = int32(0)
    nn = int32(n)
    uplo = char(CHAR_U)
    lapack.dpotrf(uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
                  info.ctypes.data)  # fmt: skip
    alive((nn, info), a, uplo)
    if info[0] != 0:
        return inv_lu(S)
    lapack.dpotri(uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
                  info.ctypes.data)  # fmt: skip
    alive((nn, info), a, uplo)
    out = np.empty((n, n))
    if info[0] != 0:
        return info[0], out
    for j in range(n):
        for i in range(j + 1):
            out[i, j] = a[j, i]  # column-major (i, j), i <= j: the upper triangle
            out[j, i] = a[j, i]
    return 0, out


@kernel
def eig_real_max(M: FloatArray) -> float:
    """The largest real part of the eigenvalues of M (n x n), by dgees without vectors
    (nan when the QR algorithm fails)."""
    k = M.shape[0]
    a = fortran(M)
    wr = np.empty(k)
    wi = np.empty(k)
    vs = np.empty((1, 1))
    lwork = max(3 * k, 1)
    work = np.empty(lwork)
    bwork = np.empty(k, dtype=np.int32)
    sdim = int32(0)
    info = int32(0)
    kk = int32(k)
    one = int32(1)
    jobvs, sort, lw = char(CHAR_N), char(CHAR_N), int32(lwork)
    lapack.dgees(
        jobvs.ctypes.data, sort.ctypes.data, 0, kk.ctypes.data, a.ctypes.data,
        kk.ctypes.data, sdim.ctypes.data, wr.ctypes.data, wi.ctypes.data, vs.ctypes.data,
        one.ctypes.data, work.ctypes.data, lw.ctypes.data, bwork.ctypes.data,
        info.ctypes.data,
    )  # fmt: skip
    alive((jobvs, sort, lw, kk, sdim, info, one), (a, wr, wi, vs, work), bwork)
    if info[0] != 0:
        return np.nan
    return np.max(wr)


@kernel
def balance(H: FloatArray) -> tuple[int, FloatArray, FloatArray]:
    """(info, D^-1 H D, D) by dgebal with job "S" (scaling by powers of 2, no permutation),
    as scipy.linalg.lapack.dgebal(H, scale=1, permute=0)."""
    k = H.shape[0]
    a = fortran(H)
    scale = np.empty(k)
    ilo = int32(0)
    ihi = int32(0)
    info = int32(0)
    kk = int32(k)
    job = char(CHAR_S)
    lapack.dgebal(
        job.ctypes.data, kk.ctypes.data, a.ctypes.data, kk.ctypes.data, ilo.ctypes.data,
        ihi.ctypes.data, scale.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((job, kk, ilo, ihi, info), a, scale)
    return info[0], a.T.copy(), scale


@kernel
def cluster_condition(T: FloatArray, select: np.ndarray, lwork: int) -> float:
    """s of dtrsen job "E" (no Schur vectors): the reciprocal condition number of the
    eigenvalues of the quasi-triangular T (k x k) flagged in select, as
    scipy.linalg.lapack.dtrsen(select, T, T, job="E", wantq=0, lwork=lwork); 0 where LAPACK
    refuses the arguments (its s is then not set)."""
    k = T.shape[0]
    a = fortran(T)
    q = np.empty(1)
    wr = np.empty(k)
    wi = np.empty(k)
    m = int32(0)
    s = np.zeros(1)
    sep = np.zeros(1)
    work = np.empty(max(1, lwork))
    iwork = np.empty(1, dtype=np.int32)
    info = int32(0)
    kk = int32(k)
    one = int32(1)
    lw = int32(lwork)
    job, compq = char(CHAR_E), char(CHAR_N)
    sel = select.astype(np.int32)
    lapack.dtrsen(
        job.ctypes.data, compq.ctypes.data, sel.ctypes.data, kk.ctypes.data,
        a.ctypes.data, kk.ctypes.data, q.ctypes.data, one.ctypes.data, wr.ctypes.data,
        wi.ctypes.data, m.ctypes.data, s.ctypes.data, sep.ctypes.data, work.ctypes.data,
        lw.ctypes.data, iwork.ctypes.data, one.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((job, compq, kk, m, info, one, lw), (a, q, wr, wi, s, sep, work), (sel, iwork))
    return s[0]


CHAR_L = 76


@kernel
def eigvalsh(M: FloatArray) -> FloatArray:
    """The eigenvalues (n,), ascending, of the symmetric M (n x n), as np.linalg.eigvalsh
    computes them: dsyevd without vectors on the lower triangle, with the workspace LAPACK
    asks for (nan where it fails)."""
    n = M.shape[0]
    a = fortran(M)
    w = np.empty(n)
    info = int32(0)
    nn = int32(n)
    jobz, uplo = char(CHAR_N), char(CHAR_L)
    query = np.zeros(1)
    iquery = np.zeros(1, dtype=np.int32)
    ask = int32(-1)
    lapack.dsyevd(
        jobz.ctypes.data, uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
        w.ctypes.data, query.ctypes.data, ask.ctypes.data, iquery.ctypes.data,
        ask.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((jobz, uplo, nn, info, ask), (a, w, query), iquery)
    lw = int32(max(1, int(query[0])))
    liw = int32(max(1, iquery[0]))
    work = np.empty(lw[0])
    iwork = np.empty(liw[0], dtype=np.int32)
    lapack.dsyevd(
        jobz.ctypes.data, uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
        w.ctypes.data, work.ctypes.data, lw.ctypes.data, iwork.ctypes.data,
        liw.ctypes.data, info.ctypes.data,
    )  # fmt: skip
    alive((jobz, uplo, nn, info, lw, liw), (a, w, work), iwork)
    if info[0] != 0:
        w[:] = np.nan
    return w
