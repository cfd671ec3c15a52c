/* Lines of sight and viewpoint search of the surface model compiled ahead of time (a C extension
 * built at install; the numba kernels in _surface_kernels.py are its twin: the reference, and
 * the fallback where no C compiler was available or GATSBI_KERNELS=numba is set).
 *
 * Each function mirrors its numba twin step for step: the same float64 operations in the same
 * order (built with -ffp-contract=off -fno-fast-math: no fused multiply-adds, no
 * reassociation), the same loops in the same order, numba's min() (the second argument when it
 * is smaller, else the first) and its float -> int conversion (x86's: INT64_MIN for NaN and
 * out-of-range values), so both give bit-identical results (tests/inspect/test_csurface.py
 * compares them):
 *
 *   segment_clear (+ first)  Amanatides-Woo through the int8 passable grid, no grazing views;
 *   visible_from             the faces a point sees (bucketed faces, see SightFaces);
 *   visibility_lists         visible_from for many points, CSR with float32 directions;
 *   find_spots               per face, the first offset voxel that sees it;
 *   free_candidates          per surface sample, free voxel centres in the band and the cone.
 *
 * smooth_normals (an eigen-decomposition per face) stays numba only.
 *
 * Coordinates are voxel units local to a dense box: voxel (i, j, k) spans [i, i+1) x [j, j+1) x
 * [k, k+1); grids are C-ordered (nx, ny, nz); outside the box nothing is passable.
 *
 * Array arguments come through the buffer protocol (no NumPy headers needed to build): element
 * types (TypeError), shapes and contiguity (ValueError / TypeError) are checked, and so are the
 * indices the arrays hold (face directions, face indices, CSR pointers, cursors: ValueError),
 * which numba trusts. Fixed-size outputs are given by the caller (_surface_c.py allocates them
 * in NumPy); variable-length ones grow in malloc'ed buffers and come back as bytearrays. The
 * GIL is released around the work. find_spots and visibility_lists share their work among
 * `threads` POSIX threads: blocks of consecutive faces / positions, taken in turn; each face's
 * or position's result is computed on its own, so the results do not depend on the thread
 * count (numba's find_spots is a prange over the faces, its visibility_lists is serial).
 */
#include "../_cbuf.h"
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* _surface_kernels.GRACE and START_EPS */
#define GRACE 2
#define START_EPS 1e-6
#define MAX_THREADS 64
#define SPOT_BLOCK 16
#define LIST_BLOCK 4

/* _surface_kernels.NORMALS (int64 there; numba converts them to float64 where they meet a
 * float, as here) */
