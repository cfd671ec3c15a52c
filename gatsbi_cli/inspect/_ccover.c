/* Set-cover kernels of the covering model compiled ahead of time (a C extension built at
 * install; the numba kernels in _cover_kernels.py are the fallback where no C compiler was
 * available, and the reference: tests/inspect/test_ccover.py compares the two bit for bit).
 *
 * - photo_lists: the faces inside the frustum of every (position, orientation) photo, testing
 *   only the orientations whose frustum spans the sight line's elevation;
 * - greedy_sets: greedy weighted set cover, lazily through a heap of (-gain, photo) (each
 *   photo at most once in the heap, so the pops are the same for any correct heap);
 * - alternatives: per chosen photo, the photos of nearby positions that see a share of what
 *   only it covers, best share first, then nearest.
 * The same visiting order and float64 arithmetic (float32 sight directions promoted) as
 * _cover_kernels.py.
 *
 * Arrays come in through the buffer protocol (no NumPy headers needed to build); element types,
 * sizes and contiguity are checked, and the CSR indices bounds-checked. The GIL is released.
 */
#include "../_cbuf.h"
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ptr (n + 1) a CSR index into exactly len entries: from 0, never falling, ending at len. */
static int csr_ok(const int64_t *ptr, int64_t n, int64_t len) {
    if (ptr[0] != 0) return 0;
    for (int64_t i = 0; i < n; i++)
        if (ptr[i + 1] < ptr[i]) return 0;
    return ptr[n] == len;
}

static int all_below(const int64_t *a, int64_t n, int64_t limit) {
    for (int64_t i = 0; i < n; i++)
        if (a[i] < 0 || a[i] >= limit) return 0;
    return 1;
}

/* -- photo lists ---------------------------------------------------------------------------- */

/* _cover_kernels._elevation_bounds: bounds on the z component of the directions in each
 * frustum (axes (O, 3, 3)), from its four edges sampled n_edge times, and the poles. */
static void elevation_bounds(const double *axes, int64_t n_o, double tan_h, double tan_v,
                             double *lo, double *hi) {
    const int n_edge = 64;
    for (int64_t o = 0; o < n_o; o++) {
        const double *A = axes + 9 * o;
        double a = 2.0, b = -2.0;
        for (int e = 0; e < 4; e++) {
            for (int k = 0; k <= n_edge; k++) {
                double t = -1.0 + 2.0 * (double)k / (double)n_edge;
                double x = tan_h * (e < 2 ? t : (e == 2 ? 1.0 : -1.0));
                double y = tan_v * (e >= 2 ? t : (e == 0 ? 1.0 : -1.0));
                double vz = A[2] + x * A[5] + y * A[8];
                vz /= sqrt(1.0 + x * x + y * y);
                a = vz < a ? vz : a;
                b = vz > b ? vz : b;
            }
        }
        for (int s = 0; s < 2; s++) {
            double sgn = s == 0 ? -1.0 : 1.0;
            double z = sgn * A[2];
            double x = fabs(sgn * A[5]);
            if (z > 0 && x <= tan_h * z && fabs(sgn * A[8]) <= tan_v * z) {
                if (sgn < 0)
                    a = -1.0;
                else
                    b = 1.0;
            }
        }
        lo[o] = a - 0.02;
        hi[o] = b + 0.02;
    }
}

/* photo_lists(ptr, face, dirs, axes, tan_h, tan_v, pptr) -> pface int64 bytes; pptr (P*O+1,)
 * written. */
