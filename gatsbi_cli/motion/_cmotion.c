/* Safe-grid kernels compiled ahead of time (a C extension built at install; the numba kernels
 * in _edt.py and _gridpath.py are the fallback where no C compiler was available, and the
 * reference: tests/motion/test_cmotion.py compares the two bit for bit).
 *
 * - The exact squared Euclidean distance transform of the half-voxel node grid (Felzenszwalb &
 *   Huttenlocher's lower envelope of parabolas, one axis at a time: z, then y, then x), with the
 *   same float64 arithmetic per line and the same float32 rounding between passes as _edt.py.
 *   The lines of a pass are independent, so they are shared among threads: the result is the
 *   same at any thread count.
 * - The search graph over the nodes (26-connected; an edge keeps the rule's distance when
 *   sqrt(d1) + sqrt(d2) - L >= 2 req per obstacle kind, the square roots in float32 as numba
 *   types them): A*, connected components, and two breadth-first floods that meet or prove
 *   their seeds apart. The same visiting order, tie-breaks and float32/float64 roundings as
 *   _gridpath.py, so paths, labels and answers are identical.
 *
 * Arrays come in through the buffer protocol (no NumPy headers needed to build); their element
 * types, sizes and contiguity are checked. The kernels release the GIL.
 */
#include "../_cbuf.h"
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define BIG 1e20
#define MAX_THREADS 64
#define BLK 16



/* -- the distance transform ----------------------------------------------------------------- */

/* 1-D squared distance transform of f[:n] (>= BIG: no site) into d[:n] (_edt._envelope). */
static void envelope(const double *f, double *d, int64_t *v, double *z, int64_t n) {
    int64_t k = -1;
    double s = 0.0;
    for (int64_t q = 0; q < n; q++) {
        double fq = f[q];
        if (fq >= BIG) continue;
        while (k >= 0) {
            int64_t p = v[k];
            s = ((fq + (double)(q * q)) - (f[p] + (double)(p * p))) /
                (2.0 * (double)q - 2.0 * (double)p);
            if (s <= z[k])
                k -= 1;
            else
                break;
        }
        if (k < 0) {
            k = 0;
            v[0] = q;
            z[0] = -BIG;
            z[1] = BIG;
        } else {
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = BIG;
        }
    }
    if (k < 0) {
        for (int64_t q = 0; q < n; q++) d[q] = BIG;
        return;
    }
    int64_t j = 0;
    for (int64_t q = 0; q < n; q++) {
        while (z[j + 1] < (double)q) j += 1;
        int64_t p = v[j];
        d[q] = (double)((q - p) * (q - p)) + f[p];
    }
}

typedef struct {
    float *out;
    int64_t mx, my, mz, m;
    int pass;            /* 0: z lines, 1: y lines (per x slab), 2: x lines (per y slab) */
    int64_t start, stop; /* slabs of this thread */
    int failed;
} EdtJob;

/* Lines along an axis of stride `step`, `len` long, for `cols` columns starting at base with
 * column stride 1 (y and x passes: BLK columns gathered at a time, as _edt._slab_pass does). */
static void columns(float *base, int64_t len, int64_t step, int64_t cols, double *f, double *d,
                    int64_t *v, double *z, double *fb) {
    for (int64_t k0 = 0; k0 < cols; k0 += BLK) {
        int64_t kk = cols - k0 < BLK ? cols - k0 : BLK;
        for (int64_t a = 0; a < len; a++)
            for (int64_t t = 0; t < kk; t++) fb[a * BLK + t] = (double)base[a * step + k0 + t];
        for (int64_t t = 0; t < kk; t++) {
            for (int64_t a = 0; a < len; a++) f[a] = fb[a * BLK + t];
            envelope(f, d, v, z, len);
            for (int64_t a = 0; a < len; a++) fb[a * BLK + t] = d[a];
        }
        for (int64_t a = 0; a < len; a++)
            for (int64_t t = 0; t < kk; t++) base[a * step + k0 + t] = (float)fb[a * BLK + t];
    }
}