static const int64_t NORMALS[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                      {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};



static int bad_shape(const char *what) {
    PyErr_Format(PyExc_ValueError, "%s", what);
    return -1;
}

/* -- arithmetic as numba does it ---------------------------------------------------------- */
/* int(math.floor(x)): fptosi of the floor; x86 gives INT64_MIN for NaN and out of range */
static inline int64_t ifloor(double x) {
    double f = floor(x);
    if (!(f >= -9223372036854775808.0 && f < 9223372036854775808.0)) return INT64_MIN;
    return (int64_t)f;
}

/* min(a, b) of two floats: b if b < a else a */
static inline double fmin_nb(double a, double b) { return b < a ? b : a; }

static inline int64_t imax(int64_t a, int64_t b) { return a > b ? a : b; }
static inline int64_t imin(int64_t a, int64_t b) { return a < b ? a : b; }

/* -- lines of sight ----------------------------------------------------------------------- */
typedef struct {
    const int8_t *p;
    int64_t nx, ny, nz;
} Grid;

/* _first: step, parameter of the first voxel boundary and the interval between boundaries */
static inline void first(double a, double d, int64_t *s, double *t, double *dt) {
    if (d > 0) {
        *s = 1;
        *t = ((double)ifloor(a) + 1.0 - a) / d;
        *dt = 1.0 / d;
    } else if (d < 0) {
        *s = -1;
        *t = (a - (double)ifloor(a)) / -d;
        *dt = 1.0 / -d;
    } else {
        *s = 0;
        *t = INFINITY;
        *dt = INFINITY;
    }
}

static inline int inside(const Grid *g, int64_t i, int64_t j, int64_t k) {
    return !(i < 0 || j < 0 || k < 0 || i >= g->nx || j >= g->ny || k >= g->nz);
}

static inline int8_t at(const Grid *g, int64_t i, int64_t j, int64_t k) {
    return g->p[(i * g->ny + j) * g->nz + k];
}

/* segment_clear: whether the segment a -> b crosses only passable voxels (2; 1 within GRACE
 * steps of a), the voxels touching an edge or corner it passes exactly through included.
 * (The voxel's offset in the grid is kept up to date along the way rather than recomputed.) */
static int segment_clear(const Grid *g, double a0, double a1, double a2, double b0, double b1,
                         double b2) {
    int64_t i = ifloor(a0), j = ifloor(a1), k = ifloor(a2);
    int64_t ei = ifloor(b0), ej = ifloor(b1), ek = ifloor(b2);
    int64_t sx, sy, sz;
    double tx, dx, ty, dy, tz, dz;
    first(a0, b0 - a0, &sx, &tx, &dx);
    first(a1, b1 - a1, &sy, &ty, &dy);
    first(a2, b2 - a2, &sz, &tz, &dz);
    const double eps = 1e-9;
    const uint64_t nx = (uint64_t)g->nx, ny = (uint64_t)g->ny, nz = (uint64_t)g->nz;
    const int64_t si = g->ny * g->nz, sj = g->nz;
    if (!((uint64_t)i < nx && (uint64_t)j < ny && (uint64_t)k < nz)) return 0;
    int64_t v = i * si + j * sj + k;
    const int64_t dvx = sx * si, dvy = sy * sj, dvz = sz;
    for (int64_t step = 0; step < (1 << 16); step++) {
        int need = step < GRACE ? 1 : 2;
        if (!((uint64_t)i < nx && (uint64_t)j < ny && (uint64_t)k < nz)) return 0;
        if (g->p[v] < need) return 0;
        if (i == ei && j == ej && k == ek) return 1;
        double t = fmin_nb(tx, fmin_nb(ty, tz));
        if (t > 1.0) return 1;
        int bx = tx <= t + eps;
        int by = ty <= t + eps;
        int bz = tz <= t + eps;
        if (bx + by + bz > 1) {
            for (int64_t ci = 0; ci < 2; ci++) {
                if (ci == 1 && !bx) continue;
                for (int64_t cj = 0; cj < 2; cj++) {
                    if (cj == 1 && !by) continue;
                    for (int64_t ck = 0; ck < 2; ck++) {
                        if (ck == 1 && !bz) continue;
                        int64_t a = i + ci * sx, b = j + cj * sy, c = k + ck * sz;
                        if (!inside(g, a, b, c)) return 0;
                        if (at(g, a, b, c) < need) return 0;
                    }
                }
            }
        }
        if (bx) {
            i += sx;
            tx += dx;
            v += dvx;
        }
        if (by) {
            j += sy;
            ty += dy;
            v += dvy;
        }
        if (bz) {
            k += sz;
            tz += dz;
            v += dvz;
        }
    }
    return 0;
}

/* -- threads ------------------------------------------------------------------------------ */
typedef struct Job Job;
struct Job {
    void (*fn)(Job *job, int64_t blk, int64_t lo, int64_t hi);
    void *ctx;
    int64_t n, block, next;
    int oom;
};

static void *work(void *arg) {
    Job *job = (Job *)arg;
    for (;;) {
        if (__atomic_load_n(&job->oom, __ATOMIC_RELAXED)) break;
        int64_t blk = __atomic_fetch_add(&job->next, 1, __ATOMIC_RELAXED);
        int64_t lo = blk * job->block;
        if (lo >= job->n) break;
        job->fn(job, blk, lo, imin(lo + job->block, job->n));
    }
    return NULL;
}

/* Run job on up to `threads` threads (this one included); fewer when there are fewer blocks or
 * a thread cannot be started (the others then take its blocks). */
static void run(Job *job, int64_t threads) {
    int64_t nblk = (job->n + job->block - 1) / job->block;
    if (threads > nblk) threads = nblk;
    pthread_t tid[MAX_THREADS];
    int64_t started = 0;
    for (int64_t k = 1; k < threads; k++)
        if (pthread_create(&tid[started], NULL, work, job) == 0) started++;
    work(job);
    for (int64_t k = 0; k < started; k++) pthread_join(tid[k], NULL);
}

static int threads_arg(long long threads) {
    if (threads < 1) {
        PyErr_SetString(PyExc_ValueError, "threads must be at least 1");
        return -1;
    }
    return 0;
}

static int64_t clamp_threads(long long threads) {
    return threads > MAX_THREADS ? MAX_THREADS : (int64_t)threads;
}

/* -- the faces (SightFaces) --------------------------------------------------------------- */
typedef struct {
    Grid g;
    const double *fc, *nrm;
    const int64_t *fdir, *cptr, *cfaces;
    int64_t nf, cs0, cs1, cs2;
    double csize;
} Sight;

#define SIGHT_BUFS 7

/* o: passable, fc, fdir, nrm, cell_ptr, cell_faces, cell_shape */
static int get_sight(PyObject **o, double csize, Buf *b, Sight *s) {
    if (get(o[0], &b[0], "passable", 'b', 3, 0, 0, 0) || get(o[1], &b[1], "fc", 'd', 2, 3, 0, 0) ||
        get(o[2], &b[2], "fdir", 'q', 1, 0, 0, 0) || get(o[3], &b[3], "nrm", 'd', 2, 3, 0, 0) ||
        get(o[4], &b[4], "cell_ptr", 'q', 1, 0, 0, 0) ||
        get(o[5], &b[5], "cell_faces", 'q', 1, 0, 0, 0) ||
        get(o[6], &b[6], "cell_shape", 'q', 1, 0, 0, 0))
        return -1;
    s->g.p = (const int8_t *)b[0].v.buf;
    s->g.nx = b[0].v.shape[0];
    s->g.ny = b[0].v.shape[1];
    s->g.nz = b[0].v.shape[2];
    s->fc = (const double *)b[1].v.buf;
    s->fdir = (const int64_t *)b[2].v.buf;
    s->nrm = (const double *)b[3].v.buf;
    s->cptr = (const int64_t *)b[4].v.buf;
    s->cfaces = (const int64_t *)b[5].v.buf;
    s->nf = rows(&b[1]);
    s->csize = csize;
    if (rows(&b[2]) != s->nf || rows(&b[3]) != s->nf)
        return bad_shape("fc, fdir and nrm must have one row per face");
    if (rows(&b[6]) != 3) return bad_shape("cell_shape must have 3 entries");
    const int64_t *cs = (const int64_t *)b[6].v.buf;
    s->cs0 = cs[0];
    s->cs1 = cs[1];
    s->cs2 = cs[2];
    if (s->cs0 < 0 || s->cs1 < 0 || s->cs2 < 0 || s->cs0 > (1 << 20) || s->cs1 > (1 << 20) ||
        s->cs2 > (1 << 20) || (double)s->cs0 * (double)s->cs1 * (double)s->cs2 > 4e18 ||
        rows(&b[4]) != s->cs0 * s->cs1 * s->cs2 + 1)
        return bad_shape("cell_ptr must have prod(cell_shape) + 1 entries");
    for (int64_t f = 0; f < s->nf; f++)
        if (s->fdir[f] < 0 || s->fdir[f] > 5) return bad_shape("fdir must be in 0..5");
    int64_t nq = rows(&b[5]), ncell = rows(&b[4]) - 1;
    if (s->cptr[0] < 0 || s->cptr[ncell] > nq) return bad_shape("cell_ptr out of range");
    for (int64_t c = 0; c < ncell; c++)
        if (s->cptr[c + 1] < s->cptr[c]) return bad_shape("cell_ptr must not decrease");
    for (int64_t q = 0; q < nq; q++)
        if (s->cfaces[q] < 0 || s->cfaces[q] >= s->nf) return bad_shape("cell_faces out of range");
    return 0;
}

/* Faces seen: appended indices and unit directions camera -> face (float64 or float32) */
typedef struct {
    int64_t *idx;
    void *dirs;
    int64_t n, cap;
    int f32;
} Seen;

static int grow(Seen *o) {
    int64_t cap = o->cap ? 2 * o->cap : 256;
    size_t dsz = o->f32 ? sizeof(float) : sizeof(double);
    int64_t *i2 = (int64_t *)realloc(o->idx, (size_t)cap * sizeof(int64_t));
    if (!i2) return -1;
    o->idx = i2;
    void *d2 = realloc(o->dirs, (size_t)cap * 3 * dsz);
    if (!d2) return -1;
    o->dirs = d2;
    o->cap = cap;
    return 0;
}

static void seen_free(Seen *o) {
    free(o->idx);
    free(o->dirs);
    o->idx = NULL;
    o->dirs = NULL;
    o->n = o->cap = 0;
}

/* visible_from: appends to o the faces seen from p; -1 when out of memory */
static int visible(const Sight *s, const double *p, double near, double far, double cos_max,
                   Seen *o) {
    int64_t cx0 = ifloor((p[0] - far) / s->csize), cx1 = ifloor((p[0] + far) / s->csize);
    int64_t cy0 = ifloor((p[1] - far) / s->csize), cy1 = ifloor((p[1] + far) / s->csize);
    int64_t cz0 = ifloor((p[2] - far) / s->csize), cz1 = ifloor((p[2] + far) / s->csize);
    int64_t a1 = imin(cx1, s->cs0 - 1) + 1, b1 = imin(cy1, s->cs1 - 1) + 1;
    int64_t c1 = imin(cz1, s->cs2 - 1) + 1;
    /* numba's tests (pure, all required) in another order: in front before the square root;
     * and before both, a test on the squared distance that rejects only what the band would
     * (the margin 1e-9 is far above the rounding of far * far and of the root) */
    double far2 = far * far * (1.0 + 1e-9), near2 = near > 0 ? near * near * (1.0 - 1e-9) : -1.0;
    for (int64_t a = imax(cx0, 0); a < a1; a++)
        for (int64_t b = imax(cy0, 0); b < b1; b++)
            for (int64_t c = imax(cz0, 0); c < c1; c++) {
                int64_t cell = (a * s->cs1 + b) * s->cs2 + c;
                for (int64_t q = s->cptr[cell]; q < s->cptr[cell + 1]; q++) {
                    int64_t f = s->cfaces[q];
                    const double *fc = s->fc + 3 * f, *nr = s->nrm + 3 * f;
                    double vx = p[0] - fc[0];
                    double vy = p[1] - fc[1];
                    double vz = p[2] - fc[2];
                    double ss = vx * vx + vy * vy + vz * vz;
                    if (ss > far2 || ss < near2) continue; /* surely out of the band */
                    const int64_t *e = NORMALS[s->fdir[f]];
                    if (vx * (double)e[0] + vy * (double)e[1] + vz * (double)e[2] <= 0) continue;
                    double d = sqrt(ss);
                    if (d < near || d > far || d <= 0) continue;
                    if ((vx * nr[0] + vy * nr[1] + vz * nr[2]) < cos_max * d) continue;
                    double s0 = fc[0] + START_EPS * (double)e[0];
                    double s1 = fc[1] + START_EPS * (double)e[1];
                    double s2 = fc[2] + START_EPS * (double)e[2];
                    if (!segment_clear(&s->g, s0, s1, s2, p[0], p[1], p[2])) continue;
                    if (o->n >= o->cap && grow(o)) return -1;
                    o->idx[o->n] = f;
                    double x = -vx / d, y = -vy / d, z = -vz / d;
                    if (o->f32) {
                        float *dd = (float *)o->dirs + 3 * o->n;
                        dd[0] = (float)x;
                        dd[1] = (float)y;
                        dd[2] = (float)z;
                    } else {
                        double *dd = (double *)o->dirs + 3 * o->n;
                        dd[0] = x;
                        dd[1] = y;
                        dd[2] = z;
                    }
                    o->n++;
                }
            }
    return 0;
}

static PyObject *bytes_of(const void *src, int64_t nbytes) {
    PyObject *ba = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)nbytes);
    if (ba && nbytes) memcpy(PyByteArray_AS_STRING(ba), src, (size_t)nbytes);
    return ba;
}

