/* Log-reading kernels compiled ahead of time (a C extension built at install; where it was not
 * built, the NumPy code in placement.py and pointcloud.py runs instead and is the reference:
 * tests/logs/test_clogs.py compares the two bit for bit).
 *
 * - time_bins: per-point deskew times on the 1 ms grid, as np.round((t - tmin) / step) and
 *   np.unique(..., return_inverse=True) give them (the bins in order, each point's bin).
 * - place_points: each point rotated and moved by the pose of its bin, with the arithmetic
 *   np.einsum('nij,nj->ni', R, p) + t has on x86-64 (its sum of three products: the first and
 *   the third products, then the second, each product added to a zero accumulator first).
 * - valid_xyz: the valid returns of a cloud (finite, not exactly the origin), compacted;
 *   cloud_points / cloud_field: the same straight from the payload (float coordinates), and
 *   each other field of the valid points.
 * - rotations: quaternion products to rotation matrices, the arithmetic of poses.py's
 *   quat_multiply and quats_to_matrices (the slerp of a pose track between its samples).
 * - float_times: per-point times of a float time field (pointcloud.point_times).
 * - mcap_records: the message records of a decompressed MCAP chunk.
 * - track_prep / track_finish: Track.at_many around NumPy's sines, cosines and powers (those
 *   stay NumPy's own): the same clipping, search, interpolation and the norm's sum order.
 *
 * Arrays come in through the buffer protocol (no NumPy headers needed to build); their element
 * types, sizes and contiguity are checked. The kernels release the GIL.
 */
#include "../_cbuf.h"
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* bins beyond this are left to NumPy (per-point times span at most 2 s: 2,001 bins) */
#define MAX_BINS (1 << 22)

/* -- time bins ---------------------------------------------------------------------------- */

/* time_bins(times (N,) f8, tmin, step, inv (N,) i8 out, uniq (N,) i8 out) -> k: the distinct
 * bins rint((t - tmin) / step) ascending in uniq[:k], each point's index into them in inv;
 * -1 (nothing usable written) when a bin is negative, not finite or above MAX_BINS. */
static PyObject *time_bins(PyObject *self, PyObject *args) {
    PyObject *ot, *oi, *ou;
    double tmin, step;
    if (!PyArg_ParseTuple(args, "OddOO", &ot, &tmin, &step, &oi, &ou)) return NULL;
    Buf b[3] = {{0}};
    if (get(ot, &b[0], "times", 'd', 1, 0, 0, 0) < 0) return release(b, 1), NULL;
    Py_ssize_t n = count(&b[0]);
    if (get_n(oi, &b[1], "inv", 'q', 1, n, 1) < 0 || get_n(ou, &b[2], "uniq", 'q', 1, n, 1) < 0)
        return release(b, 3), NULL;
    const double *t = b[0].v.buf;
    int64_t *inv = b[1].v.buf, *uniq = b[2].v.buf;
    int64_t k = 0;
    int nomem = 0;
    Py_BEGIN_ALLOW_THREADS
    int64_t top = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = rint((t[i] - tmin) / step);
        if (!(v >= 0.0 && v <= (double)MAX_BINS)) {
            k = -1;
            break;
        }
        inv[i] = (int64_t)v;
        if (inv[i] > top) top = inv[i];
    }
    if (k == 0 && n > 0) {
        int64_t *rank = malloc((size_t)(top + 1) * sizeof(int64_t));
        if (rank == NULL) {
            nomem = 1;
        } else {
            memset(rank, 0, (size_t)(top + 1) * sizeof(int64_t));
            for (Py_ssize_t i = 0; i < n; i++) rank[inv[i]] = 1;
            for (int64_t v = 0; v <= top; v++)
                if (rank[v]) {
                    uniq[k] = v;
                    rank[v] = k++;
                }
            for (Py_ssize_t i = 0; i < n; i++) inv[i] = rank[inv[i]];
            free(rank);
        }
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (nomem) return PyErr_NoMemory();
    return PyLong_FromLongLong((long long)k);
}

/* -- placement ---------------------------------------------------------------------------- */