static void *edt_work(void *arg) {
    EdtJob *J = (EdtJob *)arg;
    int64_t m = J->m;
    double *f = malloc(sizeof(double) * m), *d = malloc(sizeof(double) * m);
    double *z = malloc(sizeof(double) * (m + 1)), *fb = malloc(sizeof(double) * m * BLK);
    int64_t *v = malloc(sizeof(int64_t) * m);
    if (!f || !d || !z || !fb || !v) {
        J->failed = 1;
    } else {
        int64_t my = J->my, mz = J->mz;
        for (int64_t s = J->start; s < J->stop; s++) {
            if (J->pass == 0) {
                for (int64_t j = 0; j < my; j++) {
                    float *line = J->out + (s * my + j) * mz;
                    for (int64_t k = 0; k < mz; k++) f[k] = (double)line[k];
                    envelope(f, d, v, z, mz);
                    for (int64_t k = 0; k < mz; k++) line[k] = (float)d[k];
                }
            } else if (J->pass == 1) {
                columns(J->out + s * my * mz, my, mz, mz, f, d, v, z, fb);
            } else {
                columns(J->out + s * mz, J->mx, my * mz, mz, f, d, v, z, fb);
            }
        }
    }
    free(f), free(d), free(z), free(fb), free(v);
    return NULL;
}

/* One pass over `slabs` slabs shared among `threads` threads; 0 ok, -1 out of memory. */
static int edt_pass(float *out, int64_t mx, int64_t my, int64_t mz, int pass, int64_t slabs,
                    int threads) {
    int64_t m = mx > my ? mx : my;
    m = m > mz ? m : mz;
    if (threads > slabs) threads = (int)(slabs > 0 ? slabs : 1);
    if (threads < 1) threads = 1;
    EdtJob jobs[MAX_THREADS];
    pthread_t tid[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int t = 0; t < threads; t++) {
        jobs[t] = (EdtJob){out, mx, my, mz, m, pass, slabs * t / threads,
                           slabs * (t + 1) / threads, 0};
    }
    for (int t = 1; t < threads; t++)
        started[t] = pthread_create(&tid[t], NULL, edt_work, &jobs[t]) == 0;
    edt_work(&jobs[0]);
    for (int t = 1; t < threads; t++) {
        if (started[t])
            pthread_join(tid[t], NULL);
        else
            edt_work(&jobs[t]); /* no thread to spare: this one does its share */
    }
    for (int t = 0; t < threads; t++)
        if (jobs[t].failed) return -1;
    return 0;
}

static int threads_arg(int threads) {
    return threads < 1 ? 1 : (threads > MAX_THREADS ? MAX_THREADS : threads);
}

