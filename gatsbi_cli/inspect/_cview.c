/* Viewpoint-search kernels compiled ahead of time (a C extension built at install; the numba
 * kernels in _kernels.py are the fallback where no C compiler was available, and the reference:
 * tests/inspect/test_cview.py compares the two bit for bit).
 *
 * - dilate: where some obstacle voxel with a free face neighbour lies at an offset of a
 *   structuring element;
 * - search_clusters: every cluster's visible candidate voxels with their best face, table rows
 *   visited best view first, lines of sight by exact voxel traversal (Amanatides-Woo) from the
 *   face outwards, with no grazing views through voxel edges or corners;
 * - farthest_points: farthest-point sampling per group (ties: the earlier row).
 * The same visiting order, float64 arithmetic and tie-breaks as _kernels.py.
 *
 * Arrays come in through the buffer protocol (no NumPy headers needed to build); their element
 * types, sizes and contiguity are checked. The kernels release the GIL.
 */
#include "../_cbuf.h"
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define VP_NOT_FREE 0
#define VP_OK 5
#define VP_VISIBLE 6

static const int64_t NORMALS[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                      {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};



static int same_shape(Buf *a, Buf *b) {
    for (int i = 0; i < 3; i++)
        if (a->v.shape[i] != b->v.shape[i]) return 0;
    return 1;
}

/* -- dilate --------------------------------------------------------------------------------- */
static PyObject *dilate(PyObject *self, PyObject *args) {
    PyObject *oo, *of, *os, *oout;
    if (!PyArg_ParseTuple(args, "OOOO", &oo, &of, &os, &oout)) return NULL;
    Buf b[4] = {{0}};
    if (get(oo, &b[0], "obstacle", '?', 3, 0, 0, 0) < 0 || get(of, &b[1], "free", '?', 3, 0, 0, 0) < 0 ||
        get(os, &b[2], "struct", 'q', 2, 3, 0, 0) < 0 || get(oout, &b[3], "out", '?', 3, 0, 0, 1) < 0)
        return release(b, 4), NULL;
    if (!same_shape(&b[0], &b[1]) || !same_shape(&b[0], &b[3])) {
        release(b, 4);
        PyErr_SetString(PyExc_ValueError, "obstacle, free and out must have the same shape");
        return NULL;
    }
    const uint8_t *obst = b[0].v.buf, *free_ = b[1].v.buf;
    const int64_t *st = b[2].v.buf;
    uint8_t *out = b[3].v.buf;
    int64_t nx = b[0].v.shape[0], ny = b[0].v.shape[1], nz = b[0].v.shape[2], ns = b[2].v.shape[0];
    Py_BEGIN_ALLOW_THREADS
    memset(out, 0, (size_t)(nx * ny * nz));
    for (int64_t i = 0; i < nx; i++)
        for (int64_t j = 0; j < ny; j++)
            for (int64_t k = 0; k < nz; k++) {
                int64_t q = (i * ny + j) * nz + k;
                if (!obst[q]) continue;
                int surface = (i > 0 && free_[q - ny * nz]) || (i + 1 < nx && free_[q + ny * nz]) ||
                              (j > 0 && free_[q - nz]) || (j + 1 < ny && free_[q + nz]) ||
                              (k > 0 && free_[q - 1]) || (k + 1 < nz && free_[q + 1]);
                if (!surface) continue;
                for (int64_t s = 0; s < ns; s++) {
                    int64_t a = i + st[3 * s], bb = j + st[3 * s + 1], c = k + st[3 * s + 2];
                    if (a >= 0 && a < nx && bb >= 0 && bb < ny && c >= 0 && c < nz)
                        out[(a * ny + bb) * nz + c] = 1;
                }
            }
    Py_END_ALLOW_THREADS
    release(b, 4);
    Py_RETURN_NONE;
}

/* -- lines of sight ------------------------------------------------------------------------- */
static inline void axis(double d, double first, int64_t *s, double *t, double *dt) {
    if (d > 0) {
        *s = 1, *t = first / d, *dt = 1.0 / d;
    } else if (d < 0) {
        *s = -1, *t = first / -d, *dt = 1.0 / -d;
    } else {
        *s = 0, *t = INFINITY, *dt = INFINITY;
    }
}

/* _kernels.line_of_sight: from the centre of face `face` of voxel tgt to the centre of voxel vp
 * (both inside the box, so the segment is too; a step outside it is refused, not read). */
static int line_of_sight(const uint8_t *passable, int64_t nvox, int64_t ny, int64_t nz,
                         const int64_t *vp, const int64_t *tgt, int64_t face) {
    int64_t n0 = NORMALS[face][0], n1 = NORMALS[face][1], n2 = NORMALS[face][2];
    int64_t sx, sy, sz;
    double tx, ty, tz, dx, dy, dz;
    axis((double)(vp[0] - tgt[0]) - 0.5 * (double)n0, n0 != 0 ? 1.0 : 0.5, &sx, &tx, &dx);
    axis((double)(vp[1] - tgt[1]) - 0.5 * (double)n1, n1 != 0 ? 1.0 : 0.5, &sy, &ty, &dy);
    axis((double)(vp[2] - tgt[2]) - 0.5 * (double)n2, n2 != 0 ? 1.0 : 0.5, &sz, &tz, &dz);
    int64_t ox = sx * ny * nz, oy = sy * nz, oz = sz;
    int64_t cur = ((tgt[0] + n0) * ny + (tgt[1] + n1)) * nz + (tgt[2] + n2);
    int64_t end = (vp[0] * ny + vp[1]) * nz + vp[2];
#define PASS(q) ((q) >= 0 && (q) < nvox && passable[q])
    if (!PASS(cur)) return 0;
    const double eps = 1e-9;
    for (int64_t it = 0; it < ((int64_t)1 << 20); it++) {
        if (cur == end) return 1;
        double t = tx < (ty < tz ? ty : tz) ? tx : (ty < tz ? ty : tz);
        if (t > 1.0 + eps) return 0;
        int bx = tx <= t + eps, by = ty <= t + eps, bz = tz <= t + eps;
        int nt = bx + by + bz;
        int64_t step = 0;
        if (bx) step += ox, tx += dx;
        if (by) step += oy, ty += dy;
        if (bz) step += oz, tz += dz;
        if (nt > 1) {
            if (bx && !PASS(cur + ox)) return 0;
            if (by && !PASS(cur + oy)) return 0;
            if (bz && !PASS(cur + oz)) return 0;
            if (nt == 3 && !(PASS(cur + ox + oy) && PASS(cur + ox + oz) && PASS(cur + oy + oz)))
                return 0;
        }
        cur += step;
        if (!PASS(cur)) return 0;
    }
#undef PASS
    return 0;
}

typedef struct {
    int64_t *cl, *lin, *f, *t;
    int64_t n, cap;
} Out4;

static int out_push(Out4 *o, int64_t cl, int64_t lin, int64_t f, int64_t t) {
    if (o->n == o->cap) {
        int64_t cap = o->cap ? 2 * o->cap : 1 << 14;
        int64_t **arrs[4] = {&o->cl, &o->lin, &o->f, &o->t};
        for (int a = 0; a < 4; a++) {
            int64_t *p = realloc(*arrs[a], sizeof(int64_t) * cap);
            if (!p) return -1;
            *arrs[a] = p;
        }
        o->cap = cap;
    }
    o->cl[o->n] = cl, o->lin[o->n] = lin, o->f[o->n] = f, o->t[o->n] = t;
    o->n += 1;
    return 0;
}

/* search_clusters(shape, passable, vp_stage, face_vox, face_ptr, tab_off, tab_dir, row_order,
 * reach, n_vis, n_los) -> (cluster, lin, face, row) as bytearrays of int64; reach (C,) int8,
 * n_vis and n_los (C,) int64 written (see _kernels.search_clusters). */
static PyObject *search_clusters(PyObject *self, PyObject *args) {
    int64_t nx, ny, nz;
    PyObject *op, *ost, *ofv, *ofp, *oto, *otd, *oro, *ore, *onv, *onl;
    if (!PyArg_ParseTuple(args, "(LLL)OOOOOOOOOO", &nx, &ny, &nz, &op, &ost, &ofv, &ofp, &oto,
                          &otd, &oro, &ore, &onv, &onl))
        return NULL;
    Buf b[10] = {{0}};
    if (get(op, &b[0], "passable", '?', 1, 0, 0, 0) < 0 || get(ost, &b[1], "vp_stage", 'b', 3, 0, 0, 0) < 0 ||
        get(ofv, &b[2], "face_vox", 'q', 2, 3, 0, 0) < 0 || get(ofp, &b[3], "face_ptr", 'q', 1, 0, 0, 0) < 0 ||
        get(oto, &b[4], "tab_off", 'q', 2, 3, 0, 0) < 0 || get(otd, &b[5], "tab_dir", 'q', 1, 0, 0, 0) < 0 ||
        get(oro, &b[6], "row_order", 'q', 1, 0, 0, 0) < 0 || get(ore, &b[7], "reach", 'b', 1, 0, 0, 1) < 0 ||
        get(onv, &b[8], "n_vis", 'q', 1, 0, 0, 1) < 0 || get(onl, &b[9], "n_los", 'q', 1, 0, 0, 1) < 0)
        return release(b, 10), NULL;
    int64_t nvox = nx * ny * nz, n_face = b[2].v.shape[0], n_tab = b[4].v.shape[0];
    int64_t n_ptr = count(&b[3]), n_clusters = (n_ptr - 1) / 6;
    const int64_t *fp = b[3].v.buf, *td = b[5].v.buf, *ro = b[6].v.buf;
    int bad = nx < 0 || ny < 0 || nz < 0 || count(&b[0]) != nvox || b[1].v.shape[0] != nx ||
              b[1].v.shape[1] != ny || b[1].v.shape[2] != nz || n_ptr < 1 ||
              (n_ptr - 1) % 6 != 0 || count(&b[5]) != n_tab || count(&b[7]) != n_clusters ||
              count(&b[8]) != n_clusters || count(&b[9]) != n_clusters;
    for (int64_t q = 0; !bad && q < n_ptr; q++) bad = fp[q] < 0 || fp[q] > n_face || (q && fp[q] < fp[q - 1]);
    for (int64_t q = 0; !bad && q < count(&b[6]); q++) bad = ro[q] < 0 || ro[q] >= n_tab;
    for (int64_t q = 0; !bad && q < n_tab; q++) bad = td[q] < 0 || td[q] > 5;
    if (bad) {
        release(b, 10);
        PyErr_SetString(PyExc_ValueError, "search_clusters: inconsistent arrays");
        return NULL;
    }
    const uint8_t *passable = b[0].v.buf;
    const int8_t *stage = b[1].v.buf;
    const int64_t *fv = b[2].v.buf, *to = b[4].v.buf;
    int8_t *reach = b[7].v.buf;
    int64_t *n_vis = b[8].v.buf, *n_los = b[9].v.buf, n_rows = count(&b[6]);
    uint8_t *seen = calloc(nvox > 0 ? nvox : 1, 1);
    Out4 o = {NULL, NULL, NULL, NULL, 0, 0};
    int oom = seen == NULL;
    Py_BEGIN_ALLOW_THREADS
    for (int64_t c = 0; c < n_clusters && !oom; c++) {
        reach[c] = -1, n_vis[c] = 0, n_los[c] = 0;
        if (fp[6 * c + 6] == fp[6 * c]) continue;
        int8_t r = VP_NOT_FREE;
        int64_t n_touch = 0, checks = 0;
        for (int64_t oi = 0; oi < n_rows && !oom; oi++) {
            int64_t t = ro[oi], d = td[t];
            for (int64_t g = fp[6 * c + d]; g < fp[6 * c + d + 1]; g++) {
                const int64_t *tgt = fv + 3 * g;
                int64_t vp[3] = {tgt[0] + to[3 * t], tgt[1] + to[3 * t + 1], tgt[2] + to[3 * t + 2]};
                if (vp[0] < 0 || vp[1] < 0 || vp[2] < 0 || vp[0] >= nx || vp[1] >= ny || vp[2] >= nz)
                    continue;
                int64_t lin = (vp[0] * ny + vp[1]) * nz + vp[2];
                int8_t s = stage[lin];
                if (s < VP_OK) {
                    if (r < s) r = s;
                    continue;
                }
                if (r < VP_OK) r = VP_OK;
                if (seen[lin]) continue;
                checks += 1;
                if (line_of_sight(passable, nvox, ny, nz, vp, tgt, d)) {
                    seen[lin] = 1;
                    if (out_push(&o, c, lin, g, t) < 0) {
                        oom = 1;
                        break;
                    }
                    n_touch += 1;
                }
            }
        }
        if (n_touch > 0) r = VP_VISIBLE;
        reach[c] = r, n_vis[c] = n_touch, n_los[c] = checks;
        for (int64_t i = o.n - n_touch; i < o.n; i++) seen[o.lin[i]] = 0;
    }
    Py_END_ALLOW_THREADS
    free(seen);
    release(b, 10);
    PyObject *res = NULL;
    if (oom) {
        PyErr_NoMemory();
    } else {
        static const char none[1] = {0}; /* no viewpoint: empty bytes, not None */
        Py_ssize_t len = (Py_ssize_t)(o.n * 8);
        res = Py_BuildValue("(y#y#y#y#)", o.n ? (char *)o.cl : none, len,
                            o.n ? (char *)o.lin : none, len, o.n ? (char *)o.f : none, len,
                            o.n ? (char *)o.t : none, len);
    }
    free(o.cl), free(o.lin), free(o.f), free(o.t);
    return res;
}

/* -- farthest points ------------------------------------------------------------------------ */
/* farthest_points(pos (M, 3), starts (G+1,), k, out (M,)) -> rows written to out. */
static PyObject *farthest_points(PyObject *self, PyObject *args) {
    PyObject *op, *os, *oout;
    int64_t k;
    if (!PyArg_ParseTuple(args, "OOLO", &op, &os, &k, &oout)) return NULL;
    Buf b[3] = {{0}};
    if (get(op, &b[0], "pos", 'd', 2, 3, 0, 0) < 0 || get(os, &b[1], "starts", 'q', 1, 0, 0, 0) < 0 ||
        get(oout, &b[2], "out", 'q', 1, 0, 0, 1) < 0)
        return release(b, 3), NULL;
    int64_t m = b[0].v.shape[0], ng = count(&b[1]) - 1;
    const double *pos = b[0].v.buf;
    const int64_t *st = b[1].v.buf;
    int bad = count(&b[2]) != m;
    for (int64_t g = 0; !bad && g <= ng; g++) bad = st[g] < 0 || st[g] > m || (g && st[g] < st[g - 1]);
    if (bad) {
        release(b, 3);
        PyErr_SetString(PyExc_ValueError, "farthest_points: out must hold M rows and starts rise within 0..M");
        return NULL;
    }
    int64_t *out = b[2].v.buf;
    double *dmin = malloc(sizeof(double) * (m > 0 ? m : 1));
    uint8_t *picked = calloc(m > 0 ? m : 1, 1);
    if (!dmin || !picked) {
        free(dmin), free(picked);
        release(b, 3);
        return PyErr_NoMemory();
    }
    int64_t n_out = 0;
    Py_BEGIN_ALLOW_THREADS
    for (int64_t g = 0; g < ng; g++) {
        int64_t a = st[g], e = st[g + 1];
        if (e - a <= k) {
            for (int64_t i = a; i < e; i++) out[n_out++] = i;
            continue;
        }
        for (int64_t i = a; i < e; i++) dmin[i] = INFINITY;
        int64_t cur = a;
        for (int64_t it = 0; it < k; it++) {
            picked[cur] = 1;
            out[n_out++] = cur;
            double px = pos[3 * cur], py = pos[3 * cur + 1], pz = pos[3 * cur + 2];
            double bestd = -1.0;
            int64_t nxt = -1;
            for (int64_t i = a; i < e; i++) {
                double dx = pos[3 * i] - px, dy = pos[3 * i + 1] - py, dz = pos[3 * i + 2] - pz;
                double dd = dx * dx + dy * dy + dz * dz;
                if (dd < dmin[i]) dmin[i] = dd;
                if (!picked[i] && dmin[i] > bestd) {
                    bestd = dmin[i];
                    nxt = i;
                }
            }
            if (nxt < 0) break;
            cur = nxt;
        }
    }
    Py_END_ALLOW_THREADS
    free(dmin), free(picked);
    release(b, 3);
    return PyLong_FromLongLong((long long)n_out);
}

static PyMethodDef methods[] = {
    {"dilate", dilate, METH_VARARGS, "dilate(obstacle, free, struct, out)"},
    {"search_clusters", search_clusters, METH_VARARGS,
     "search_clusters((nx, ny, nz), passable, vp_stage, face_vox, face_ptr, tab_off, tab_dir,"
     " row_order, reach, n_vis, n_los) -> (cluster, lin, face, row) int64 bytes"},
    {"farthest_points", farthest_points, METH_VARARGS,
     "farthest_points(pos, starts, k, out) -> rows written"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cview",
                                    "Viewpoint-search kernels in C (see _cview.c).", -1, methods};

PyMODINIT_FUNC PyInit__cview(void) { return PyModule_Create(&module); }