/* place_points(xyz (N, 3) f8, inv (N,) i8, T (K, 4, 4) f8, out (N, 3) f8): out[n] =
 * R p + t with R, t of T[inv[n]], summed as np.einsum('nij,nj->ni') + t does it. */
static PyObject *place_points(PyObject *self, PyObject *args) {
    PyObject *ox, *oi, *oT, *oo;
    if (!PyArg_ParseTuple(args, "OOOO", &ox, &oi, &oT, &oo)) return NULL;
    Buf b[4] = {{0}};
    if (get(ox, &b[0], "xyz", 'd', 2, 3, 0, 0) < 0) return release(b, 1), NULL;
    Py_ssize_t n = b[0].v.shape[0];
    if (get_n(oi, &b[1], "inv", 'q', 1, n, 0) < 0 || get(oT, &b[2], "T", 'd', 3, 4, 4, 0) < 0 ||
        get_n(oo, &b[3], "out", 'd', 2, 3 * n, 1) < 0)
        return release(b, 4), NULL;
    const double *x = b[0].v.buf, *T = b[2].v.buf;
    const int64_t *inv = b[1].v.buf;
    double *out = b[3].v.buf;
    int64_t k = b[2].v.shape[0];
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t j = inv[i];
        if (j < 0 || j >= k) {
            bad = 1;
            break;
        }
        const double *M = T + 16 * j, *p = x + 3 * i;
        for (int r = 0; r < 3; r++) {
            /* einsum's accumulator: products into zeros (a -0 product becomes +0), lanes
             * {0, 1} + {2, 3}, then the two sums */
            double a0 = M[4 * r] * p[0] + 0.0;
            double a1 = M[4 * r + 1] * p[1] + 0.0;
            double a2 = M[4 * r + 2] * p[2] + 0.0;
            double s = (a0 + a2) + (a1 + 0.0);
            out[3 * i + r] = s + M[4 * r + 3];
        }
    }
    Py_END_ALLOW_THREADS
    release(b, 4);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "inv holds an index outside T");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* -- clouds ------------------------------------------------------------------------------- */


/* A valid return (finite, not exactly the origin) is appended to out (k points so far);
 * returns whether it was (decode_pointcloud2's mask). */
static inline uint8_t keep_point(double u, double v, double w, double *out, Py_ssize_t *k) {
    if (!(isfinite(u) && isfinite(v) && isfinite(w) && (u != 0.0 || v != 0.0 || w != 0.0)))
        return 0;
    out[3 * *k] = u;
    out[3 * *k + 1] = v;
    out[3 * *k + 2] = w;
    *k += 1;
    return 1;
}

/* valid_xyz(xyz (N, 3) f8, out (N, 3) f8, mask (N,) bool) -> k: mask[n] = finite and not
 * (0, 0, 0); the valid rows in order in out[:k]. */
static PyObject *valid_xyz(PyObject *self, PyObject *args) {
    PyObject *ox, *oo, *om;
    if (!PyArg_ParseTuple(args, "OOO", &ox, &oo, &om)) return NULL;
    Buf b[3] = {{0}};
    if (get(ox, &b[0], "xyz", 'd', 2, 3, 0, 0) < 0) return release(b, 1), NULL;
    Py_ssize_t n = b[0].v.shape[0];
    if (get_n(oo, &b[1], "out", 'd', 2, 3 * n, 1) < 0 || get_n(om, &b[2], "mask", '?', 1, n, 1) < 0)
        return release(b, 3), NULL;
    const double *x = b[0].v.buf;
    double *out = b[1].v.buf;
    uint8_t *mask = b[2].v.buf;
    Py_ssize_t k = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        mask[i] = keep_point(x[3 * i], x[3 * i + 1], x[3 * i + 2], out, &k);
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    return PyLong_FromSsize_t(k);
}

/* -- rotations ---------------------------------------------------------------------------- */