/* -- the functions ------------------------------------------------------------------------ */
static PyObject *py_segment_clear(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *po;
    double a0, a1, a2, b0, b1, b2;
    if (!PyArg_ParseTuple(args, "Odddddd", &po, &a0, &a1, &a2, &b0, &b1, &b2)) return NULL;
    Buf b[1];
    memset(b, 0, sizeof(b));
    if (get(po, &b[0], "passable", 'b', 3, 0, 0, 0)) {
        release(b, 1);
        return NULL;
    }
    Grid g = {(const int8_t *)b[0].v.buf, b[0].v.shape[0], b[0].v.shape[1], b[0].v.shape[2]};
    int r = segment_clear(&g, a0, a1, a2, b0, b1, b2);
    release(b, 1);
    return PyBool_FromLong(r);
}

static PyObject *py_visible_from(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[8];
    double csize, near, far, cos_max;
    if (!PyArg_ParseTuple(args, "OOOOOOOdOddd", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &csize, &o[7], &near, &far, &cos_max))
        return NULL;
    Buf b[SIGHT_BUFS + 1];
    memset(b, 0, sizeof(b));
    Sight s;
    if (get_sight(o, csize, b, &s) || get(o[7], &b[7], "p", 'd', 1, 0, 0, 0) ||
        (rows(&b[7]) != 3 && bad_shape("p must have 3 entries"))) {
        release(b, SIGHT_BUFS + 1);
        return NULL;
    }
    const double *p = (const double *)b[7].v.buf;
    Seen out = {NULL, NULL, 0, 0, 0};
    int err;
    Py_BEGIN_ALLOW_THREADS;
    err = visible(&s, p, near, far, cos_max, &out);
    Py_END_ALLOW_THREADS;
    release(b, SIGHT_BUFS + 1);
    if (err) {
        seen_free(&out);
        return PyErr_NoMemory();
    }
    PyObject *bi = bytes_of(out.idx, out.n * (int64_t)sizeof(int64_t));
    PyObject *bd = bi ? bytes_of(out.dirs, out.n * 3 * (int64_t)sizeof(double)) : NULL;
    seen_free(&out);
    if (!bd) {
        Py_XDECREF(bi);
        return NULL;
    }
    return Py_BuildValue("(NN)", bi, bd);
}