static PyObject *sq_edt_inplace(PyObject *self, PyObject *args) {
    PyObject *o;
    int threads = 1;
    if (!PyArg_ParseTuple(args, "O|i", &o, &threads)) return NULL;
    Buf b[1] = {{0}};
    if (get(o, &b[0], "out", 'f', 3, 0, 0, 1) < 0) return release(b, 1), NULL;
    float *out = b[0].v.buf;
    int64_t mx = b[0].v.shape[0], my = b[0].v.shape[1], mz = b[0].v.shape[2];
    int bad = 0;
    threads = threads_arg(threads);
    if (mx > 0 && my > 0 && mz > 0) {
        Py_BEGIN_ALLOW_THREADS
        bad = edt_pass(out, mx, my, mz, 0, mx, threads) || edt_pass(out, mx, my, mz, 1, mx, threads) ||
              edt_pass(out, mx, my, mz, 2, my, threads);
        Py_END_ALLOW_THREADS
    }
    release(b, 1);
    if (bad) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* out (2nx+1, 2ny+1, 2nz+1) float32: 0 at every node in the closed box of an obstacle voxel of
 * obst (nx, ny, nz) bool, the rest left as it is (_edt.node_sq_distance before its transform). */
static PyObject *mark_sites(PyObject *self, PyObject *args) {
    PyObject *oo, *oout;
    if (!PyArg_ParseTuple(args, "OO", &oo, &oout)) return NULL;
    Buf b[2] = {{0}};
    if (get(oo, &b[0], "obst", '?', 3, 0, 0, 0) < 0 || get(oout, &b[1], "out", 'f', 3, 0, 0, 1) < 0)
        return release(b, 2), NULL;
    Py_ssize_t *s = b[0].v.shape, *t = b[1].v.shape;
    if (t[0] != 2 * s[0] + 1 || t[1] != 2 * s[1] + 1 || t[2] != 2 * s[2] + 1) {
        release(b, 2);
        PyErr_SetString(PyExc_ValueError, "out must have shape (2nx+1, 2ny+1, 2nz+1) of obst");
        return NULL;
    }
    const uint8_t *obst = b[0].v.buf;
    float *out = b[1].v.buf;
    int64_t nx = s[0], ny = s[1], nz = s[2], NY = t[1], NZ = t[2];
    Py_BEGIN_ALLOW_THREADS
    for (int64_t a = 0; a < nx; a++)
        for (int64_t bb = 0; bb < ny; bb++)
            for (int64_t c = 0; c < nz; c++) {
                if (!obst[(a * ny + bb) * nz + c]) continue;
                for (int64_t i = 2 * a; i < 2 * a + 3; i++)
                    for (int64_t j = 2 * bb; j < 2 * bb + 3; j++)
                        for (int64_t k = 2 * c; k < 2 * c + 3; k++) out[(i * NY + j) * NZ + k] = 0.0f;
            }
    Py_END_ALLOW_THREADS
    release(b, 2);
    Py_RETURN_NONE;
}

/* out uint8 (same size as d2): 2 where d2 >= sure2, 1 where d2 >= thr2, else 0. */
static PyObject *node_codes(PyObject *self, PyObject *args) {
    PyObject *od, *oout;
    double thr2, sure2;
    if (!PyArg_ParseTuple(args, "OddO", &od, &thr2, &sure2, &oout)) return NULL;
    Buf b[2] = {{0}};
    if (get(od, &b[0], "d2", 'f', -1, 0, 0, 0) < 0 ||
        get_n(oout, &b[1], "out", 'B', -1, count(&b[0]), 1) < 0)
        return release(b, 2), NULL;
    const float *d2 = b[0].v.buf;
    uint8_t *out = b[1].v.buf;
    Py_ssize_t n = count(&b[0]);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t q = 0; q < n; q++) {
        double x = (double)d2[q];
        out[q] = x >= sure2 ? 2 : (x >= thr2 ? 1 : 0);
    }
    Py_END_ALLOW_THREADS
    release(b, 2);
    Py_RETURN_NONE;
}

/* -- the search graph ----------------------------------------------------------------------- */
typedef struct {
    const uint8_t *code;
    const float *d2a, *d2b;
    double req0, req1;
    int64_t nx, ny, nz;
    const int64_t *off; /* (26, 3) */
    const double *len;  /* (26,) */
    int64_t n_off;
} Graph;

/* _gridpath._edge_ok: numba takes float32 square roots of the float32 distances and adds them
 * in float32; the length is float64. */
static inline int edge_ok(const Graph *G, int64_t n, int64_t m, double ln) {
    float sa = sqrtf(G->d2a[n]) + sqrtf(G->d2a[m]);
    if ((double)sa - ln < G->req0) return 0;
    float sb = sqrtf(G->d2b[n]) + sqrtf(G->d2b[m]);
    return (double)sb - ln >= G->req1;
}

static inline int64_t neighbour(const Graph *G, int64_t i, int64_t j, int64_t k, int64_t o) {
    int64_t ii = i + G->off[3 * o], jj = j + G->off[3 * o + 1], kk = k + G->off[3 * o + 2];
    if (ii < 0 || jj < 0 || kk < 0 || ii >= G->nx || jj >= G->ny || kk >= G->nz) return -1;
    return (ii * G->ny + jj) * G->nz + kk;
}

/* Whether an nx * ny * nz grid (each >= 0) numbers its nodes in int32 (queues, parents). */
static int shape_fits(int64_t nx, int64_t ny, int64_t nz) {
    if (nx == 0 || ny == 0 || nz == 0) return 1;
    return nx <= INT32_MAX / ny && nx * ny <= INT32_MAX / nz;
}