static void quat_matrix(const double *A, const double *B, double *R, Py_ssize_t rs) {
    /* the rotation of the quaternion product A * B into R (rows rs doubles apart) */
    double ax = A[0], ay = A[1], az = A[2], aw = A[3];
    double bx = B[0], by = B[1], bz = B[2], bw = B[3];
    double x = aw * bx + ax * bw + ay * bz - az * by;
    double y = aw * by - ax * bz + ay * bw + az * bx;
    double z = aw * bz + ax * by - ay * bx + az * bw;
    double w = aw * bw - ax * bx - ay * by - az * bz;
    R[0] = 1.0 - 2.0 * (y * y + z * z);
    R[1] = 2.0 * (x * y - z * w);
    R[2] = 2.0 * (x * z + y * w);
    R[rs] = 2.0 * (x * y + z * w);
    R[rs + 1] = 1.0 - 2.0 * (x * x + z * z);
    R[rs + 2] = 2.0 * (y * z - x * w);
    R[2 * rs] = 2.0 * (x * z - y * w);
    R[2 * rs + 1] = 2.0 * (y * z + x * w);
    R[2 * rs + 2] = 1.0 - 2.0 * (x * x + y * y);
}

/* rotations(a (K, 4) f8, b (K, 4) f8, out (K, 3, 3) f8): the rotation matrices of the
 * quaternion products a * b (x, y, z, w), term for term as poses.quat_multiply and
 * poses.quats_to_matrices compute them. */
static PyObject *rotations(PyObject *self, PyObject *args) {
    PyObject *oa, *ob, *oo;
    if (!PyArg_ParseTuple(args, "OOO", &oa, &ob, &oo)) return NULL;
    Buf b[3] = {{0}};
    if (get(oa, &b[0], "a", 'd', 2, 4, 0, 0) < 0) return release(b, 1), NULL;
    Py_ssize_t n = b[0].v.shape[0];
    if (get_n(ob, &b[1], "b", 'd', 2, 4 * n, 0) < 0 || get_n(oo, &b[2], "out", 'd', 3, 9 * n, 1) < 0)
        return release(b, 3), NULL;
    const double *A = b[0].v.buf, *B = b[1].v.buf;
    double *out = b[2].v.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) quat_matrix(A + 4 * i, B + 4 * i, out + 9 * i, 3);
    Py_END_ALLOW_THREADS
    release(b, 3);
    Py_RETURN_NONE;
}

/* -- pose tracks -------------------------------------------------------------------------- */

/* track_prep(tq (K,), t (M,), p (M, 3), rv (M - 1, 3), lo, hi, start, end, max_gap, ok (K,)
 * bool, rows (K,) i8, i (K,) i8, a (K,), pos (K, 3), v (K, 3), angle (K,)) -> m: Track.at_many
 * up to its sines (M >= 2): per query inside [lo, hi] and on a bridged step, in order, its row,
 * step i, fraction a, interpolated position, rotation vector rv[i] * a and its length (rows
 * [:m]); ok[k] whether query k has a pose. */