typedef struct {
    const Sight *s;
    const double *pos;
    int64_t *ptr;
    Seen *blk;
    double near, far, cos_max;
} ListCtx;

static void list_block(Job *job, int64_t blk, int64_t lo, int64_t hi) {
    ListCtx *x = (ListCtx *)job->ctx;
    Seen *o = &x->blk[blk];
    o->f32 = 1;
    for (int64_t i = lo; i < hi; i++) {
        int64_t n0 = o->n;
        if (visible(x->s, x->pos + 3 * i, x->near, x->far, x->cos_max, o)) {
            __atomic_store_n(&job->oom, 1, __ATOMIC_RELAXED);
            return;
        }
        x->ptr[i + 1] = o->n - n0;
    }
}

static PyObject *py_visibility_lists(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[9];
    double csize, near, far, cos_max;
    long long threads;
    if (!PyArg_ParseTuple(args, "OOOOOOOdOdddOL", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &csize, &o[7], &near, &far, &cos_max, &o[8], &threads))
        return NULL;
    if (threads_arg(threads)) return NULL;
    Buf b[SIGHT_BUFS + 2];
    memset(b, 0, sizeof(b));
    Sight s;
    if (get_sight(o, csize, b, &s) || get(o[7], &b[7], "pos", 'd', 2, 3, 0, 0) ||
        get(o[8], &b[8], "ptr", 'q', 1, 0, 0, 1) ||
        (rows(&b[8]) != rows(&b[7]) + 1 && bad_shape("ptr must have len(pos) + 1 entries"))) {
        release(b, SIGHT_BUFS + 2);
        return NULL;
    }
    int64_t np_ = rows(&b[7]);
    int64_t nblk = (np_ + LIST_BLOCK - 1) / LIST_BLOCK;
    Seen *blks = (Seen *)calloc((size_t)(nblk ? nblk : 1), sizeof(Seen));
    if (!blks) {
        release(b, SIGHT_BUFS + 2);
        return PyErr_NoMemory();
    }
    ListCtx x = {&s, (const double *)b[7].v.buf, (int64_t *)b[8].v.buf, blks, near, far, cos_max};
    Job job = {list_block, &x, np_, LIST_BLOCK, 0, 0};
    Py_BEGIN_ALLOW_THREADS;
    x.ptr[0] = 0;
    run(&job, clamp_threads(threads));
    if (!job.oom)
        for (int64_t i = 0; i < np_; i++) x.ptr[i + 1] += x.ptr[i];
    Py_END_ALLOW_THREADS;
    PyObject *bf = NULL, *bd = NULL;
    if (!job.oom) {
        int64_t k = x.ptr[np_];
        bf = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)(k * (int64_t)sizeof(int64_t)));
        bd = bf ? PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)(k * 3 * (int64_t)sizeof(float)))
                : NULL;
        if (bd) {
            int64_t *fo = (int64_t *)PyByteArray_AS_STRING(bf);
            float *dout = (float *)PyByteArray_AS_STRING(bd);
            int64_t at_ = 0;
            for (int64_t q = 0; q < nblk; q++) {
                if (!blks[q].n) continue;
                memcpy(fo + at_, blks[q].idx, (size_t)blks[q].n * sizeof(int64_t));
                memcpy(dout + 3 * at_, blks[q].dirs, (size_t)blks[q].n * 3 * sizeof(float));
                at_ += blks[q].n;
            }
        }
    } else {
        PyErr_NoMemory();
    }
    for (int64_t q = 0; q < nblk; q++) seen_free(&blks[q]);
    free(blks);
    release(b, SIGHT_BUFS + 2);
    if (!bd) {
        Py_XDECREF(bf);
        return NULL;
    }
    return Py_BuildValue("(NN)", bf, bd);
}