/* Parse (code, d2a, d2b, twice_req, nx, ny, nz) and (offsets, lengths) into G; b[0..5] held. */
static int graph_of(Graph *G, Buf *b, PyObject *oc, PyObject *oa, PyObject *ob, PyObject *ot,
                    PyObject *oo, PyObject *ol, int64_t nx, int64_t ny, int64_t nz) {
    if (nx < 0 || ny < 0 || nz < 0) {
        PyErr_SetString(PyExc_ValueError, "negative grid shape");
        return -1;
    }
    if (!shape_fits(nx, ny, nz)) {
        PyErr_SetString(PyExc_ValueError, "grid shape has more nodes than 32-bit node numbers hold");
        return -1;
    }
    int64_t n_all = nx * ny * nz;
    if (get_n(oc, &b[0], "code", 'B', 1, n_all, 0) < 0 || get_n(oa, &b[1], "d2a", 'f', 1, n_all, 0) < 0 ||
        get_n(ob, &b[2], "d2b", 'f', 1, n_all, 0) < 0 ||
        get_n(ot, &b[3], "twice_req", 'd', 1, 2, 0) < 0 ||
        get(oo, &b[4], "offsets", 'q', 2, 0, 0, 0) < 0 || get(ol, &b[5], "lengths", 'd', 1, 0, 0, 0) < 0)
        return -1;
    if (b[4].v.shape[1] != 3 || count(&b[5]) != b[4].v.shape[0]) {
        PyErr_SetString(PyExc_ValueError, "offsets must be (K, 3) and lengths (K,)");
        return -1;
    }
    const int64_t *off = b[4].v.buf;
    for (Py_ssize_t q = 0; q < 3 * b[4].v.shape[0]; q++)
        if (off[q] < -INT32_MAX || off[q] > INT32_MAX) {
            PyErr_SetString(PyExc_ValueError, "a neighbour offset is larger than the grid");
            return -1;
        }
    const double *tr = b[3].v.buf;
    *G = (Graph){b[0].v.buf, b[1].v.buf, b[2].v.buf, tr[0], tr[1], nx, ny, nz,
                 b[4].v.buf, b[5].v.buf, b[4].v.shape[0]};
    return 0;
}

/* labels (N,) int32 written: connected components of the graph (0 = blocked node). */
static PyObject *label_graph(PyObject *self, PyObject *args) {
    PyObject *oc, *oa, *ob, *ot, *oo, *ol, *olab;
    int64_t nx, ny, nz;
    if (!PyArg_ParseTuple(args, "OOOOLLLOOO", &oc, &oa, &ob, &ot, &nx, &ny, &nz, &oo, &ol, &olab))
        return NULL;
    Buf b[7] = {{0}};
    Graph G;
    if (graph_of(&G, b, oc, oa, ob, ot, oo, ol, nx, ny, nz) < 0 ||
        get_n(olab, &b[6], "labels", 'i', 1, nx * ny * nz, 1) < 0) /* shape checked first */
        return release(b, 7), NULL;
    int32_t *labels = b[6].v.buf;
    int64_t n_all = nx * ny * nz, nyz = ny * nz;
    int32_t *queue = malloc(sizeof(int32_t) * (n_all > 0 ? n_all : 1));
    if (!queue) return release(b, 7), PyErr_NoMemory();
    Py_BEGIN_ALLOW_THREADS
    memset(labels, 0, sizeof(int32_t) * n_all);
    int32_t nxt = 0;
    for (int64_t seed = 0; seed < n_all; seed++) {
        if (G.code[seed] == 0 || labels[seed] != 0) continue;
        nxt += 1;
        labels[seed] = nxt;
        int64_t head = 0, tail = 1;
        queue[0] = (int32_t)seed;
        while (head < tail) {
            int64_t n = queue[head++];
            int64_t i = n / nyz, j = (n / nz) % ny, k = n % nz;
            for (int64_t o = 0; o < G.n_off; o++) {
                int64_t m = neighbour(&G, i, j, k, o);
                if (m < 0 || G.code[m] == 0 || labels[m] != 0) continue;
                if (!edge_ok(&G, n, m, G.len[o])) continue;
                labels[m] = nxt;
                queue[tail++] = (int32_t)m;
            }
        }
    }
    Py_END_ALLOW_THREADS
    free(queue);
    release(b, 7);
    Py_RETURN_NONE;
}

/* 1 when the graph joins a node of seeds_a to one of seeds_b, 0 when proved apart, -1 when
 * `limit` nodes were taken without either (_gridpath.flood_meet). */