static PyObject *track_prep(PyObject *self, PyObject *args) {
    PyObject *o[12];
    double lo, hi, start, end, gap;
    if (!PyArg_ParseTuple(args, "OOOOdddddOOOOOOO", &o[0], &o[1], &o[2], &o[3], &lo, &hi, &start,
                          &end, &gap, &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    Buf b[11] = {{0}};
    if (get(o[0], &b[0], "tq", 'd', 1, 0, 0, 0) < 0 || get(o[1], &b[1], "t", 'd', 1, 0, 0, 0) < 0)
        return release(b, 2), NULL;
    Py_ssize_t k = count(&b[0]), m = count(&b[1]);
    if (m < 2) {
        release(b, 2);
        PyErr_SetString(PyExc_ValueError, "a track of at least two poses is needed");
        return NULL;
    }
    if (get_n(o[2], &b[2], "p", 'd', 2, 3 * m, 0) < 0 ||
        get_n(o[3], &b[3], "rv", 'd', 2, 3 * (m - 1), 0) < 0 ||
        get_n(o[4], &b[4], "ok", '?', 1, k, 1) < 0 || get_n(o[5], &b[5], "rows", 'q', 1, k, 1) < 0 ||
        get_n(o[6], &b[6], "i", 'q', 1, k, 1) < 0 || get_n(o[7], &b[7], "a", 'd', 1, k, 1) < 0 ||
        get_n(o[8], &b[8], "pos", 'd', 2, 3 * k, 1) < 0 ||
        get_n(o[9], &b[9], "v", 'd', 2, 3 * k, 1) < 0 ||
        get_n(o[10], &b[10], "angle", 'd', 1, k, 1) < 0)
        return release(b, 11), NULL;
    const double *tq = b[0].v.buf, *tt = b[1].v.buf, *P = b[2].v.buf, *RV = b[3].v.buf;
    uint8_t *ok = b[4].v.buf;
    int64_t *rows = b[5].v.buf, *I = b[6].v.buf;
    double *A = b[7].v.buf, *pos = b[8].v.buf, *V = b[9].v.buf, *ang = b[10].v.buf;
    Py_ssize_t n = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < k; j++) {
        double x = tq[j];
        ok[j] = 0;
        if (!(x >= lo && x <= hi)) continue;
        double tc = x > start ? x : start; /* np.clip(t, start, end): min(max(t, start), end) */
        tc = tc < end ? tc : end;
        Py_ssize_t l = 0, r = m; /* searchsorted(t, tc, 'right'): the count of t <= tc */
        while (l < r) {
            Py_ssize_t mid = l + (r - l) / 2;
            if (tt[mid] <= tc)
                l = mid + 1;
            else
                r = mid;
        }
        Py_ssize_t i = l - 1;
        if (i < 0) i = 0;
        if (i > m - 2) i = m - 2;
        if (!(tt[i + 1] - tt[i] <= gap)) continue; /* a hole in the poses */
        ok[j] = 1;
        double a = (tc - tt[i]) / (tt[i + 1] - tt[i]);
        rows[n] = j;
        I[n] = i;
        A[n] = a;
        for (int c = 0; c < 3; c++) {
            pos[3 * n + c] = P[3 * i + c] + a * (P[3 * (i + 1) + c] - P[3 * i + c]);
            V[3 * n + c] = RV[3 * i + c] * a;
        }
        ang[n] = sqrt((V[3 * n] * V[3 * n] + V[3 * n + 1] * V[3 * n + 1]) + V[3 * n + 2] * V[3 * n + 2]);
        n++;
    }
    Py_END_ALLOW_THREADS
    release(b, 11);
    return PyLong_FromSsize_t(n);
}

/* track_finish(rows (m,) i8, i (m,) i8, pos (m, 3), v (m, 3), angle (m,), sin (m,), cos (m,),
 * angle4 (m,), q (M, 4), T (K, 4, 4) out): the rest of Track.at_many (rotvec_to_quats with
 * NumPy's sines, cosines and fourth powers, the product with q[i], the matrices): T[rows[r]]
 * the pose, every other T[k] the identity. */
static PyObject *track_finish(PyObject *self, PyObject *args) {
    PyObject *o[10];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9]))
        return NULL;
    Buf b[10] = {{0}};
    if (get(o[0], &b[0], "rows", 'q', 1, 0, 0, 0) < 0) return release(b, 1), NULL;
    Py_ssize_t n = count(&b[0]);
    if (get_n(o[1], &b[1], "i", 'q', 1, n, 0) < 0 || get_n(o[2], &b[2], "pos", 'd', 2, 3 * n, 0) < 0 ||
        get_n(o[3], &b[3], "v", 'd', 2, 3 * n, 0) < 0 ||
        get_n(o[4], &b[4], "angle", 'd', 1, n, 0) < 0 ||
        get_n(o[5], &b[5], "sin", 'd', 1, n, 0) < 0 || get_n(o[6], &b[6], "cos", 'd', 1, n, 0) < 0 ||
        get_n(o[7], &b[7], "angle4", 'd', 1, n, 0) < 0 ||
        get(o[8], &b[8], "q", 'd', 2, 0, 0, 0) < 0 || get(o[9], &b[9], "T", 'd', 3, 0, 0, 1) < 0)
        return release(b, 10), NULL;
    if (b[8].v.shape[1] != 4 || b[9].v.shape[1] != 4 || b[9].v.shape[2] != 4) {
        release(b, 10);
        PyErr_SetString(PyExc_ValueError, "q must be (M, 4) and T (K, 4, 4)");
        return NULL;
    }
    const int64_t *rows = b[0].v.buf, *I = b[1].v.buf;
    const double *pos = b[2].v.buf, *V = b[3].v.buf, *ang = b[4].v.buf, *sn = b[5].v.buf;
    const double *cs = b[6].v.buf, *a4 = b[7].v.buf, *Q = b[8].v.buf;
    double *T = b[9].v.buf;
    Py_ssize_t mq = b[8].v.shape[0], k = b[9].v.shape[0];
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < k; j++)
        for (int c = 0; c < 16; c++) T[16 * j + c] = (c % 5 == 0) ? 1.0 : 0.0;
    for (Py_ssize_t r = 0; r < n; r++) {
        int64_t j = rows[r], i = I[r];
        if (j < 0 || j >= k || i < 0 || i >= mq) {
            bad = 1;
            break;
        }
        double g = ang[r];
        /* np.where(small, 0.5 - angle**2 / 48 + angle**4 / 3840, sin(angle / 2) / angle) */
        double scale = g < 1e-3 ? (0.5 - (g * g) / 48.0) + a4[r] / 3840.0 : sn[r] / g;
        double rq[4] = {V[3 * r] * scale, V[3 * r + 1] * scale, V[3 * r + 2] * scale, cs[r]};
        double *M = T + 16 * j;
        quat_matrix(Q + 4 * i, rq, M, 4);
        M[3] = pos[3 * r];
        M[7] = pos[3 * r + 1];
        M[11] = pos[3 * r + 2];
    }
    Py_END_ALLOW_THREADS
    release(b, 10);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "rows or i hold an index outside T or q");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* -- MCAP chunks -------------------------------------------------------------------------- */