/* find_spots' tests of an offset that depend on the face only through (vx, vy, vz) (in
 * front, band, elevation), done once per table: where the face centre's coordinates are
 * multiples of 0.5 (as the exposed faces' are), vx = (a + 0.5) - fc is exact and equals
 * offset + delta, delta = (g + 0.5) - fc in {-0.5, 0, 0.5, 1} per axis (g the exposed
 * neighbour), so the faces of one direction and delta share the same vx, vy, vz, d and the same
 * outcomes, bit for bit. A table holds, in numba's order, the offsets that pass those tests,
 * with vx, vy, vz and cos_max * d; the per-face loop is left with the grid and the incidence on
 * the face's own normal. Other faces (and offsets beyond 1e12) take numba's loop as it is. */
typedef struct {
    int64_t ox, oy, oz;
    double vx, vy, vz, cd;
} Sp;

typedef struct {
    Sp *e;
    int64_t n;
    int need;
} Tab;

#define KEYS (6 * 64)
#define EXACT_LIMIT 1e12

typedef struct {
    Grid g;
    const uint8_t *ok;
    const double *fc, *nrm;
    const int64_t *fdir, *todo, *offs;
    int64_t m;
    double near, far, cos_max, sin_lo, sin_hi;
    int64_t max_sight;
    uint8_t *found;
    int64_t *spot;
    Tab *tabs; /* KEYS tables, or NULL: every face takes numba's loop */
} SpotCtx;

/* The exposed neighbour g of a face (numba: floor(fc + 0.5 * normal)) */
static inline void neighbour(const double *fc, const int64_t *e, int64_t *g) {
    for (int c = 0; c < 3; c++) g[c] = ifloor(fc[c] + 0.5 * (double)e[c]);
}

/* The table key of a face, its delta per axis; -1 when vx, vy, vz may not be exact */
static int spot_key(const double *fc, int64_t dir, const int64_t *g, double *delta) {
    int key = (int)dir;
    for (int c = 0; c < 3; c++) {
        double h = 2.0 * fc[c];
        if (!(fabs(fc[c]) < EXACT_LIMIT) || h != floor(h)) return -1;
        double dl = (double)g[c] + 0.5 - fc[c];
        double k = 2.0 * dl + 1.0;
        if (!(k >= 0.0 && k <= 3.0)) return -1;
        delta[c] = dl;
        key = key * 4 + (int)k;
    }
    return key;
}

static int build_tab(const SpotCtx *x, Tab *tab, int64_t dir, const double *dl) {
    tab->e = (Sp *)malloc((size_t)(x->m ? x->m : 1) * sizeof(Sp));
    if (!tab->e) return -1;
    const int64_t *e = NORMALS[dir];
    int64_t n = 0;
    for (int64_t m = 0; m < x->m; m++) {
        const int64_t *of = x->offs + 3 * m;
        double vx = (double)of[0] + dl[0];
        double vy = (double)of[1] + dl[1];
        double vz = (double)of[2] + dl[2];
        if (vx * (double)e[0] + vy * (double)e[1] + vz * (double)e[2] <= 0) continue;
        double d = sqrt(vx * vx + vy * vy + vz * vz);
        if (d < x->near || d > x->far) continue;
        double sn = -vz / d;
        if (sn < x->sin_lo || sn > x->sin_hi) continue;
        Sp *p = &tab->e[n++];
        p->ox = of[0];
        p->oy = of[1];
        p->oz = of[2];
        p->vx = vx;
        p->vy = vy;
        p->vz = vz;
        p->cd = x->cos_max * d;
    }
    tab->n = n;
    return 0;
}

/* The spot is (a, b, c) when the segment from the face is clear */
static inline int spot_seen(const SpotCtx *x, int64_t t, const double *fc, const int64_t *e,
                            int64_t a, int64_t b, int64_t c) {
    if (!segment_clear(&x->g, fc[0] + START_EPS * (double)e[0], fc[1] + START_EPS * (double)e[1],
                       fc[2] + START_EPS * (double)e[2], (double)a + 0.5, (double)b + 0.5,
                       (double)c + 0.5))
        return 0;
    x->found[t] = 1;
    x->spot[3 * t] = a;
    x->spot[3 * t + 1] = b;
    x->spot[3 * t + 2] = c;
    return 1;
}