static PyObject *flood_meet(PyObject *self, PyObject *args) {
    PyObject *oc, *oa, *ob, *ot, *osa, *osb, *oo, *ol;
    int64_t nx, ny, nz, limit;
    if (!PyArg_ParseTuple(args, "OOOOLLLOOOOL", &oc, &oa, &ob, &ot, &nx, &ny, &nz, &osa, &osb, &oo,
                          &ol, &limit))
        return NULL;
    Buf b[8] = {{0}};
    Graph G;
    if (graph_of(&G, b, oc, oa, ob, ot, oo, ol, nx, ny, nz) < 0 ||
        get(osa, &b[6], "seeds_a", 'q', 1, 0, 0, 0) < 0 || get(osb, &b[7], "seeds_b", 'q', 1, 0, 0, 0) < 0)
        return release(b, 8), NULL;
    const int64_t *sa = b[6].v.buf, *sb = b[7].v.buf;
    int64_t na = count(&b[6]), nb = count(&b[7]), n_all = nx * ny * nz;
    for (int64_t s = 0; s < na + nb; s++) {
        int64_t x = s < na ? sa[s] : sb[s - na];
        if (x < 0 || x >= n_all) {
            release(b, 8);
            PyErr_SetString(PyExc_ValueError, "a seed node lies outside the grid");
            return NULL;
        }
    }
    /* each node taken queues at most one node per offset; never more than the grid's nodes */
    int64_t per = G.n_off > 0 ? G.n_off : 1, lim = limit > 0 ? limit : 0;
    int64_t cap = lim > (n_all - na - nb) / per ? n_all : na + nb + per * lim + 1;
    if (cap > n_all) cap = n_all;
    if (cap < 1) cap = 1;
    int8_t *mark = calloc(n_all > 0 ? n_all : 1, 1);
    int32_t *qa = malloc(sizeof(int32_t) * cap), *qb = malloc(sizeof(int32_t) * cap);
    if (!mark || !qa || !qb) {
        free(mark), free(qa), free(qb);
        release(b, 8);
        return PyErr_NoMemory();
    }
    long result = 0;
    Py_BEGIN_ALLOW_THREADS
    int64_t ta = 0, tb = 0, ha = 0, hb = 0, taken = 0, nyz = ny * nz;
    for (int64_t s = 0; s < na; s++) {
        int64_t x = sa[s];
        if (G.code[x] != 0 && mark[x] == 0) {
            mark[x] = 1;
            qa[ta++] = (int32_t)x;
        }
    }
    for (int64_t s = 0; s < nb && result == 0; s++) {
        int64_t x = sb[s];
        if (G.code[x] == 0) continue;
        if (mark[x] == 1) result = 1;
        else if (mark[x] == 0) {
            mark[x] = 2;
            qb[tb++] = (int32_t)x;
        }
    }
    if (result == 0 && ta > 0 && tb > 0) {
        for (;;) {
            int done = 0;
            for (int side = 0; side < 2 && !done; side++) {
                int64_t n;
                int own;
                if (side == 0) {
                    if (ha >= ta) { result = 0; done = 1; break; }
                    n = qa[ha++];
                    own = 1;
                } else {
                    if (hb >= tb) { result = 0; done = 1; break; }
                    n = qb[hb++];
                    own = 2;
                }
                if (++taken > limit) { result = -1; done = 1; break; }
                int64_t i = n / nyz, j = (n / nz) % ny, k = n % nz;
                for (int64_t o = 0; o < G.n_off; o++) {
                    int64_t m = neighbour(&G, i, j, k, o);
                    if (m < 0 || G.code[m] == 0 || mark[m] == own) continue;
                    if (!edge_ok(&G, n, m, G.len[o])) continue;
                    if (mark[m] != 0) { result = 1; done = 1; break; }
                    mark[m] = (int8_t)own;
                    if (own == 1) qa[ta++] = (int32_t)m;
                    else qb[tb++] = (int32_t)m;
                }
            }
            if (done) break;
        }
    }
    Py_END_ALLOW_THREADS
    free(mark), free(qa), free(qb);
    release(b, 8);
    return PyLong_FromLong(result);
}

/* -- A* ------------------------------------------------------------------------------------- */
typedef struct {
    double *f;
    int64_t *n;
    int64_t size, cap;
} Heap;

static int heap_push(Heap *h, double f, int64_t n) {
    if (h->size == h->cap) {
        int64_t cap = 2 * h->cap;
        double *f2 = realloc(h->f, sizeof(double) * cap);
        if (!f2) return -1;
        h->f = f2;
        int64_t *n2 = realloc(h->n, sizeof(int64_t) * cap);
        if (!n2) return -1;
        h->n = n2;
        h->cap = cap;
    }
    int64_t i = h->size++;
    double *hf = h->f;
    int64_t *hn = h->n;
    hf[i] = f;
    hn[i] = n;
    while (i > 0) {
        int64_t p = (i - 1) >> 1;
        if (hf[p] < hf[i] || (hf[p] == hf[i] && hn[p] <= hn[i])) break;
        double tf = hf[p]; hf[p] = hf[i]; hf[i] = tf;
        int64_t tn = hn[p]; hn[p] = hn[i]; hn[i] = tn;
        i = p;
    }
    return 0;
}