static uint64_t le64(const uint8_t *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

/* mcap_records(buf, recs (cap, 3) i8 out, times (cap,) u8 out) -> n: the message records of a
 * decompressed chunk in order, (channel id, payload start, payload end) and log time, as
 * mcap_chunks.ChunkedMcap._chunk walks them; -1 when a record is cut short, -2 when more
 * than cap messages, -3 when a message record is shorter than its fixed fields (the Python
 * walk decides what that is). */
static PyObject *mcap_records(PyObject *self, PyObject *args) {
    PyObject *ob, *orc, *ot;
    if (!PyArg_ParseTuple(args, "OOO", &ob, &orc, &ot)) return NULL;
    Buf b[3] = {{0}};
    if (get(ob, &b[0], "buf", 'y', 1, 0, 0, 0) < 0 || get(orc, &b[1], "recs", 'q', 2, 0, 0, 1) < 0)
        return release(b, 2), NULL;
    Py_ssize_t cap = b[1].v.shape[0];
    if (b[1].v.shape[1] != 3 || get_n(ot, &b[2], "times", 'Q', 1, cap, 1) < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "recs must have shape (cap, 3)");
        return release(b, 3), NULL;
    }
    const uint8_t *buf = b[0].v.buf;
    int64_t *recs = b[1].v.buf;
    uint64_t *times = b[2].v.buf;
    uint64_t end = (uint64_t)b[0].v.len;
    Py_ssize_t n = 0;
    Py_BEGIN_ALLOW_THREADS
    uint64_t o = 0;
    while (o < end) {
        if (o + 9 > end) {
            n = -1;
            break;
        }
        uint8_t op = buf[o];
        uint64_t ln = le64(buf + o + 1), body = o + 9;
        if (ln > end - body) { /* o = body + ln > end */
            n = -1;
            break;
        }
        o = body + ln;
        if (op == 0x05) {
            if (ln < 22) { /* a message record shorter than its fixed fields: left to Python */
                n = -3;
                break;
            }
            if (n >= cap) {
                n = -2;
                break;
            }
            recs[3 * n] = (int64_t)(buf[body] | (buf[body + 1] << 8));
            recs[3 * n + 1] = (int64_t)(body + 22);
            recs[3 * n + 2] = (int64_t)o;
            times[n] = le64(buf + body + 6);
            n++;
        }
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    return PyLong_FromSsize_t(n);
}

/* -- per-point times ---------------------------------------------------------------------- */

/* float_times(col (N,) f4 or f8, stamp, span, out (N,) f8) -> 1 when every time is within span
 * of stamp (out: the absolute times, stamp added unless some |value| > 1e6: already absolute),
 * 0 when not (out undefined): pointcloud.point_times for a float time field. */
static PyObject *float_times(PyObject *self, PyObject *args) {
    PyObject *oc, *oo;
    double stamp, span;
    if (!PyArg_ParseTuple(args, "OddO", &oc, &stamp, &span, &oo)) return NULL;
    Buf b[2] = {{0}};
    int f32 = 1;
    if (get(oc, &b[0], "col", 'f', 1, 0, 0, 0) < 0) {
        PyErr_Clear();
        release(b, 1);
        f32 = 0;
        if (get(oc, &b[0], "col", 'd', 1, 0, 0, 0) < 0) return release(b, 1), NULL;
    }
    Py_ssize_t n = count(&b[0]);
    if (get_n(oo, &b[1], "out", 'd', 1, n, 1) < 0) return release(b, 2), NULL;
    double *out = b[1].v.buf;
    int good = 1;
    Py_BEGIN_ALLOW_THREADS
    int absolute = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = f32 ? (double)((const float *)b[0].v.buf)[i] : ((const double *)b[0].v.buf)[i];
        out[i] = v;
        if (fabs(v) > 1e6) absolute = 1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double t = absolute ? out[i] : stamp + out[i];
        out[i] = t;
        if (!(fabs(t - stamp) <= span)) good = 0;
    }
    Py_END_ALLOW_THREADS
    release(b, 2);
    return PyLong_FromLong(good);
}