/* numba's loop over the offsets for face t, in its order; its first two tests (inside the grid,
 * spot_ok) taken for 64 offsets at a time without branches (the offsets are in random order:
 * independent loads overlap their cache misses) */
static void spot_numba(const SpotCtx *x, int64_t t, const double *fc, const double *nr,
                       const int64_t *e, const int64_t *g) {
    const Grid *gr = &x->g;
    int64_t traced = 0;
    for (int64_t m0 = 0; m0 < x->m; m0 += 64) {
        int64_t nq = imin(64, x->m - m0);
        const int64_t *of = x->offs + 3 * m0;
        uint64_t mask = 0;
        for (int64_t q = 0; q < nq; q++) {
            int64_t a = g[0] + of[3 * q], b = g[1] + of[3 * q + 1], c = g[2] + of[3 * q + 2];
            int in = ((uint64_t)a < (uint64_t)gr->nx) & ((uint64_t)b < (uint64_t)gr->ny) &
                     ((uint64_t)c < (uint64_t)gr->nz);
            int64_t v = in ? (a * gr->ny + b) * gr->nz + c : 0;
            mask |= (uint64_t)(in & (x->ok[v] != 0)) << q;
        }
        while (mask) {
            int q = __builtin_ctzll(mask);
            mask &= mask - 1;
            int64_t a = g[0] + of[3 * q], b = g[1] + of[3 * q + 1], c = g[2] + of[3 * q + 2];
            double vx = (double)a + 0.5 - fc[0];
            double vy = (double)b + 0.5 - fc[1];
            double vz = (double)c + 0.5 - fc[2];
            double d = sqrt(vx * vx + vy * vy + vz * vz);
            if (d < x->near || d > x->far) continue;
            if (vx * (double)e[0] + vy * (double)e[1] + vz * (double)e[2] <= 0) continue;
            if (vx * nr[0] + vy * nr[1] + vz * nr[2] < x->cos_max * d) continue;
            double sn = -vz / d;
            if (sn < x->sin_lo || sn > x->sin_hi) continue;
            traced += 1;
            if (spot_seen(x, t, fc, e, a, b, c)) return;
            if (traced >= x->max_sight) return;
        }
    }
}

/* The same through the face's table: the grid and the incidence left, 64 entries at a time */
static void spot_table(const SpotCtx *x, int64_t t, const double *fc, const double *nr,
                       const int64_t *e, const int64_t *g, const Tab *tab) {
    const Grid *gr = &x->g;
    int64_t traced = 0;
    double n0 = nr[0], n1 = nr[1], n2 = nr[2];
    for (int64_t q0 = 0; q0 < tab->n; q0 += 64) {
        int64_t nq = imin(64, tab->n - q0);
        const Sp *sp = tab->e + q0;
        uint64_t mask = 0;
        for (int64_t q = 0; q < nq; q++) {
            int64_t a = g[0] + sp[q].ox, b = g[1] + sp[q].oy, c = g[2] + sp[q].oz;
            int in = ((uint64_t)a < (uint64_t)gr->nx) & ((uint64_t)b < (uint64_t)gr->ny) &
                     ((uint64_t)c < (uint64_t)gr->nz);
            int64_t v = in ? (a * gr->ny + b) * gr->nz + c : 0;
            int inc = !(sp[q].vx * n0 + sp[q].vy * n1 + sp[q].vz * n2 < sp[q].cd);
            mask |= (uint64_t)(in & (x->ok[v] != 0) & inc) << q;
        }
        while (mask) {
            int q = __builtin_ctzll(mask);
            mask &= mask - 1;
            traced += 1;
            if (spot_seen(x, t, fc, e, g[0] + sp[q].ox, g[1] + sp[q].oy, g[2] + sp[q].oz))
                return;
            if (traced >= x->max_sight) return;
        }
    }
}

static void spot_block(Job *job, int64_t blk, int64_t lo, int64_t hi) {
    const SpotCtx *x = (const SpotCtx *)job->ctx;
    (void)blk;
    for (int64_t t = lo; t < hi; t++) {
        x->found[t] = 0;
        x->spot[3 * t] = x->spot[3 * t + 1] = x->spot[3 * t + 2] = -1;
        int64_t f = x->todo[t];
        const int64_t *e = NORMALS[x->fdir[f]];
        const double *fc = x->fc + 3 * f, *nr = x->nrm + 3 * f;
        int64_t g[3];
        double dl[3];
        neighbour(fc, e, g);
        if (!inside(&x->g, g[0], g[1], g[2])) continue;
        if (at(&x->g, g[0], g[1], g[2]) < 1) continue;
        int key = x->tabs ? spot_key(fc, x->fdir[f], g, dl) : -1;
        if (key >= 0)
            spot_table(x, t, fc, nr, e, g, &x->tabs[key]);
        else
            spot_numba(x, t, fc, nr, e, g);
    }
}