static int64_t heap_pop(Heap *h) {
    double *hf = h->f;
    int64_t *hn = h->n;
    int64_t top = hn[0], last = h->size - 1;
    hf[0] = hf[last];
    hn[0] = hn[last];
    int64_t i = 0;
    for (;;) {
        int64_t a = 2 * i + 1;
        if (a >= last) break;
        int64_t b2 = a + 1, c = a;
        if (b2 < last && (hf[b2] < hf[a] || (hf[b2] == hf[a] && hn[b2] < hn[a]))) c = b2;
        if (hf[i] < hf[c] || (hf[i] == hf[c] && hn[i] <= hn[c])) break;
        double tf = hf[c]; hf[c] = hf[i]; hf[i] = tf;
        int64_t tn = hn[c]; hn[c] = hn[i]; hn[i] = tn;
        i = c;
    }
    h->size = last;
    return top;
}

static inline double dist3(int64_t i, int64_t j, int64_t k, double tx, double ty, double tz) {
    double a = (double)i - tx, b = (double)j - ty, c = (double)k - tz;
    return a * a + b * b + c * c;
}

/* _gridpath.astar: (end node or -1, nodes expanded, cost); parent holds the path back. */
static PyObject *astar(PyObject *self, PyObject *args) {
    PyObject *oc, *oa, *ob, *ot, *osrc, *osg, *ogoal, *ogc, *otgt, *og, *opar, *ost, *oo, *ol;
    int64_t nx, ny, nz, sid, max_expand;
    double weight, goal_reach;
    if (!PyArg_ParseTuple(args, "OOOOLLLOOOOOOOOLLOOdd", &oc, &oa, &ob, &ot, &nx, &ny, &nz, &osrc,
                          &osg, &ogoal, &ogc, &otgt, &og, &opar, &ost, &sid, &max_expand, &oo, &ol,
                          &weight, &goal_reach))
        return NULL;
    Buf b[15] = {{0}};
    Graph G;
    int64_t n_all = shape_fits(nx, ny, nz) ? nx * ny * nz : 0; /* graph_of refuses the rest */
    if (graph_of(&G, b, oc, oa, ob, ot, oo, ol, nx, ny, nz) < 0 ||
        get(osrc, &b[6], "src", 'q', 1, 0, 0, 0) < 0 || get_n(osg, &b[7], "src_g", 'd', 1, count(&b[6]), 0) < 0 ||
        get(ogoal, &b[8], "goal", 'q', 1, 0, 0, 0) < 0 ||
        get_n(ogc, &b[9], "goal_cost", 'd', 1, count(&b[8]), 0) < 0 ||
        get_n(otgt, &b[10], "target", 'd', 1, 3, 0) < 0 || get_n(og, &b[11], "g", 'f', 1, n_all, 1) < 0 ||
        get_n(opar, &b[12], "parent", 'i', 1, n_all, 1) < 0 ||
        get_n(ost, &b[13], "stamp", 'i', 1, n_all, 1) < 0)
        return release(b, 15), NULL;
    const int64_t *src = b[6].v.buf, *gnodes = b[8].v.buf;
    const double *src_g = b[7].v.buf, *gcost = b[9].v.buf, *tgt = b[10].v.buf;
    float *g = b[11].v.buf;
    int32_t *parent = b[12].v.buf, *stamp = b[13].v.buf;
    int64_t n_src = count(&b[6]), n_goal = count(&b[8]);
    for (int64_t s = 0; s < n_src; s++)
        if (src[s] < 0 || src[s] >= n_all) {
            release(b, 15);
            PyErr_SetString(PyExc_ValueError, "a source node lies outside the grid");
            return NULL;
        }
    Heap h = {malloc(sizeof(double) * 1024), malloc(sizeof(int64_t) * 1024), 0, 1024};
    if (!h.f || !h.n) {
        free(h.f), free(h.n);
        release(b, 15);
        return PyErr_NoMemory();
    }
    int32_t open_ = (int32_t)(2 * sid), closed = (int32_t)(2 * sid + 1);
    int64_t nyz = ny * nz, expanded = 0, best_end = -1;
    double best_cost = INFINITY, tx = tgt[0], ty = tgt[1], tz = tgt[2];
    int oom = 0;
    Py_BEGIN_ALLOW_THREADS
    for (int64_t s = 0; s < n_src && !oom; s++) {
        int64_t n = src[s];
        if (stamp[n] == open_ && (double)g[n] <= src_g[s]) continue;
        stamp[n] = open_;
        g[n] = (float)src_g[s];
        parent[n] = -1;
        double hh = sqrt(dist3(n / nyz, (n / nz) % ny, n % nz, tx, ty, tz));
        oom = heap_push(&h, (double)g[n] + weight * hh, n) < 0;
    }
    while (h.size > 0 && !oom) {
        if (h.f[0] >= best_cost) break;
        int64_t n = heap_pop(&h);
        if (stamp[n] == closed) continue;
        stamp[n] = closed;
        expanded += 1;
        if (expanded > max_expand) break;
        double gn = (double)g[n];
        int64_t i = n / nyz, j = (n / nz) % ny, k = n % nz;
        if (dist3(i, j, k, tx, ty, tz) <= goal_reach * goal_reach) {
            int64_t lo = 0, hi = n_goal;
            while (lo < hi) {
                int64_t mid = (lo + hi) >> 1;
                if (gnodes[mid] < n) lo = mid + 1;
                else hi = mid;
            }
            if (lo < n_goal && gnodes[lo] == n) {
                double c = gn + gcost[lo];
                if (c < best_cost) {
                    best_cost = c;
                    best_end = n;
                }
            }
        }
        for (int64_t o = 0; o < G.n_off && !oom; o++) {
            int64_t ii = i + G.off[3 * o], jj = j + G.off[3 * o + 1], kk = k + G.off[3 * o + 2];
            if (ii < 0 || jj < 0 || kk < 0 || ii >= nx || jj >= ny || kk >= nz) continue;
            int64_t m = ii * nyz + jj * nz + kk;
            if (G.code[m] == 0 || stamp[m] == closed) continue;
            double ln = G.len[o];
            if (!edge_ok(&G, n, m, ln)) continue;
            double gm = gn + ln;
            if (stamp[m] == open_ && (double)g[m] <= gm) continue;
            stamp[m] = open_;
            g[m] = (float)gm;
            parent[m] = (int32_t)n;
            double hh = sqrt(dist3(ii, jj, kk, tx, ty, tz));
            oom = heap_push(&h, gm + weight * hh, m) < 0;
        }
    }
    Py_END_ALLOW_THREADS
    free(h.f), free(h.n);
    release(b, 15);
    if (oom) return PyErr_NoMemory();
    return Py_BuildValue("LLd", (long long)best_end, (long long)expanded, best_cost);
}