/* -- cloud payloads ----------------------------------------------------------------------- */

static double load_float(const uint8_t *p, int size) {
    if (size == 4) {
        float f;
        memcpy(&f, p, 4);
        return (double)f;
    }
    double d;
    memcpy(&d, p, 8);
    return d;
}

/* Whether len bytes are exactly n rows of step bytes (step > 0; no overflow). */
static int rows_fill(Py_ssize_t len, Py_ssize_t n, Py_ssize_t step) {
    return n >= 0 && n <= PY_SSIZE_T_MAX / step && len == n * step;
}

/* cloud_points(raw (N * step) u8, step, (x, y, z offsets), (x, y, z sizes 4 or 8), xyz (N, 3)
 * f8 out, mask (N,) bool out) -> k: the little-endian float coordinates of every point, the
 * valid ones (finite, not the origin) compacted into xyz[:k] (pointcloud.decode_pointcloud2). */
static PyObject *cloud_points(PyObject *self, PyObject *args) {
    PyObject *orw, *ox, *om;
    Py_ssize_t step, xo, yo, zo;
    int xs, ys, zs;
    if (!PyArg_ParseTuple(args, "On(nnn)(iii)OO", &orw, &step, &xo, &yo, &zo, &xs, &ys, &zs, &ox,
                          &om))
        return NULL;
    Buf b[3] = {{0}};
    if (get(orw, &b[0], "raw", 'y', 1, 0, 0, 0) < 0 || get(ox, &b[1], "xyz", 'd', 2, 0, 0, 1) < 0)
        return release(b, 2), NULL;
    Py_ssize_t n = b[1].v.shape[0];
    if (get_n(om, &b[2], "mask", '?', 1, n, 1) < 0) return release(b, 3), NULL;
    int sizes_ok = (xs == 4 || xs == 8) && (ys == 4 || ys == 8) && (zs == 4 || zs == 8);
    if (b[1].v.shape[1] != 3 || step <= 0 || !sizes_ok || !rows_fill(b[0].v.len, n, step) ||
        xo < 0 || yo < 0 || zo < 0 || xo > step - xs || yo > step - ys || zo > step - zs) {
        release(b, 3);
        PyErr_SetString(PyExc_ValueError, "cloud_points: the layout does not fit the buffers");
        return NULL;
    }
    const uint8_t *raw = b[0].v.buf;
    double *out = b[1].v.buf;
    uint8_t *mask = b[2].v.buf;
    Py_ssize_t k = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        const uint8_t *p = raw + i * step;
        mask[i] = keep_point(load_float(p + xo, xs), load_float(p + yo, ys), load_float(p + zo, zs),
                             out, &k);
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    return PyLong_FromSsize_t(k);
}

