/* The surface model's face normals compiled ahead of time (a C extension built at install; the
 * numba kernel smooth_normals in _surface_kernels.py is the fallback where no C compiler was
 * available, and the reference: tests/inspect/test_cnormals.py compares the two bit for bit).
 *
 * Per exposed face: the centres of the exposed faces within w voxels that point into the same
 * half-space and lie at most one voxel behind the face's plane; when they lie near one plane
 * (smallest principal variance under planar_ratio of the middle one), that plane's normal
 * turned towards the face's side, else the face's own axis. The same sums in the same order as
 * numba, and the same eigen-solver: LAPACK's dsyevd (jobz 'V', uplo 'L', workspace queried
 * first, as numba's np.linalg.eigh calls it), taken from SciPy's cython_lapack, as numba does.
 *
 * Arrays come in through the buffer protocol (no NumPy headers needed to build); element types,
 * shapes and contiguity are checked. The GIL is released.
 */
#include "../_cbuf.h"
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef void (*dsyevd_t)(char *jobz, char *uplo, int *n, double *a, int *lda, double *w,
                         double *work, int *lwork, int *iwork, int *liwork, int *info);
static dsyevd_t dsyevd = NULL;

static const int64_t NORMALS[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                      {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};



/* set_dsyevd(capsule): LAPACK's dsyevd from scipy.linalg.cython_lapack.__pyx_capi__. */
static PyObject *set_dsyevd(PyObject *self, PyObject *cap) {
    if (!PyCapsule_CheckExact(cap)) {
        PyErr_SetString(PyExc_TypeError, "set_dsyevd needs the dsyevd capsule of cython_lapack");
        return NULL;
    }
    /* Cython names a function capsule by its C signature: dsyevd's is void (char *, char *,
     * int *, double *, int *, double *, double *, int *, int *, int *, int *) */
    const char *name = PyCapsule_GetName(cap);
    int commas = 0;
    for (const char *c = name; c && *c; c++) commas += *c == ',';
    if (!name || strncmp(name, "void (char *, char *, int *, ", 29) != 0 || commas != 10) {
        PyErr_Format(PyExc_TypeError, "set_dsyevd: %s is not LAPACK's dsyevd",
                     name ? name : "a nameless capsule");
        return NULL;
    }
    void *p = PyCapsule_GetPointer(cap, name);
    if (!p) return NULL;
    dsyevd = (dsyevd_t)p;
    Py_RETURN_NONE;
}

/* Eigen-decomposition of the symmetric 3x3 `m` (overwritten by the eigenvectors, column-major)
 * into ascending `w`; 0 ok. */
static int eigh3(double *m, double *w) {
    char jobz = 'V', uplo = 'L';
    int n = 3, lda = 3, lwork = -1, liwork = -1, info = 0, iq = 0;
    double wq = 0.0;
    dsyevd(&jobz, &uplo, &n, m, &lda, w, &wq, &lwork, &iq, &liwork, &info);
    if (info != 0) return -1;
    lwork = (int)wq;
    liwork = iq;
    double work[256];
    int iwork[64];
    if (lwork > 256 || liwork > 64) return -1;
    dsyevd(&jobz, &uplo, &n, m, &lda, w, work, &lwork, iwork, &liwork, &info);
    return info;
}

/* smooth_normals(has_face (nx, ny, nz) uint8, fvox (F, 3) int64, fdir (F,) int64, w,
 * planar_ratio, out (F, 3) float64) */
static PyObject *smooth_normals(PyObject *self, PyObject *args) {
    PyObject *oh, *ofv, *ofd, *oout;
    int64_t w;
    double planar;
    if (!PyArg_ParseTuple(args, "OOOLdO", &oh, &ofv, &ofd, &w, &planar, &oout)) return NULL;
    if (!dsyevd) {
        PyErr_SetString(PyExc_RuntimeError, "smooth_normals: call set_dsyevd first");
        return NULL;
    }
    Buf b[4] = {{0}};
    if (get(oh, &b[0], "has_face", 'B', 3, 0, 0, 0) < 0 || get(ofv, &b[1], "fvox", 'q', 2, 3, 0, 0) < 0 ||
        get(ofd, &b[2], "fdir", 'q', 1, 0, 0, 0) < 0 || get(oout, &b[3], "out", 'd', 2, 3, 0, 1) < 0)
        return release(b, 4), NULL;
    int64_t nx = b[0].v.shape[0], ny = b[0].v.shape[1], nz = b[0].v.shape[2];
    int64_t f_n = b[1].v.shape[0];
    const uint8_t *has = b[0].v.buf;
    const int64_t *fvox = b[1].v.buf, *fdir = b[2].v.buf;
    double *out = b[3].v.buf;
    int bad = b[2].v.shape[0] != f_n || b[3].v.shape[0] != f_n;
    for (int64_t f = 0; !bad && f < f_n; f++) bad = fdir[f] < 0 || fdir[f] > 5;
    if (bad) {
        release(b, 4);
        PyErr_SetString(PyExc_ValueError, "smooth_normals: fdir and out must match fvox, fdir in 0..5");
        return NULL;
    }
    int failed = 0;
    Py_BEGIN_ALLOW_THREADS
    for (int64_t f = 0; f < f_n; f++) {
        const int64_t *n0 = NORMALS[fdir[f]];
        const int64_t *v = fvox + 3 * f;
        double f0 = ((double)v[0] + 0.5) + 0.5 * (double)n0[0];
        double f1 = ((double)v[1] + 0.5) + 0.5 * (double)n0[1];
        double f2 = ((double)v[2] + 0.5) + 0.5 * (double)n0[2];
        out[3 * f] = (double)n0[0];
        out[3 * f + 1] = (double)n0[1];
        out[3 * f + 2] = (double)n0[2];
        int64_t n = 0;
        double sx = 0.0, sy = 0.0, sz = 0.0;
        double c00 = 0.0, c01 = 0.0, c02 = 0.0, c11 = 0.0, c12 = 0.0, c22 = 0.0;
        for (int64_t a = v[0] - w; a < v[0] + w + 1; a++) {
            if (a < 0 || a >= nx) continue;
            for (int64_t bb = v[1] - w; bb < v[1] + w + 1; bb++) {
                if (bb < 0 || bb >= ny) continue;
                for (int64_t c = v[2] - w; c < v[2] + w + 1; c++) {
                    if (c < 0 || c >= nz) continue;
                    uint8_t bits = has[(a * ny + bb) * nz + c];
                    if (bits == 0) continue;
                    for (int d = 0; d < 6; d++) {
                        if (((bits >> d) & 1) == 0) continue;
                        const int64_t *nd = NORMALS[d];
                        int64_t dot = nd[0] * n0[0] + nd[1] * n0[1] + nd[2] * n0[2];
                        if (dot < 0) continue;
                        double x = ((double)a + 0.5) + 0.5 * (double)nd[0];
                        double y = ((double)bb + 0.5) + 0.5 * (double)nd[1];
                        double z = ((double)c + 0.5) + 0.5 * (double)nd[2];
                        double behind = ((x - f0) * (double)n0[0] + (y - f1) * (double)n0[1]) +
                                        (z - f2) * (double)n0[2];
                        if (behind < -1.0) continue;
                        n += 1;
                        sx += x, sy += y, sz += z;
                        c00 += x * x, c01 += x * y, c02 += x * z;
                        c11 += y * y, c12 += y * z, c22 += z * z;
                    }
                }
            }
        }
        if (n < 6) continue;
        double dn = (double)n;
        double mx = sx / dn, my = sy / dn, mz = sz / dn;
        c00 = c00 / dn - mx * mx;
        c01 = c01 / dn - mx * my;
        c02 = c02 / dn - mx * mz;
        c11 = c11 / dn - my * my;
        c12 = c12 / dn - my * mz;
        c22 = c22 / dn - mz * mz;
        double m[9] = {c00, c01, c02, c01, c11, c12, c02, c12, c22}, lam[3];
        if (eigh3(m, lam) != 0) {
            failed = 1;
            break;
        }
        if (lam[0] > planar * lam[1]) continue;
        double ex = m[0], ey = m[1], ez = m[2];
        double cosf = (ex * (double)n0[0] + ey * (double)n0[1]) + ez * (double)n0[2];
        if (cosf < 0) ex = -ex, ey = -ey, ez = -ez, cosf = -cosf;
        if (cosf < 0.5) continue;
        out[3 * f] = ex;
        out[3 * f + 1] = ey;
        out[3 * f + 2] = ez;
    }
    Py_END_ALLOW_THREADS
    release(b, 4);
    if (failed) {
        PyErr_SetString(PyExc_ArithmeticError, "smooth_normals: LAPACK dsyevd did not converge");
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"set_dsyevd", set_dsyevd, METH_O, "set_dsyevd(capsule): LAPACK's dsyevd to use"},
    {"smooth_normals", smooth_normals, METH_VARARGS,
     "smooth_normals(has_face, fvox, fdir, w, planar_ratio, out)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cnormals",
                                    "Surface normals in C (see _cnormals.c).", -1, methods};

PyMODINIT_FUNC PyInit__cnormals(void) { return PyModule_Create(&module); }