static PyObject *photo_lists(PyObject *self, PyObject *args) {
    PyObject *op, *of, *od, *oa, *opp;
    double tan_h, tan_v;
    if (!PyArg_ParseTuple(args, "OOOOddO", &op, &of, &od, &oa, &tan_h, &tan_v, &opp)) return NULL;
    Buf b[5] = {{0}};
    if (get(op, &b[0], "ptr", 'q', 1, 0, 0, 0) < 0 || get(of, &b[1], "face", 'q', 1, 0, 0, 0) < 0 ||
        get(od, &b[2], "dirs", 'f', 2, 3, 0, 0) < 0 || get(oa, &b[3], "axes", 'd', 3, 3, 3, 0) < 0 ||
        get(opp, &b[4], "pptr", 'q', 1, 0, 0, 1) < 0)
        return release(b, 5), NULL;
    const int64_t *ptr = b[0].v.buf, *face = b[1].v.buf;
    const float *dirs = b[2].v.buf;
    const double *axes = b[3].v.buf;
    int64_t *pptr = b[4].v.buf;
    int64_t n_p = count(&b[0]) - 1, n_o = b[3].v.shape[0], n_face = count(&b[1]);
    if (n_p < 0 || b[2].v.shape[0] != n_face || !csr_ok(ptr, n_p, n_face) ||
        count(&b[4]) != n_p * n_o + 1) {
        release(b, 5);
        PyErr_SetString(PyExc_ValueError, "photo_lists: inconsistent arrays");
        return NULL;
    }
    double *s_lo = malloc(sizeof(double) * (n_o + 1)), *s_hi = malloc(sizeof(double) * (n_o + 1));
    int64_t cap = n_face * 4 > 1024 ? n_face * 4 : 1024, n = 0, ins_rows = 0;
    int64_t *pface = malloc(sizeof(int64_t) * cap);
    uint8_t *inside = NULL;
    int oom = !s_lo || !s_hi || !pface;
    Py_BEGIN_ALLOW_THREADS
    if (!oom) elevation_bounds(axes, n_o, tan_h, tan_v, s_lo, s_hi);
    pptr[0] = 0;
    for (int64_t i = 0; i < n_p && !oom; i++) {
        int64_t m = ptr[i + 1] - ptr[i];
        if (ins_rows < m) {
            free(inside);
            ins_rows = 2 * m;
            inside = malloc((size_t)(ins_rows * (n_o > 0 ? n_o : 1)));
            if (!inside) {
                oom = 1;
                break;
            }
        }
        for (int64_t t = 0; t < m; t++) {
            int64_t q = ptr[i] + t;
            double dx = (double)dirs[3 * q], dy = (double)dirs[3 * q + 1], dz = (double)dirs[3 * q + 2];
            for (int64_t o = 0; o < n_o; o++) {
                const double *A = axes + 9 * o;
                uint8_t in = 0;
                if (!(dz < s_lo[o] || dz > s_hi[o])) {
                    double z = dx * A[0] + dy * A[1] + dz * A[2];
                    if (z > 0) {
                        double x = dx * A[3] + dy * A[4] + dz * A[5];
                        if (!(fabs(x) > tan_h * z)) {
                            double y = dx * A[6] + dy * A[7] + dz * A[8];
                            in = !(fabs(y) > tan_v * z);
                        }
                    }
                }
                inside[t * n_o + o] = in;
            }
        }
        for (int64_t o = 0; o < n_o && !oom; o++) {
            for (int64_t t = 0; t < m; t++) {
                if (!inside[t * n_o + o]) continue;
                if (n >= cap) {
                    int64_t *g = realloc(pface, sizeof(int64_t) * 2 * cap);
                    if (!g) {
                        oom = 1;
                        break;
                    }
                    pface = g;
                    cap *= 2;
                }
                pface[n++] = face[ptr[i] + t];
            }
            pptr[i * n_o + o + 1] = n;
        }
    }
    Py_END_ALLOW_THREADS
    free(s_lo), free(s_hi), free(inside);
    release(b, 5);
    PyObject *res = oom ? PyErr_NoMemory()
                        : PyBytes_FromStringAndSize(n ? (const char *)pface : "", (Py_ssize_t)(n * 8));
    free(pface);
    return res;
}

/* -- greedy set cover ----------------------------------------------------------------------- */
typedef struct {
    double key;
    int64_t j;
} Item;

static inline int less(Item a, Item b) { return a.key < b.key || (a.key == b.key && a.j < b.j); }

static void sift_down(Item *h, int64_t n, int64_t i) {
    for (;;) {
        int64_t a = 2 * i + 1, c = i;
        if (a < n && less(h[a], h[c])) c = a;
        if (a + 1 < n && less(h[a + 1], h[c])) c = a + 1;
        if (c == i) return;
        Item t = h[i];
        h[i] = h[c];
        h[c] = t;
        i = c;
    }
}

static void sift_up(Item *h, int64_t i) {
    while (i > 0) {
        int64_t p = (i - 1) >> 1;
        if (!less(h[i], h[p])) return;
        Item t = h[i];
        h[i] = h[p];
        h[p] = t;
        i = p;
    }
}