/* cloud_field(raw (N * step) u8, step, offset, size, mask (N,) bool, out (k * size) u8): the
 * bytes of one field of the points where mask is set, in order. */
static PyObject *cloud_field(PyObject *self, PyObject *args) {
    PyObject *orw, *om, *oo;
    Py_ssize_t step, off, size;
    if (!PyArg_ParseTuple(args, "OnnnOO", &orw, &step, &off, &size, &om, &oo)) return NULL;
    Buf b[3] = {{0}};
    if (get(orw, &b[0], "raw", 'y', 1, 0, 0, 0) < 0 || get(om, &b[1], "mask", '?', 1, 0, 0, 0) < 0 ||
        get(oo, &b[2], "out", 'y', 1, 0, 0, 1) < 0)
        return release(b, 3), NULL;
    Py_ssize_t n = count(&b[1]);
    const uint8_t *raw = b[0].v.buf, *mask = b[1].v.buf;
    uint8_t *out = b[2].v.buf;
    if (step <= 0 || size <= 0 || off < 0 || size > step || off > step - size ||
        !rows_fill(b[0].v.len, n, step) || b[2].v.len % size) {
        release(b, 3);
        PyErr_SetString(PyExc_ValueError, "cloud_field: the layout does not fit the buffers");
        return NULL;
    }
    Py_ssize_t k = b[2].v.len / size, j = 0;
    Py_BEGIN_ALLOW_THREADS
    const uint8_t *src = raw + off;
#define GATHER(SZ)                                                                            \
    for (Py_ssize_t i = 0; i < n; i++, src += step)                                           \
        if (mask[i]) {                                                                        \
            if (j == k) break;                                                                \
            memcpy(out + j * (SZ), src, (SZ));                                                \
            j++;                                                                              \
        }
    switch (size) {
    case 1: GATHER(1) break;
    case 2: GATHER(2) break;
    case 4: GATHER(4) break;
    case 8: GATHER(8) break;
    default: GATHER((size_t)size) break;
    }
#undef GATHER
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (j != k) {
        PyErr_SetString(PyExc_ValueError, "cloud_field: out does not hold the masked points");
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"time_bins", time_bins, METH_VARARGS,
     "time_bins(times, tmin, step, inv, uniq) -> k (-1: bins out of range, use NumPy)"},
    {"place_points", place_points, METH_VARARGS,
     "place_points(xyz, inv, T, out): out[n] = T[inv[n]] applied to xyz[n]"},
    {"valid_xyz", valid_xyz, METH_VARARGS,
     "valid_xyz(xyz, out, mask) -> k: the finite non-origin rows compacted into out[:k]"},
    {"track_prep", track_prep, METH_VARARGS,
     "track_prep(tq, t, p, rv, lo, hi, start, end, max_gap, ok, rows, i, a, pos, v, angle) -> m"},
    {"track_finish", track_finish, METH_VARARGS,
     "track_finish(rows, i, pos, v, angle, sin, cos, angle4, q, T)"},
    {"mcap_records", mcap_records, METH_VARARGS,
     "mcap_records(buf, recs, times) -> n (-1: a record cut short; -2, -3: use Python)"},
    {"float_times", float_times, METH_VARARGS,
     "float_times(col, stamp, span, out) -> 1 (times in out) or 0 (not within span)"},
    {"cloud_points", cloud_points, METH_VARARGS,
     "cloud_points(raw, step, offsets, sizes, xyz, mask) -> k valid points in xyz[:k]"},
    {"cloud_field", cloud_field, METH_VARARGS,
     "cloud_field(raw, step, offset, size, mask, out): one field of the masked points"},
    {"rotations", rotations, METH_VARARGS,
     "rotations(a, b, out): out[k] = the rotation matrix of the quaternion product a[k] * b[k]"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_clogs",
                                    "Log-reading kernels in C (see _clogs.c).", -1, methods};

PyMODINIT_FUNC PyInit__clogs(void) { return PyModule_Create(&module); }