/* The tables the faces of todo use (NULL when no table is exact); sets *oom on failure */
static Tab *spot_tables(SpotCtx *x, int64_t tn, int *oom) {
    for (int64_t q = 0; q < 3 * x->m; q++)
        if (!(fabs((double)x->offs[q]) < EXACT_LIMIT)) return NULL;
    Tab *tabs = (Tab *)calloc(KEYS, sizeof(Tab));
    double dls[KEYS][3];
    if (!tabs) {
        *oom = 1;
        return NULL;
    }
    for (int64_t t = 0; t < tn; t++) {
        int64_t f = x->todo[t];
        const double *fc = x->fc + 3 * f;
        int64_t g[3];
        double dl[3];
        neighbour(fc, NORMALS[x->fdir[f]], g);
        int key = spot_key(fc, x->fdir[f], g, dl);
        if (key < 0 || tabs[key].need) continue;
        tabs[key].need = 1;
        memcpy(dls[key], dl, sizeof(dl));
    }
    for (int k = 0; k < KEYS; k++)
        if (tabs[k].need && build_tab(x, &tabs[k], k / 64, dls[k])) {
            *oom = 1;
            break;
        }
    return tabs;
}

static void free_tables(Tab *tabs) {
    if (!tabs) return;
    for (int k = 0; k < KEYS; k++) free(tabs[k].e);
    free(tabs);
}