/* greedy_sets(pptr, pface, weight, covered, min_gain, max_photos, out) -> photos written. */
static PyObject *greedy_sets(PyObject *self, PyObject *args) {
    PyObject *opp, *opf, *ow, *oc, *oout;
    double min_gain;
    int64_t max_photos;
    if (!PyArg_ParseTuple(args, "OOOOdLO", &opp, &opf, &ow, &oc, &min_gain, &max_photos, &oout))
        return NULL;
    Buf b[5] = {{0}};
    if (get(opp, &b[0], "pptr", 'q', 1, 0, 0, 0) < 0 || get(opf, &b[1], "pface", 'q', 1, 0, 0, 0) < 0 ||
        get(ow, &b[2], "weight", 'd', 1, 0, 0, 0) < 0 || get(oc, &b[3], "covered", '?', 1, 0, 0, 1) < 0 ||
        get(oout, &b[4], "out", 'q', 1, 0, 0, 1) < 0)
        return release(b, 5), NULL;
    const int64_t *pptr = b[0].v.buf, *pface = b[1].v.buf;
    const double *weight = b[2].v.buf;
    uint8_t *covered = b[3].v.buf;
    int64_t *out = b[4].v.buf;
    int64_t n_ph = count(&b[0]) - 1, n_pf = count(&b[1]), n_f = count(&b[2]);
    if (n_ph < 0 || !csr_ok(pptr, n_ph, n_pf) || !all_below(pface, n_pf, n_f) ||
        count(&b[3]) != n_f || max_photos < 0 || count(&b[4]) < max_photos) {
        release(b, 5);
        PyErr_SetString(PyExc_ValueError, "greedy_sets: inconsistent arrays");
        return NULL;
    }
    int64_t *fcount = calloc(n_f + 1, sizeof(int64_t)), *fill = malloc(sizeof(int64_t) * (n_f + 1));
    int64_t *fphoto = malloc(sizeof(int64_t) * (n_pf > 0 ? n_pf : 1));
    double *gain = calloc(n_ph > 0 ? n_ph : 1, sizeof(double));
    Item *heap = malloc(sizeof(Item) * (n_ph > 0 ? n_ph : 1));
    int64_t n = 0;
    if (!fcount || !fill || !fphoto || !gain || !heap) {
        free(fcount), free(fill), free(fphoto), free(gain), free(heap);
        release(b, 5);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (int64_t q = 0; q < n_pf; q++) fcount[pface[q] + 1] += 1;
    for (int64_t f = 0; f < n_f; f++) fcount[f + 1] += fcount[f];
    memcpy(fill, fcount, sizeof(int64_t) * n_f);
    for (int64_t j = 0; j < n_ph; j++)
        for (int64_t q = pptr[j]; q < pptr[j + 1]; q++) {
            int64_t f = pface[q];
            fphoto[fill[f]++] = j;
            if (!covered[f]) gain[j] += weight[f];
        }
    int64_t size = 0;
    for (int64_t j = 0; j < n_ph; j++)
        if (gain[j] >= min_gain) heap[size++] = (Item){-gain[j], j};
    for (int64_t i = size / 2 - 1; i >= 0; i--) sift_down(heap, size, i);
    while (n < max_photos && size > 0) {
        Item top = heap[0];
        heap[0] = heap[--size];
        sift_down(heap, size, 0);
        int64_t j = top.j;
        if (-top.key != gain[j]) { /* stale: the photo lost gain since it was pushed */
            if (gain[j] >= min_gain) {
                heap[size] = (Item){-gain[j], j};
                sift_up(heap, size++);
            }
            continue;
        }
        out[n++] = j;
        for (int64_t q = pptr[j]; q < pptr[j + 1]; q++) {
            int64_t f = pface[q];
            if (covered[f]) continue;
            covered[f] = 1;
            double w = weight[f];
            for (int64_t r = fcount[f]; r < fcount[f + 1]; r++) gain[fphoto[r]] -= w;
        }
        gain[j] = 0.0;
    }
    Py_END_ALLOW_THREADS
    free(fcount), free(fill), free(fphoto), free(gain), free(heap);
    release(b, 5);
    return PyLong_FromLongLong((long long)n);
}

/* -- alternatives --------------------------------------------------------------------------- */
/* alternatives(pptr, pface, weight, cnt, chosen, nb_ptr, nb_idx, pos, n_o, share, out (C, kmax)) */
static PyObject *alternatives(PyObject *self, PyObject *args) {
    PyObject *opp, *opf, *ow, *oc, *och, *onp, *oni, *opos, *oout;
    int64_t n_o;
    double share;
    if (!PyArg_ParseTuple(args, "OOOOOOOOLdO", &opp, &opf, &ow, &oc, &och, &onp, &oni, &opos, &n_o,
                          &share, &oout))
        return NULL;
    Buf b[9] = {{0}};
    if (get(opp, &b[0], "pptr", 'q', 1, 0, 0, 0) < 0 || get(opf, &b[1], "pface", 'q', 1, 0, 0, 0) < 0 ||
        get(ow, &b[2], "weight", 'd', 1, 0, 0, 0) < 0 || get(oc, &b[3], "cnt", 'q', 1, 0, 0, 0) < 0 ||
        get(och, &b[4], "chosen", 'q', 1, 0, 0, 0) < 0 || get(onp, &b[5], "nb_ptr", 'q', 1, 0, 0, 0) < 0 ||
        get(oni, &b[6], "nb_idx", 'q', 1, 0, 0, 0) < 0 || get(opos, &b[7], "pos", 'd', 2, 3, 0, 0) < 0 ||
        get(oout, &b[8], "out", 'q', 2, 0, 0, 1) < 0)
        return release(b, 9), NULL;
    const int64_t *pptr = b[0].v.buf, *pface = b[1].v.buf, *cnt = b[3].v.buf, *chosen = b[4].v.buf;
    const int64_t *nb_ptr = b[5].v.buf, *nb_idx = b[6].v.buf;
    const double *weight = b[2].v.buf, *pos = b[7].v.buf;
    int64_t *out = b[8].v.buf;
    int64_t n_ph = count(&b[0]) - 1, n_pf = count(&b[1]), n_f = count(&b[2]), n_c = count(&b[4]);
    int64_t n_pos = b[7].v.shape[0], kmax = b[8].v.shape[1];
    if (n_ph < 0 || n_o < 1 || !csr_ok(pptr, n_ph, n_pf) || !all_below(pface, n_pf, n_f) ||
        count(&b[3]) != n_f || !all_below(chosen, n_c, n_ph) || count(&b[5]) != n_c + 1 ||
        !csr_ok(nb_ptr, n_c, count(&b[6])) || !all_below(nb_idx, count(&b[6]), n_pos) ||
        n_pos > n_ph / n_o || b[8].v.shape[0] != n_c) {
        release(b, 9);
        PyErr_SetString(PyExc_ValueError, "alternatives: inconsistent arrays");
        return NULL;
    }
    for (int64_t c = 0; c < n_c; c++)
        if (chosen[c] / n_o >= n_pos) {
            release(b, 9);
            PyErr_SetString(PyExc_ValueError, "alternatives: a chosen photo has no position");
            return NULL;
        }
    uint8_t *mark = calloc(n_f > 0 ? n_f : 1, 1);
    double *best_g = malloc(sizeof(double) * (kmax > 0 ? kmax : 1));
    double *best_d = malloc(sizeof(double) * (kmax > 0 ? kmax : 1));
    if (!mark || !best_g || !best_d) {
        free(mark), free(best_g), free(best_d);
        release(b, 9);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (int64_t q = 0; q < n_c * kmax; q++) out[q] = -1;
    for (int64_t c = 0; c < n_c; c++) {
        int64_t j = chosen[c], p0 = j / n_o;
        int64_t *row = out + c * kmax;
        double tot = 0.0;
        for (int64_t q = pptr[j]; q < pptr[j + 1]; q++) {
            int64_t f = pface[q];
            if (cnt[f] == 1 && weight[f] > 0) {
                mark[f] = 1;
                tot += weight[f];
            }
        }
        if (tot > 0) {
            for (int64_t k = 0; k < kmax; k++) best_g[k] = -1.0, best_d[k] = 0.0;
            for (int64_t r = nb_ptr[c]; r < nb_ptr[c + 1]; r++) {
                int64_t p = nb_idx[r];
                if (p == p0) continue;
                double g_p = -1.0;
                int64_t j_p = -1;
                for (int64_t o = 0; o < n_o; o++) {
                    int64_t j2 = p * n_o + o;
                    double g = 0.0;
                    for (int64_t q = pptr[j2]; q < pptr[j2 + 1]; q++)
                        if (mark[pface[q]]) g += weight[pface[q]];
                    if (g > g_p) {
                        g_p = g;
                        j_p = j2;
                    }
                }
                if (g_p < share * tot) continue;
                double dd = 0.0;
                for (int a = 0; a < 3; a++) {
                    double e = pos[3 * p + a] - pos[3 * p0 + a];
                    dd += e * e;
                }
                int64_t k = kmax;
                while (k > 0 && (best_g[k - 1] < g_p || (best_g[k - 1] == g_p && best_d[k - 1] > dd)))
                    k -= 1;
                if (k >= kmax) continue;
                for (int64_t m = kmax - 1; m > k; m--) {
                    best_g[m] = best_g[m - 1];
                    best_d[m] = best_d[m - 1];
                    row[m] = row[m - 1];
                }
                best_g[k] = g_p;
                best_d[k] = dd;
                row[k] = j_p;
            }
        }
        for (int64_t q = pptr[j]; q < pptr[j + 1]; q++) mark[pface[q]] = 0;
    }
    Py_END_ALLOW_THREADS
    free(mark), free(best_g), free(best_d);
    release(b, 9);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"photo_lists", photo_lists, METH_VARARGS,
     "photo_lists(ptr, face, dirs, axes, tan_h, tan_v, pptr) -> pface int64 bytes"},
    {"greedy_sets", greedy_sets, METH_VARARGS,
     "greedy_sets(pptr, pface, weight, covered, min_gain, max_photos, out) -> photos written"},
    {"alternatives", alternatives, METH_VARARGS,
     "alternatives(pptr, pface, weight, cnt, chosen, nb_ptr, nb_idx, pos, n_o, share, out)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ccover",
                                    "Set-cover kernels in C (see _ccover.c).", -1, methods};

PyMODINIT_FUNC PyInit__ccover(void) { return PyModule_Create(&module); }