static PyMethodDef methods[] = {
    {"sq_edt_inplace", sq_edt_inplace, METH_VARARGS,
     "sq_edt_inplace(out, threads=1): exact squared EDT of out (float32, 0 at sites, 1e20 else)"},
    {"mark_sites", mark_sites, METH_VARARGS, "mark_sites(obst, out): 0 at obstacle-box nodes"},
    {"node_codes", node_codes, METH_VARARGS, "node_codes(d2, thr2, sure2, out)"},
    {"label_graph", label_graph, METH_VARARGS,
     "label_graph(code, d2a, d2b, twice_req, nx, ny, nz, offsets, lengths, labels)"},
    {"flood_meet", flood_meet, METH_VARARGS,
     "flood_meet(code, d2a, d2b, twice_req, nx, ny, nz, seeds_a, seeds_b, offsets, lengths,"
     " limit) -> 1 met, 0 apart, -1 unknown"},
    {"astar", astar, METH_VARARGS,
     "astar(code, d2a, d2b, twice_req, nx, ny, nz, src, src_g, goal, goal_cost, target, g,"
     " parent, stamp, sid, max_expand, offsets, lengths, weight, goal_reach)"
     " -> (end, expanded, cost)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cmotion",
                                    "Safe-grid kernels in C (see _cmotion.c).", -1, methods};

PyMODINIT_FUNC PyInit__cmotion(void) { return PyModule_Create(&module); }