static PyObject *py_find_spots(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[9];
    double near, far, cos_max, sin_lo, sin_hi;
    long long max_sight, threads;
    if (!PyArg_ParseTuple(args, "OOOOOOOdddddLOOL", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &near, &far, &cos_max, &sin_lo, &sin_hi, &max_sight, &o[7],
                          &o[8], &threads))
        return NULL;
    if (threads_arg(threads)) return NULL;
    Buf b[9];
    memset(b, 0, sizeof(b));
    if (get(o[0], &b[0], "passable", 'b', 3, 0, 0, 0) || get(o[1], &b[1], "spot_ok", '?', 3, 0, 0, 0) ||
        get(o[2], &b[2], "fc", 'd', 2, 3, 0, 0) || get(o[3], &b[3], "fdir", 'q', 1, 0, 0, 0) ||
        get(o[4], &b[4], "nrm", 'd', 2, 3, 0, 0) || get(o[5], &b[5], "todo", 'q', 1, 0, 0, 0) ||
        get(o[6], &b[6], "offs", 'q', 2, 3, 0, 0) || get(o[7], &b[7], "found", '?', 1, 0, 0, 1) ||
        get(o[8], &b[8], "spot", 'q', 2, 3, 0, 1)) {
        release(b, 9);
        return NULL;
    }
    int64_t nf = rows(&b[2]), tn = rows(&b[5]);
    int err = 0;
    for (int a = 0; a < 3 && !err; a++)
        if (b[1].v.shape[a] != b[0].v.shape[a])
            err = bad_shape("spot_ok must have the shape of passable");
    if (!err && (rows(&b[3]) != nf || rows(&b[4]) != nf))
        err = bad_shape("fc, fdir and nrm must have one row per face");
    if (!err && (rows(&b[7]) != tn || rows(&b[8]) != tn))
        err = bad_shape("found and spot must have one row per todo entry");
    const int64_t *fdir = (const int64_t *)b[3].v.buf, *todo = (const int64_t *)b[5].v.buf;
    for (int64_t t = 0; t < tn && !err; t++)
        if (todo[t] < 0 || todo[t] >= nf) err = bad_shape("todo holds a face index out of range");
        else if (fdir[todo[t]] < 0 || fdir[todo[t]] > 5) err = bad_shape("fdir must be in 0..5");
    if (err) {
        release(b, 9);
        return NULL;
    }
    SpotCtx x = {{(const int8_t *)b[0].v.buf, b[0].v.shape[0], b[0].v.shape[1], b[0].v.shape[2]},
                 (const uint8_t *)b[1].v.buf,
                 (const double *)b[2].v.buf,
                 (const double *)b[4].v.buf,
                 fdir,
                 todo,
                 (const int64_t *)b[6].v.buf,
                 rows(&b[6]),
                 near,
                 far,
                 cos_max,
                 sin_lo,
                 sin_hi,
                 (int64_t)max_sight,
                 (uint8_t *)b[7].v.buf,
                 (int64_t *)b[8].v.buf,
                 NULL};
    Job job = {spot_block, &x, tn, SPOT_BLOCK, 0, 0};
    int oom = 0;
    Py_BEGIN_ALLOW_THREADS;
    x.tabs = spot_tables(&x, tn, &oom);
    if (!oom) run(&job, clamp_threads(threads));
    free_tables(x.tabs);
    Py_END_ALLOW_THREADS;
    release(b, 9);
    if (oom) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyObject *py_free_candidates(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[8];
    double res, near, far, cos_max;
    long long kmax;
    if (!PyArg_ParseTuple(args, "OOdOOOOdddLOO", &o[0], &o[1], &res, &o[2], &o[3], &o[4], &o[5],
                          &near, &far, &cos_max, &kmax, &o[6], &o[7]))
        return NULL;
    Buf b[8];
    memset(b, 0, sizeof(b));
    if (get(o[0], &b[0], "free", '?', 3, 0, 0, 0) || get(o[1], &b[1], "origin_key", 'd', 1, 0, 0, 0) ||
        get(o[2], &b[2], "pts", 'd', 2, 3, 0, 0) || get(o[3], &b[3], "nrm", 'd', 2, 3, 0, 0) ||
        get(o[4], &b[4], "offs", 'q', 2, 3, 0, 0) || get(o[5], &b[5], "cursor", 'q', 1, 0, 0, 0) ||
        get(o[6], &b[6], "cnt", 'q', 1, 0, 0, 1) || get(o[7], &b[7], "cur", 'q', 1, 0, 0, 1)) {
        release(b, 8);
        return NULL;
    }
    int64_t sn = rows(&b[2]), mn = rows(&b[4]);
    const int64_t *cursor = (const int64_t *)b[5].v.buf;
    int err = 0;
    if (rows(&b[1]) != 3) err = bad_shape("origin_key must have 3 entries");
    else if (rows(&b[3]) != sn || rows(&b[5]) != sn || rows(&b[6]) != sn || rows(&b[7]) != sn)
        err = bad_shape("nrm, cursor, cnt and cur must have one row per point");
    for (int64_t s = 0; s < sn && !err; s++)
        if (cursor[s] < 0) err = bad_shape("cursor must not be negative");
    if (err) {
        release(b, 8);
        return NULL;
    }
    const uint8_t *fr = (const uint8_t *)b[0].v.buf;
    int64_t nx = b[0].v.shape[0], ny = b[0].v.shape[1], nz = b[0].v.shape[2];
    const double *ok = (const double *)b[1].v.buf, *pts = (const double *)b[2].v.buf;
    const double *nrm = (const double *)b[3].v.buf;
    const int64_t *offs = (const int64_t *)b[4].v.buf;
    int64_t *cnt = (int64_t *)b[6].v.buf, *cur = (int64_t *)b[7].v.buf;
    int64_t cap = 1024, n = 0;
    double *out = (double *)malloc((size_t)cap * 3 * sizeof(double));
    int oom = out == NULL;
    Py_BEGIN_ALLOW_THREADS;
    for (int64_t s = 0; s < sn && !oom; s++) {
        cnt[s] = 0;
        int64_t g0 = ifloor(pts[3 * s] / res - ok[0]);
        int64_t g1 = ifloor(pts[3 * s + 1] / res - ok[1]);
        int64_t g2 = ifloor(pts[3 * s + 2] / res - ok[2]);
        int64_t m = cursor[s];
        while (m < mn && cnt[s] < kmax) {
            int64_t a = g0 + offs[3 * m], bb = g1 + offs[3 * m + 1], c = g2 + offs[3 * m + 2];
            m += 1;
            if (a < 0 || bb < 0 || c < 0 || a >= nx || bb >= ny || c >= nz) continue;
            if (!fr[(a * ny + bb) * nz + c]) continue;
            double x = ((double)a + ok[0] + 0.5) * res;
            double y = ((double)bb + ok[1] + 0.5) * res;
            double z = ((double)c + ok[2] + 0.5) * res;
            double vx = x - pts[3 * s], vy = y - pts[3 * s + 1], vz = z - pts[3 * s + 2];
            double d = sqrt(vx * vx + vy * vy + vz * vz);
            if (d < near || d > far) continue;
            if (vx * nrm[3 * s] + vy * nrm[3 * s + 1] + vz * nrm[3 * s + 2] < cos_max * d)
                continue;
            if (n >= cap) {
                double *o2 = (double *)realloc(out, (size_t)cap * 2 * 3 * sizeof(double));
                if (!o2) {
                    oom = 1;
                    break;
                }
                out = o2;
                cap *= 2;
            }
            out[3 * n] = x;
            out[3 * n + 1] = y;
            out[3 * n + 2] = z;
            n++;
            cnt[s] += 1;
        }
        cur[s] = m;
    }
    Py_END_ALLOW_THREADS;
    release(b, 8);
    PyObject *r = oom ? PyErr_NoMemory() : bytes_of(out, n * 3 * (int64_t)sizeof(double));
    free(out);
    return r;
}

static PyMethodDef methods[] = {
    {"segment_clear", py_segment_clear, METH_VARARGS,
     "segment_clear(passable, a0, a1, a2, b0, b1, b2) -> bool"},
    {"visible_from", py_visible_from, METH_VARARGS,
     "visible_from(passable, fc, fdir, nrm, cell_ptr, cell_faces, cell_shape, cell_size, p,"
     " near, far, cos_max) -> (face bytes int64 (K,), dirs bytes float64 (K, 3))"},
    {"visibility_lists", py_visibility_lists, METH_VARARGS,
     "visibility_lists(passable, fc, fdir, nrm, cell_ptr, cell_faces, cell_shape, cell_size,"
     " pos, near, far, cos_max, ptr, threads) -> (face bytes int64 (K,), dirs bytes float32"
     " (K, 3)); fills ptr (P+1,)"},
    {"find_spots", py_find_spots, METH_VARARGS,
     "find_spots(passable, spot_ok, fc, fdir, nrm, todo, offs, near, far, cos_max, sin_lo,"
     " sin_hi, max_sight, found, spot, threads); fills found (T,) and spot (T, 3)"},
    {"free_candidates", py_free_candidates, METH_VARARGS,
     "free_candidates(free, origin_key, res, pts, nrm, offs, cursor, near, far, cos_max, kmax,"
     " cnt, cur) -> centres bytes float64 (K, 3); fills cnt (S,) and cur (S,)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_csurface",
    "Lines of sight and viewpoint search of the surface model in C (see _csurface.c).", -1,
    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__csurface(void) {
    PyObject *mod = PyModule_Create(&module);
    if (!mod) return NULL;
    if (PyModule_AddIntConstant(mod, "GRACE", GRACE) < 0 ||
        PyModule_AddIntConstant(mod, "MAX_THREADS", MAX_THREADS) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
