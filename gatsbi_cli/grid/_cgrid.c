/* Occupancy-grid kernels compiled ahead of time (a C extension built at install; the numba
 * kernels in _kernels.py are the fallback where no C compiler was available), and the OctoMap
 * .bt/.ot body parsers (numba twins in _io_kernels.py).
 *
 * The same storage and the same arithmetic as _kernels.py, so both give bit-identical maps
 * (tests/grid/test_cgrid.py compares them): 16^3-voxel blocks found through an open-addressing
 * hash table; OctoMap's unsigned keys (floor(x * (1 / res)) + 32768); OctoMap's
 * computeUpdate/computeRayKeys arithmetic (float32 points, directions and norms; double
 * tMax/tDelta).
 *
 * One difference in how the work is done, not in the result: a ray marks the voxels it frees in
 * a per-block "pending" bitmask only, and the free update is applied once per voxel when the
 * scan's rays are all traced. Every voxel is updated at most once per scan either way (occupied
 * end points first), and an update depends only on the voxel's value before the scan, so the
 * log-odds are the same; the hot loop no longer reads and writes a float at every step. A scan
 * with a max range is traced into a dense window around its origin instead of block by block
 * (see "the scan window" below): again the same voxels, only found another way.
 *
 * bits (cap, 128) int64 per block: words 0..63 the voxels updated this scan ("done"), words
 * 64..127 the voxels a ray freed and not yet updated ("pending"). tags (cap,) the scan that
 * last touched the block; a block is given fresh masks the first time a scan touches it.
 *
 * Array arguments come through the buffer protocol (no NumPy headers needed to build); their
 * types, shapes and contiguity are checked, and the kernels release the GIL, so two threads can
 * fill the two stores of OccupancyGrid(threads=2) at once.
 */
#include "../_cbuf.h"
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define HAVE_AVX2_PATH 1 /* functions with target("avx2"), used where the CPU has it */
#endif

#define TREE_MAX 32768
#define KEY_LIMIT 65536
#define BLOCK_VOXELS 4096
#define WORDS 64
#define BITS_ROW 128
#define DONE 0
#define NEED_SPACE 1
#define CORRUPT 2 /* never returned: raised */
#define BAD_RESUME 4 /* raised */
#define OUTSIDE 5 /* raised */



/* -- the map ------------------------------------------------------------------------------ */
typedef struct {
    int32_t *htab;
    int64_t hmask;
    int64_t *bkeys;
    float *lo;
    int64_t *bits;
    int64_t *tags;
    int64_t *nb;
    int64_t scan;
} Map;

static inline int64_t hash_of(int64_t packed, int64_t mask) {
    int64_t bx = packed & 0xFFF, by = (packed >> 12) & 0xFFF, bz = packed >> 24;
    return ((bx * 73856093) ^ (by * 19349663) ^ (bz * 83492791)) & mask;
}

/* Index of block (bx, by, bz), created (all NaN) if absent; its masks are fresh this scan.
 * -1 for a table that names a block beyond the store's count or has no empty slot (only a
 * store not made by OccupancyGrid: the caller raises). */
static inline int64_t block_of(Map *m, int64_t bx, int64_t by, int64_t bz) {
    int64_t packed = bx | (by << 12) | (bz << 24);
    int64_t h = hash_of(packed, m->hmask);
    for (int64_t probes = 0; probes <= m->hmask; probes++) {
        int64_t idx = m->htab[h];
        if (idx >= m->nb[0]) return -1;
        if (idx < 0) {
            idx = m->nb[0];
            m->nb[0] = idx + 1;
            m->htab[h] = (int32_t)idx;
            m->bkeys[idx] = packed;
            float *row = m->lo + idx * BLOCK_VOXELS;
            for (int j = 0; j < BLOCK_VOXELS; j++) row[j] = NAN;
            memset(m->bits + idx * BITS_ROW, 0, BITS_ROW * sizeof(int64_t));
            m->tags[idx] = m->scan;
            return idx;
        }
        if (m->bkeys[idx] == packed) {
            if (m->tags[idx] != m->scan) {
                m->tags[idx] = m->scan;
                memset(m->bits + idx * BITS_ROW, 0, BITS_ROW * sizeof(int64_t));
            }
            return idx;
        }
        h = (h + 1) & m->hmask;
    }
    return -1;
}

static inline int local_of(int64_t kx, int64_t ky, int64_t kz) {
    return (int)((kx & 15) | ((ky & 15) << 4) | ((kz & 15) << 8));
}

/* Apply delta to a voxel unless it was updated this scan (the end points: occupied wins). */
static inline void update_now(Map *m, int64_t b, int local, float delta, float cmin, float cmax) {
    int64_t *done = m->bits + b * BITS_ROW;
    uint64_t bit = (uint64_t)1 << (local & 63);
    uint64_t x = (uint64_t)done[local >> 6];
    if (x & bit) return;
    done[local >> 6] = (int64_t)(x | bit);
    float *p = m->lo + b * BLOCK_VOXELS + local;
    float v = *p;
    float v0 = (v != v) ? 0.0f : v;
    float nv = v0 + delta;
    nv = nv < cmin ? cmin : nv;
    nv = nv > cmax ? cmax : nv;
    *p = nv;
}

static inline void mark_free(Map *m, int64_t b, int local) {
    m->bits[b * BITS_ROW + WORDS + (local >> 6)] |= (int64_t)((uint64_t)1 << (local & 63));
}

/* The free update of the voxels todo marks in a 64-voxel word of a block's log-odds, row. */
static void free_word(float *row, uint64_t todo, float miss, float cmin, float cmax) {
    while (todo) {
        int j = __builtin_ctzll(todo);
        todo &= todo - 1;
        float v = row[j];
        float v0 = (v != v) ? 0.0f : v;
        float nv = v0 + miss;
        nv = nv < cmin ? cmin : nv;
        nv = nv > cmax ? cmax : nv;
        row[j] = nv;
    }
}

#ifdef HAVE_AVX2_PATH
/* free_word eight voxels at a time: each voxel's new value is free_word's (NaN taken as 0, plus
 * miss, clamped: the sum is never NaN or -0, as miss < 0, so max and min clamp as its
 * comparisons do), stored where its bit is set; the other voxels keep their values */
__attribute__((target("avx2"))) static void free_word_avx2(float *row, uint64_t todo, float miss,
                                                           float cmin, float cmax) {
    const __m256 vmiss = _mm256_set1_ps(miss), vmin = _mm256_set1_ps(cmin),
                 vmax = _mm256_set1_ps(cmax);
    const __m256i lanes = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    for (int k = 0; k < 8; k++) {
        unsigned byte = (unsigned)(todo >> (8 * k)) & 0xFFu;
        if (!byte) continue;
        float *p = row + 8 * k;
        __m256i sel =
            _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int)byte), lanes), lanes);
        __m256 v = _mm256_loadu_ps(p);
        __m256 v0 = _mm256_andnot_ps(_mm256_cmp_ps(v, v, _CMP_UNORD_Q), v);
        __m256 nv = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(v0, vmiss), vmin), vmax);
        _mm256_storeu_ps(p, _mm256_blendv_ps(v, nv, _mm256_castsi256_ps(sel)));
    }
}
#endif

/* The pending free updates of every block this scan touched, each voxel once (eight at a time
 * with simd). */
static void apply_pending(Map *m, float miss, float cmin, float cmax, int simd) {
    int64_t nb = m->nb[0];
    for (int64_t b = 0; b < nb; b++) {
        if (m->tags[b] != m->scan) continue;
        int64_t *done = m->bits + b * BITS_ROW;
        int64_t *pend = done + WORDS;
        float *row = m->lo + b * BLOCK_VOXELS;
        for (int w = 0; w < WORDS; w++) {
            uint64_t todo = (uint64_t)pend[w] & ~(uint64_t)done[w];
            pend[w] = 0;
            if (!todo) continue;
            done[w] = (int64_t)((uint64_t)done[w] | todo);
#ifdef HAVE_AVX2_PATH
            if (simd) {
                free_word_avx2(row + w * 64, todo, miss, cmin, cmax);
                continue;
            }
#endif
            free_word(row + w * 64, todo, miss, cmin, cmax);
        }
    }
    (void)simd;
}

/* OctoMap's key, floor(c * (1 / res)) + 32768; -1 (outside the keys, as any key out of
 * 0..65535 is) for a value no int64 holds (a point 1e30 m away), not undefined behaviour. */
static inline int64_t key_of(float c, double inv_res) {
    double v = floor(inv_res * (double)c);
    if (!(v > -4.0e18 && v < 4.0e18)) return -1;
    return (int64_t)v + TREE_MAX;
}

static inline int in_range(int64_t k) { return k >= 0 && k < KEY_LIMIT; }

static inline int owned(int64_t bx, int64_t by, int64_t bz, int64_t part) {
    return part < 0 || ((bx + by + bz) & 1) == part;
}

/* OctoMap's computeRayKeys(origin, end): the origin voxel and the voxels up to (not including)
 * the end voxel are marked free (only in the blocks of part); ok and ek are their keys (key_of:
 * computed once by the caller), both inside the keys (blocks_needed > 0: the caller does not
 * trace a ray it gives 0). 0, or -1 from block_of. */
static int ray(Map *m, const int64_t *ok, const int64_t *ek, float ox, float oy, float oz, float ex,
               float ey, float ez, double res, int64_t part) {
    int64_t kx = ok[0], ky = ok[1], kz = ok[2];
    const int64_t ekx = ek[0], eky = ek[1], ekz = ek[2];
    if (kx == ekx && ky == eky && kz == ekz) return 0;
    int64_t cbx = kx >> 4, cby = ky >> 4, cbz = kz >> 4;
    int own = owned(cbx, cby, cbz, part);
    int64_t b = 0;
    if (own) {
        b = block_of(m, cbx, cby, cbz);
        if (b < 0) return -1;
        mark_free(m, b, local_of(kx, ky, kz));
    }
    float dx = ex - ox, dy = ey - oy, dz = ez - oz;
    float nsq = (dx * dx + dy * dy) + dz * dz;
    float length = (float)sqrt((double)nsq);
    dx = dx / length;
    dy = dy / length;
    dz = dz / length;
    double half = res * 0.5;
    int sx = dx > 0 ? 1 : (dx < 0 ? -1 : 0);
    int sy = dy > 0 ? 1 : (dy < 0 ? -1 : 0);
    int sz = dz > 0 ? 1 : (dz < 0 ? -1 : 0);
    double tmx = DBL_MAX, tdx = DBL_MAX, tmy = DBL_MAX, tdy = DBL_MAX, tmz = DBL_MAX,
           tdz = DBL_MAX;
    if (sx != 0) {
        double vb = ((double)(kx - TREE_MAX) + 0.5) * res + (double)(float)(sx * half);
        tmx = (vb - (double)ox) / (double)dx;
        tdx = res / fabs((double)dx);
    }
    if (sy != 0) {
        double vb = ((double)(ky - TREE_MAX) + 0.5) * res + (double)(float)(sy * half);
        tmy = (vb - (double)oy) / (double)dy;
        tdy = res / fabs((double)dy);
    }
    if (sz != 0) {
        double vb = ((double)(kz - TREE_MAX) + 0.5) * res + (double)(float)(sz * half);
        tmz = (vb - (double)oz) / (double)dz;
        tdz = res / fabs((double)dz);
    }
    double flen = (double)length;
    uint64_t *pend = (uint64_t *)(m->bits + b * BITS_ROW + WORDS);
    for (;;) {
        /* OctoMap: x if tMax.x < tMax.y and tMax.x < tMax.z; else y if tMax.y < tMax.z; else z
         * (branches, not a branch-free axis pick: measured 1.8x faster, the axis sequence along
         * a ray is well predicted) */
        int newblock;
        if (tmx < tmy) {
            if (tmx < tmz) {
                kx += sx;
                tmx += tdx;
                newblock = (kx >> 4) != cbx;
            } else {
                kz += sz;
                tmz += tdz;
                newblock = (kz >> 4) != cbz;
            }
        } else {
            if (tmy < tmz) {
                ky += sy;
                tmy += tdy;
                newblock = (ky >> 4) != cby;
            } else {
                kz += sz;
                tmz += tdz;
                newblock = (kz >> 4) != cbz;
            }
        }
        if (kx == ekx && ky == eky && kz == ekz) break;
        double dist = tmy < tmz ? tmy : tmz;
        dist = tmx < dist ? tmx : dist;
        if (dist > flen) break;
        if (newblock) {
            if (!(in_range(kx) && in_range(ky) && in_range(kz))) break;
            cbx = kx >> 4;
            cby = ky >> 4;
            cbz = kz >> 4;
            own = owned(cbx, cby, cbz, part);
            if (own) {
                b = block_of(m, cbx, cby, cbz);
                if (b < 0) return -1;
                pend = (uint64_t *)(m->bits + b * BITS_ROW + WORDS);
            }
        }
        if (own) {
            int local = local_of(kx, ky, kz);
            pend[local >> 6] |= (uint64_t)1 << (local & 63);
        }
    }
    return 0;
}

static inline float norm_of(float dx, float dy, float dz) { return (dx * dx + dy * dy) + dz * dz; }

/* Point i's ray as insertPointCloud takes it: -1 for a point below the min range (no ray), else
 * its end in e (clipped at the max range when it is beyond: then 1, else 0). */
static inline int ray_end(const float *pts, Py_ssize_t i, float ox, float oy, float oz,
                          double maxrange, double minrange, float *e) {
    float px = pts[3 * i], py = pts[3 * i + 1], pz = pts[3 * i + 2];
    float dx = px - ox, dy = py - oy, dz = pz - oz;
    double nrm = sqrt((double)norm_of(dx, dy, dz));
    if (nrm < minrange) return -1;
    if (maxrange >= 0.0 && nrm > maxrange) {
        float fl = (float)nrm, fmax = (float)maxrange;
        e[0] = ox + (dx / fl) * fmax;
        e[1] = oy + (dy / fl) * fmax;
        e[2] = oz + (dz / fl) * fmax;
        return 1;
    }
    e[0] = px, e[1] = py, e[2] = pz;
    return 0;
}

/* The blocks the ray from the origin (keys ok) to its end (keys ek) may create: one per block
 * boundary it crosses and the first, plus one; none when an end is outside the keys (ray()
 * marks nothing then), so that a point a million metres away does not make the store grow by
 * its distance. */
static inline int64_t blocks_needed(const int64_t *ok, const int64_t *ek) {
    if (!(in_range(ok[0]) && in_range(ok[1]) && in_range(ok[2]) && in_range(ek[0]) &&
          in_range(ek[1]) && in_range(ek[2])))
        return 0;
    return llabs((ek[0] >> 4) - (ok[0] >> 4)) + llabs((ek[1] >> 4) - (ok[1] >> 4)) +
           llabs((ek[2] >> 4) - (ok[2] >> 4)) + 2;
}

/* -- the scan window ----------------------------------------------------------------------
 * With a max range, the voxels a scan's rays free all lie within H = ceil(max_range / res) + 4
 * keys of the origin voxel on each axis: ray() marks a voxel only when the ray entered it at
 * t <= its length (the smallest tMax after the step is its exit time), and a clipped or kept
 * ray is at most max_range long, so its voxels are at most ceil(max_range / res) + 1 keys away,
 * and the voxel a ray ends on one key further. The kernel traces such a scan's rays into a
 * dense bitmap of that window (one bit per voxel, x fastest, in the store's `win` array)
 * without looking up a block, and then moves each 16-voxel piece of a row into its block's
 * pending mask. The voxels marked are ray()'s own (the same arithmetic in the same order, the
 * end voxel tested by its window index, which is one-to-one with its keys); only the order
 * blocks are created in differs, and to_arrays and every export sort blocks by key.
 *
 * Rays are set up in pools of POOL, ordered by their number of steps (the keys' Manhattan
 * distance, exact for a ray that reaches its end voxel) and, where the CPU has AVX2, traced
 * eight at a time (two vectors of four lanes; a lane that has ended stands still and marks
 * nothing, and the eight end together because they have the same number of steps). Without
 * AVX2 each ray is traced alone, the same steps without vectors.
 *
 * The window is used when the scan has a max range, the window lies inside the keys and holds
 * at most WIN_MAX_BITS voxels (32 MiB); otherwise ray() traces the scan block by block, as
 * before. */
#define WIN_HEAD 16
#define POOL 2048
#define PSTRIDE (POOL + 8)
#define NBUCKET 4096
/* the pool's arrays, PSTRIDE words each: sorted (tx ty tz dx dy dz fl ex sx sy sz) and as set up
 * (px py pz eidx est) */
enum { P_TX, P_TY, P_TZ, P_DX, P_DY, P_DZ, P_FL, P_EX, P_SX, P_SY, P_SZ, P_PX, P_PY, P_PZ, P_EI,
       P_EST, P_N };
#define WIN_FIXED (WIN_HEAD + P_N * PSTRIDE + NBUCKET + POOL + 4096)
#define WIN_MAX_BITS ((int64_t)1 << 28)
#define NEED_WINDOW 3

/* window header words: a scan's marks are in the window and not yet all moved into blocks;
 * the keys the transfer reads (the bounds of the scan's ends, with a margin) */
enum { H_DIRTY, H_XLO, H_XHI, H_YLO, H_YHI, H_ZLO, H_ZHI };

static int use_window = 1, use_simd = 1;

typedef struct {
    int64_t wx0, wy0, wz0, nx, ny, nz; /* first keys and sizes (nx a multiple of 64) */
    int64_t words;                    /* of the whole buffer */
} WinGeom;

/* The window of a scan from origin keys ok at max range maxrange; 0 when the scan is not one
 * for the window (no max range, a window outside the keys or larger than WIN_MAX_BITS). */
static int win_geom(const int64_t *ok, double maxrange, double inv_res, WinGeom *g) {
    if (!use_window || !(maxrange >= 0.0) || !(maxrange * inv_res < 16384.0)) return 0;
    int64_t h = (int64_t)ceil(maxrange * inv_res) + 4;
    g->wx0 = (ok[0] - h) & ~(int64_t)15;
    g->nx = ((ok[0] + h + 1 - g->wx0) + 63) & ~(int64_t)63;
    g->wy0 = ok[1] - h;
    g->wz0 = ok[2] - h;
    g->ny = g->nz = 2 * h + 1;
    if (g->wx0 < 0 || g->wy0 < 0 || g->wz0 < 0 || g->wx0 + g->nx > KEY_LIMIT ||
        g->wy0 + g->ny > KEY_LIMIT || g->wz0 + g->nz > KEY_LIMIT)
        return 0;
    int64_t bits = g->nx * g->ny * g->nz;
    if (bits > WIN_MAX_BITS) return 0;
    g->words = WIN_FIXED + bits / 64 + 1;
    return 1;
}

static inline int64_t win_index(const WinGeom *g, int64_t kx, int64_t ky, int64_t kz) {
    return (kx - g->wx0) + g->nx * ((ky - g->wy0) + g->ny * (kz - g->wz0));
}

/* What setting a ray up needs: the origin, the centre of its voxel, the window's strides, the
 * resolution and the half voxel ahead, (float)(res / 2) and (float)(-res / 2). */
typedef struct {
    double o[3], vc[3];
    int64_t stride[3];
    double res, hpos, hneg;
    float ox, oy, oz;
} SetupK;

/* ray()'s set-up of the rays order[q0..n) into pool slots q0..n: directions, tMax, tDelta,
 * steps (a sign times the axis' stride) and length; without a branch on the signs. */
static void setup_scalar(double **P, const int64_t *order, int64_t q0, int64_t n,
                         const SetupK *K) {
    int64_t *EX = (int64_t *)P[P_EX], *S[3] = {(int64_t *)P[P_SX], (int64_t *)P[P_SY],
                                               (int64_t *)P[P_SZ]};
    const int64_t *EI = (const int64_t *)P[P_EI];
    for (int64_t q = q0; q < n; q++) {
        int64_t r = order[q];
        float ex = (float)P[P_PX][r], ey = (float)P[P_PY][r], ez = (float)P[P_PZ][r];
        float dx = ex - K->ox, dy = ey - K->oy, dz = ez - K->oz;
        float nsq = (dx * dx + dy * dy) + dz * dz;
        float length = (float)sqrt((double)nsq);
        float d[3] = {dx / length, dy / length, dz / length};
        for (int a = 0; a < 3; a++) {
            double da = (double)d[a];
            int pos = da > 0, neg = da < 0;
            double vb = K->vc[a] + (pos ? K->hpos : K->hneg);
            double tm = (vb - K->o[a]) / da, td = K->res / fabs(da);
            P[P_TX + a][q] = (pos | neg) ? tm : DBL_MAX;
            P[P_DX + a][q] = (pos | neg) ? td : DBL_MAX;
            S[a][q] = (int64_t)(pos - neg) * K->stride[a];
        }
        P[P_FL][q] = (double)length;
        EX[q] = EI[r];
    }
}

#ifdef HAVE_AVX2_PATH
/* The same set-up four rays at a time (the same float and double operations, in the same
 * order, on vectors); returns how many it set up (a multiple of 4). */
__attribute__((target("avx2"))) static int64_t setup_avx2(double **P, const int64_t *order,
                                                          int64_t n, const SetupK *K) {
    int64_t *EX = (int64_t *)P[P_EX];
    const int64_t *EI = (const int64_t *)P[P_EI];
    const __m128 ox = _mm_set1_ps(K->ox), oy = _mm_set1_ps(K->oy), oz = _mm_set1_ps(K->oz);
    const __m256d zero = _mm256_setzero_pd(), big = _mm256_set1_pd(DBL_MAX),
                  res = _mm256_set1_pd(K->res), hpos = _mm256_set1_pd(K->hpos),
                  hneg = _mm256_set1_pd(K->hneg),
                  sign = _mm256_castsi256_pd(_mm256_set1_epi64x((int64_t)0x7FFFFFFFFFFFFFFFLL));
    int64_t q = 0;
    for (; q + 4 <= n; q += 4) {
        const int64_t r0 = order[q], r1 = order[q + 1], r2 = order[q + 2], r3 = order[q + 3];
        __m128 ex = _mm_set_ps((float)P[P_PX][r3], (float)P[P_PX][r2], (float)P[P_PX][r1],
                               (float)P[P_PX][r0]);
        __m128 ey = _mm_set_ps((float)P[P_PY][r3], (float)P[P_PY][r2], (float)P[P_PY][r1],
                               (float)P[P_PY][r0]);
        __m128 ez = _mm_set_ps((float)P[P_PZ][r3], (float)P[P_PZ][r2], (float)P[P_PZ][r1],
                               (float)P[P_PZ][r0]);
        __m128 dx = _mm_sub_ps(ex, ox), dy = _mm_sub_ps(ey, oy), dz = _mm_sub_ps(ez, oz);
        __m128 nsq = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)),
                                _mm_mul_ps(dz, dz));
        __m128 length = _mm256_cvtpd_ps(_mm256_sqrt_pd(_mm256_cvtps_pd(nsq)));
        __m128 d[3] = {_mm_div_ps(dx, length), _mm_div_ps(dy, length), _mm_div_ps(dz, length)};
        for (int a = 0; a < 3; a++) {
            __m256d da = _mm256_cvtps_pd(d[a]);
            __m256d pos = _mm256_cmp_pd(da, zero, _CMP_GT_OQ), neg = _mm256_cmp_pd(da, zero, _CMP_LT_OQ);
            __m256d vb = _mm256_add_pd(_mm256_set1_pd(K->vc[a]), _mm256_blendv_pd(hneg, hpos, pos));
            __m256d tm = _mm256_div_pd(_mm256_sub_pd(vb, _mm256_set1_pd(K->o[a])), da);
            __m256d td = _mm256_div_pd(res, _mm256_and_pd(da, sign));
            __m256d any = _mm256_or_pd(pos, neg);
            _mm256_storeu_pd(P[P_TX + a] + q, _mm256_blendv_pd(big, tm, any));
            _mm256_storeu_pd(P[P_DX + a] + q, _mm256_blendv_pd(big, td, any));
            __m256i st = _mm256_set1_epi64x(K->stride[a]);
            __m256i s = _mm256_sub_epi64(_mm256_and_si256(_mm256_castpd_si256(pos), st),
                                         _mm256_and_si256(_mm256_castpd_si256(neg), st));
            _mm256_storeu_si256((__m256i *)(P[P_SX + a] + q), s);
        }
        _mm256_storeu_pd(P[P_FL] + q, _mm256_cvtps_pd(length));
        EX[q] = EI[r0];
        EX[q + 1] = EI[r1];
        EX[q + 2] = EI[r2];
        EX[q + 3] = EI[r3];
    }
    return q;
}
#endif

/* Order the pool's n rays by their number of steps (a counting sort) and set each one up, in
 * that order, exactly as ray() does; pads to a multiple of 8 with rays that have ended. */
static void pool_setup(uint64_t *w, int64_t n, float ox, float oy, float oz, const int64_t *ok,
                       double res, const WinGeom *g) {
    double *P[P_N];
    for (int a = 0; a < P_N; a++) P[a] = (double *)(w + WIN_HEAD + (int64_t)a * PSTRIDE);
    int64_t *cnt = (int64_t *)(w + WIN_HEAD + (int64_t)P_N * PSTRIDE);
    int64_t *order = cnt + NBUCKET;
    const int64_t *est = (const int64_t *)P[P_EST];
    memset(cnt, 0, NBUCKET * sizeof(int64_t));
    for (int64_t r = 0; r < n; r++) cnt[est[r] < NBUCKET ? est[r] : NBUCKET - 1]++;
    int64_t acc = 0;
    for (int e = 0; e < NBUCKET; e++) {
        int64_t c = cnt[e];
        cnt[e] = acc;
        acc += c;
    }
    for (int64_t r = 0; r < n; r++) order[cnt[est[r] < NBUCKET ? est[r] : NBUCKET - 1]++] = r;
    int64_t *EX = (int64_t *)P[P_EX], *SX = (int64_t *)P[P_SX], *SY = (int64_t *)P[P_SY],
            *SZ = (int64_t *)P[P_SZ];
    SetupK K = {{(double)ox, (double)oy, (double)oz},
                {((double)(ok[0] - TREE_MAX) + 0.5) * res, ((double)(ok[1] - TREE_MAX) + 0.5) * res,
                 ((double)(ok[2] - TREE_MAX) + 0.5) * res},
                {1, g->nx, g->nx * g->ny},
                res,
                (double)(float)(res * 0.5),
                (double)(float)(-(res * 0.5)),
                ox,
                oy,
                oz};
    int64_t q0 = 0;
#ifdef HAVE_AVX2_PATH
    if (use_simd) q0 = setup_avx2(P, order, n, &K);
#endif
    setup_scalar(P, order, q0, n, &K);
    for (int64_t q = n; q < ((n + 7) & ~(int64_t)7); q++) {
        P[P_TX][q] = P[P_TY][q] = P[P_TZ][q] = 1.0;
        P[P_DX][q] = P[P_DY][q] = P[P_DZ][q] = 1.0;
        P[P_FL][q] = -1.0; /* ended before it began: marks nothing */
        EX[q] = -1;
        SX[q] = SY[q] = SZ[q] = 0;
    }
}

/* ray()'s steps for the pool's rays, one at a time, into the bitmap bm */
static void trace_scalar(uint64_t *w, int64_t n, int64_t oidx, uint64_t *bm) {
    const double *P[P_N];
    for (int a = 0; a < P_N; a++) P[a] = (const double *)(w + WIN_HEAD + (int64_t)a * PSTRIDE);
    const int64_t *EX = (const int64_t *)P[P_EX], *SX = (const int64_t *)P[P_SX],
                  *SY = (const int64_t *)P[P_SY], *SZ = (const int64_t *)P[P_SZ];
    for (int64_t q = 0; q < n; q++) {
        double tmx = P[P_TX][q], tmy = P[P_TY][q], tmz = P[P_TZ][q];
        const double tdx = P[P_DX][q], tdy = P[P_DY][q], tdz = P[P_DZ][q], flen = P[P_FL][q];
        const int64_t ex = EX[q], sx = SX[q], sy = SY[q], sz = SZ[q];
        int64_t ix = oidx;
        for (;;) { /* OctoMap's choice: x if it is before y and z, else y if before z, else z */
            if (tmx < tmy && tmx < tmz) {
                ix += sx;
                tmx += tdx;
            } else if (tmy < tmz) {
                ix += sy;
                tmy += tdy;
            } else {
                ix += sz;
                tmz += tdz;
            }
            if (ix == ex) break;
            double dist = tmy < tmz ? tmy : tmz;
            dist = tmx < dist ? tmx : dist;
            if (dist > flen) break;
            bm[ix >> 6] |= (uint64_t)1 << (ix & 63);
        }
    }
}

#ifdef HAVE_AVX2_PATH
/* the same steps for eight rays at once: the axis masks as ray()'s branches choose (x if
 * tx < ty and tx < tz, else y if ty < tz, else z), a lane's tMax moved by a blend of tMax and
 * tMax + tDelta (the same sum), its index frozen once it has ended */
#define GLOAD(G, o)                                                                            \
    __m256d tx##G = _mm256_loadu_pd(P[P_TX] + q + o), ty##G = _mm256_loadu_pd(P[P_TY] + q + o), \
            tz##G = _mm256_loadu_pd(P[P_TZ] + q + o), dx##G = _mm256_loadu_pd(P[P_DX] + q + o), \
            dy##G = _mm256_loadu_pd(P[P_DY] + q + o), dz##G = _mm256_loadu_pd(P[P_DZ] + q + o), \
            fl##G = _mm256_loadu_pd(P[P_FL] + q + o);                                          \
    __m256i ex##G = _mm256_loadu_si256((const __m256i *)(EX + q + o)),                         \
            sx##G = _mm256_loadu_si256((const __m256i *)(SX + q + o)),                         \
            sy##G = _mm256_loadu_si256((const __m256i *)(SY + q + o)),                         \
            sz##G = _mm256_loadu_si256((const __m256i *)(SZ + q + o)), ix##G = o4,             \
            done##G = _mm256_castpd_si256(_mm256_cmp_pd(fl##G, zero, _CMP_LT_OQ));
#define GSTEP(G)                                                                                \
    {                                                                                           \
        __m256d mx = _mm256_and_pd(_mm256_cmp_pd(tx##G, ty##G, _CMP_LT_OQ),                    \
                                   _mm256_cmp_pd(tx##G, tz##G, _CMP_LT_OQ));                   \
        __m256d my = _mm256_andnot_pd(mx, _mm256_cmp_pd(ty##G, tz##G, _CMP_LT_OQ));            \
        __m256d mz = _mm256_andnot_pd(_mm256_or_pd(mx, my), ones);                             \
        tx##G = _mm256_blendv_pd(tx##G, _mm256_add_pd(tx##G, dx##G), mx);                      \
        ty##G = _mm256_blendv_pd(ty##G, _mm256_add_pd(ty##G, dy##G), my);                      \
        tz##G = _mm256_blendv_pd(tz##G, _mm256_add_pd(tz##G, dz##G), mz);                      \
        __m256d inc = _mm256_blendv_pd(_mm256_castsi256_pd(sz##G), _mm256_castsi256_pd(sy##G), \
                                       my);                                                    \
        inc = _mm256_blendv_pd(inc, _mm256_castsi256_pd(sx##G), mx);                           \
        ix##G = _mm256_add_epi64(ix##G, _mm256_andnot_si256(done##G, _mm256_castpd_si256(inc))); \
        __m256d dist = _mm256_min_pd(_mm256_min_pd(ty##G, tz##G), tx##G);                      \
        done##G = _mm256_or_si256(_mm256_cmpeq_epi64(ix##G, ex##G),                            \
                                  _mm256_castpd_si256(_mm256_cmp_pd(dist, fl##G, _CMP_GT_OQ)));  \
        _mm256_store_si256((__m256i *)wv, _mm256_srli_epi64(ix##G, 6));                        \
        _mm256_store_si256((__m256i *)bv, _mm256_sllv_epi64(_mm256_andnot_si256(done##G, one),  \
                                                            _mm256_and_si256(ix##G, m63)));     \
        bm[wv[0]] |= bv[0];                                                                     \
        bm[wv[1]] |= bv[1];                                                                     \
        bm[wv[2]] |= bv[2];                                                                     \
        bm[wv[3]] |= bv[3];                                                                     \
    }
__attribute__((target("avx2"))) static void trace_avx2(uint64_t *w, int64_t n, int64_t oidx,
                                                       uint64_t *bm) {
    const double *P[P_N];
    for (int a = 0; a < P_N; a++) P[a] = (const double *)(w + WIN_HEAD + (int64_t)a * PSTRIDE);
    const int64_t *EX = (const int64_t *)P[P_EX], *SX = (const int64_t *)P[P_SX],
                  *SY = (const int64_t *)P[P_SY], *SZ = (const int64_t *)P[P_SZ];
    int64_t wv[4] __attribute__((aligned(32))), bv[4] __attribute__((aligned(32)));
    const __m256i one = _mm256_set1_epi64x(1), m63 = _mm256_set1_epi64x(63),
                  o4 = _mm256_set1_epi64x(oidx);
    const __m256d zero = _mm256_setzero_pd(), ones = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (int64_t q = 0; q < n; q += 8) {
        GLOAD(A, 0)
        GLOAD(B, 4)
        for (;;) {
            GSTEP(A)
            GSTEP(B)
            if (_mm256_movemask_pd(_mm256_castsi256_pd(_mm256_and_si256(doneA, doneB))) == 15)
                break;
        }
    }
}
#endif

static void trace_pool(uint64_t *w, int64_t n, int64_t oidx, uint64_t *bm) {
#ifdef HAVE_AVX2_PATH
    if (use_simd) {
        trace_avx2(w, n, oidx, bm);
        return;
    }
#endif
    trace_scalar(w, n, oidx, bm);
}

/* Every ray of the scan (points from index 0) into the window: the same rays ray() would
 * trace (past the min range, clipped at the max range, an end inside the keys and not in the
 * origin voxel), the same counts. 0, or -1 for an end outside the window (never: win_geom). */
static int win_trace(uint64_t *w, const WinGeom *g, const float *pts, Py_ssize_t n, float ox,
                      float oy, float oz, const int64_t *ok, double res, double inv_res,
                      double maxrange, double minrange, int64_t *counts) {
    uint64_t *bm = w + WIN_FIXED;
    double *PX = (double *)(w + WIN_HEAD + (int64_t)P_PX * PSTRIDE),
           *PY = (double *)(w + WIN_HEAD + (int64_t)P_PY * PSTRIDE),
           *PZ = (double *)(w + WIN_HEAD + (int64_t)P_PZ * PSTRIDE);
    int64_t *EI = (int64_t *)(w + WIN_HEAD + (int64_t)P_EI * PSTRIDE),
            *EST = (int64_t *)(w + WIN_HEAD + (int64_t)P_EST * PSTRIDE);
    const int64_t oidx = win_index(g, ok[0], ok[1], ok[2]);
    int64_t lo[3] = {ok[0], ok[1], ok[2]}, hi[3] = {ok[0], ok[1], ok[2]};
    int64_t np = 0, any = 0;
    for (Py_ssize_t i = 0; i <= n; i++) {
        if (i < n) {
            float e[3];
            int clipped = ray_end(pts, i, ox, oy, oz, maxrange, minrange, e);
            if (clipped < 0) {
                counts[3] += 1;
                continue;
            }
            counts[1] += 1;
            counts[2] += clipped;
            const float px = e[0], py = e[1], pz = e[2];
            const int64_t ek[3] = {key_of(px, inv_res), key_of(py, inv_res), key_of(pz, inv_res)};
            if (!(in_range(ek[0]) && in_range(ek[1]) && in_range(ek[2]))) continue;
            if (ek[0] == ok[0] && ek[1] == ok[1] && ek[2] == ok[2]) continue;
            if (ek[0] < g->wx0 + 2 || ek[0] >= g->wx0 + g->nx - 2 || ek[1] < g->wy0 + 2 ||
                ek[1] >= g->wy0 + g->ny - 2 || ek[2] < g->wz0 + 2 || ek[2] >= g->wz0 + g->nz - 2)
                return -1;
            for (int a = 0; a < 3; a++) {
                lo[a] = ek[a] < lo[a] ? ek[a] : lo[a];
                hi[a] = ek[a] > hi[a] ? ek[a] : hi[a];
            }
            PX[np] = (double)px;
            PY[np] = (double)py;
            PZ[np] = (double)pz;
            EI[np] = win_index(g, ek[0], ek[1], ek[2]);
            EST[np] = llabs(ek[0] - ok[0]) + llabs(ek[1] - ok[1]) + llabs(ek[2] - ok[2]);
            np++;
            any = 1;
            if (np < POOL) continue;
        }
        if (np == 0) continue;
        pool_setup(w, np, ox, oy, oz, ok, res, g);
        trace_pool(w, (np + 7) & ~(int64_t)7, oidx, bm);
        np = 0;
    }
    if (any) bm[oidx >> 6] |= (uint64_t)1 << (oidx & 63); /* ray() marks the origin voxel */
    /* the rows the transfer reads: every marked voxel is within a key of the segment from the
     * origin to an end */
    int64_t lim[3][2] = {{g->wx0, g->wx0 + g->nx - 1}, {g->wy0, g->wy0 + g->ny - 1},
                         {g->wz0, g->wz0 + g->nz - 1}};
    for (int a = 0; a < 3; a++) {
        lo[a] = lo[a] - 2 < lim[a][0] ? lim[a][0] : lo[a] - 2;
        hi[a] = hi[a] + 2 > lim[a][1] ? lim[a][1] : hi[a] + 2;
    }
    w[H_XLO] = (uint64_t)lo[0];
    w[H_XHI] = (uint64_t)hi[0];
    w[H_YLO] = (uint64_t)lo[1];
    w[H_YHI] = (uint64_t)hi[1];
    w[H_ZLO] = (uint64_t)lo[2];
    w[H_ZHI] = (uint64_t)hi[2];
    return 0;
}

/* The window's marks into the blocks' pending masks, rows from *row on (a row's words are
 * cleared once moved); DONE, NEED_SPACE (with *row where to go on) or CORRUPT. */
static int win_transfer(uint64_t *w, const WinGeom *g, Map *m, int64_t cap, int64_t hcap,
                        int64_t part, int64_t *row) {
    uint64_t *bm = w + WIN_FIXED;
    int64_t *rowblk = (int64_t *)(w + WIN_HEAD + (int64_t)P_N * PSTRIDE + NBUCKET + POOL);
    const int64_t xlo = (int64_t)w[H_XLO], xhi = (int64_t)w[H_XHI], ylo = (int64_t)w[H_YLO],
                  yhi = (int64_t)w[H_YHI], zlo = (int64_t)w[H_ZLO], zhi = (int64_t)w[H_ZHI];
    const int64_t wpr = g->nx / 64; /* words per row */
    const int64_t w0 = (xlo - g->wx0) / 64, w1 = (xhi - g->wx0) / 64;
    const int64_t nyr = yhi - ylo + 1, nrows = nyr * (zhi - zlo + 1);
    int64_t cur_by = -1, cur_bz = -1;
    for (int64_t r = *row; r < nrows; r++) {
        int64_t ky = ylo + r % nyr, kz = zlo + r / nyr;
        if ((ky >> 4) != cur_by || (kz >> 4) != cur_bz) {
            cur_by = ky >> 4;
            cur_bz = kz >> 4;
            for (int64_t j = 0; j < g->nx / 16; j++) rowblk[j] = -1;
        }
        uint64_t *words = bm + wpr * ((ky - g->wy0) + g->ny * (kz - g->wz0));
        const int prow = (int)((ky & 15) | ((kz & 15) << 4)); /* the row in the block's mask */
        for (int64_t wi = w0; wi <= w1; wi++) {
            uint64_t x = words[wi];
            if (!x) continue;
            for (int c = 0; c < 4; c++) {
                uint64_t piece = (x >> (16 * c)) & 0xFFFF;
                if (!piece) continue;
                int64_t j = wi * 4 + c; /* 16-voxel piece of the row: its block along x */
                int64_t bx = (g->wx0 >> 4) + j;
                if (!owned(bx, cur_by, cur_bz, part)) continue;
                int64_t b = rowblk[j];
                if (b < 0) {
                    if (m->nb[0] + 1 > cap || 2 * (m->nb[0] + 1) > hcap) {
                        *row = r;
                        return NEED_SPACE;
                    }
                    b = block_of(m, bx, cur_by, cur_bz);
                    if (b < 0) return CORRUPT;
                    rowblk[j] = b;
                }
                m->bits[b * BITS_ROW + WORDS + (prow >> 2)] |=
                    (int64_t)(piece << (16 * (prow & 3)));
            }
            words[wi] = 0;
        }
    }
    *row = nrows;
    return DONE;
}

static PyObject *integrate_scan(PyObject *self, PyObject *args) {
    PyObject *o[11];
    o[10] = NULL;
    double res, maxrange, minrange, hit_d, miss_d, cmin_d, cmax_d;
    long long scan, part;
    if (!PyArg_ParseTuple(args, "OOdddddddLLOOOOOOOO|O", &o[0], &o[1], &res, &maxrange, &minrange,
                          &hit_d, &miss_d, &cmin_d, &cmax_d, &scan, &part, &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    /* a resolution whose keys the block-space bound (need) holds for */
    if (!(res > 0.0 && isfinite(1.0 / res) && !isnan(maxrange) && !isnan(minrange)) || part < -1 ||
        part > 1) {
        PyErr_SetString(PyExc_ValueError,
                        "integrate_scan: res must be > 0, ranges numbers, part -1, 0 or 1");
        return NULL;
    }
    Buf b[11];
    memset(b, 0, sizeof(b));
    if ((o[10] != NULL && o[10] != Py_None && get(o[10], &b[10], "win", 'Q', 1, 0, 0, 1)) ||
        get(o[0], &b[0], "points", 'f', 2, 3, 0, 0) || get(o[1], &b[1], "origin", 'f', 1, 0, 0, 0) ||
        get(o[2], &b[2], "resume", 'q', 1, 0, 0, 1) || get(o[3], &b[3], "htab", 'i', 1, 0, 0, 1) ||
        get(o[4], &b[4], "bkeys", 'q', 1, 0, 0, 1) ||
        get(o[5], &b[5], "lo", 'f', 2, BLOCK_VOXELS, 0, 1) ||
        get(o[6], &b[6], "bits", 'q', 2, BITS_ROW, 0, 1) || get(o[7], &b[7], "tags", 'q', 1, 0, 0, 1) ||
        get(o[8], &b[8], "nb", 'q', 1, 0, 0, 1) || get(o[9], &b[9], "counts", 'q', 1, 0, 0, 1)) {
        release(b, 11);
        return NULL;
    }
    Py_ssize_t cap = rows(&b[5]);
    Py_ssize_t hcap = rows(&b[3]);
    if (rows(&b[1]) != 3 || rows(&b[2]) != 3 || rows(&b[8]) < 1 || rows(&b[9]) != 4 ||
        rows(&b[6]) != cap || rows(&b[7]) != cap || rows(&b[4]) != cap || hcap < 1 ||
        (hcap & (hcap - 1)) != 0 || cap < 1 || ((int64_t *)b[8].v.buf)[0] < 0 ||
        ((int64_t *)b[8].v.buf)[0] > cap) {
        release(b, 11);
        PyErr_SetString(PyExc_ValueError, "integrate_scan: inconsistent store arrays");
        return NULL;
    }
    {
        const int64_t *r = (const int64_t *)b[2].v.buf;
        if (r[0] < 0 || r[0] > 3 || r[1] < 0 || (r[0] != 3 && r[1] > rows(&b[0]))) {
            release(b, 11);
            PyErr_SetString(PyExc_ValueError, "integrate_scan: resume is out of range");
            return NULL;
        }
    }
    const float *pts = (const float *)b[0].v.buf;
    const float *origin = (const float *)b[1].v.buf;
    int64_t *resume = (int64_t *)b[2].v.buf;
    int64_t *counts = (int64_t *)b[9].v.buf;
    Py_ssize_t n = rows(&b[0]);
    Map m = {(int32_t *)b[3].v.buf, (int64_t)hcap - 1, (int64_t *)b[4].v.buf, (float *)b[5].v.buf,
             (int64_t *)b[6].v.buf, (int64_t *)b[7].v.buf, (int64_t *)b[8].v.buf, (int64_t)scan};
    float hit = (float)hit_d, miss = (float)miss_d, cmin = (float)cmin_d, cmax = (float)cmax_d;
    int status = DONE;
    Py_BEGIN_ALLOW_THREADS;
    double inv_res = 1.0 / res;
    float ox = origin[0], oy = origin[1], oz = origin[2];
    if (resume[0] == 2) goto out;
    if (resume[0] == 0) {
        for (Py_ssize_t i = resume[1]; i < n; i++) {
            float px = pts[3 * i], py = pts[3 * i + 1], pz = pts[3 * i + 2];
            double nrm = sqrt((double)norm_of(px - ox, py - oy, pz - oz));
            if (nrm < minrange) continue;
            if (maxrange >= 0.0 && nrm > maxrange) continue;
            int64_t kx = key_of(px, inv_res), ky = key_of(py, inv_res), kz = key_of(pz, inv_res);
            if (!(in_range(kx) && in_range(ky) && in_range(kz))) continue;
            if (!owned(kx >> 4, ky >> 4, kz >> 4, part)) continue;
            if (m.nb[0] + 1 > cap || 2 * (m.nb[0] + 1) > hcap) {
                resume[1] = i;
                resume[2] = 1;
                status = NEED_SPACE;
                goto out;
            }
            int64_t blk = block_of(&m, kx >> 4, ky >> 4, kz >> 4);
            if (blk < 0) {
                status = CORRUPT;
                goto out;
            }
            update_now(&m, blk, local_of(kx, ky, kz), hit, cmin, cmax);
            counts[0] += 1;
        }
        resume[0] = 1;
        resume[1] = 0;
    }
    const int64_t okeys[3] = {key_of(ox, inv_res), key_of(oy, inv_res), key_of(oz, inv_res)};
    WinGeom g;
    int winok = b[10].held && win_geom(okeys, maxrange, inv_res, &g);
    if (resume[0] == 3 && !winok) { /* a transfer to finish, and no window: not our resume */
        status = BAD_RESUME;
        goto out;
    }
    if (winok && rows(&b[10]) < g.words) {
        resume[2] = g.words;
        status = NEED_WINDOW;
        goto out;
    }
    if (winok) {
        uint64_t *w = (uint64_t *)b[10].v.buf;
        if (resume[0] == 1) {
            if (w[H_DIRTY]) /* a scan left unfinished (an error, an interrupt): start clean,
                             * the whole buffer (that scan's window may have been larger) */
                memset(w + WIN_FIXED, 0, (size_t)(rows(&b[10]) - WIN_FIXED) * sizeof(uint64_t));
            w[H_DIRTY] = 1;
            if (win_trace(w, &g, pts, n, ox, oy, oz, okeys, res, inv_res, maxrange, minrange,
                          counts) < 0) {
                status = OUTSIDE;
                goto out;
            }
            resume[0] = 3;
            resume[1] = 0;
        }
        int64_t row = resume[1];
        int st = win_transfer(w, &g, &m, cap, hcap, part, &row);
        resume[1] = row;
        if (st != DONE) {
            resume[2] = 64;
            status = st;
            goto out;
        }
        w[H_DIRTY] = 0;
    } else {
        for (Py_ssize_t i = resume[1]; i < n; i++) {
            float e[3];
            int clipped = ray_end(pts, i, ox, oy, oz, maxrange, minrange, e);
            if (clipped < 0) {
                counts[3] += 1;
                continue;
            }
            const float px = e[0], py = e[1], pz = e[2];
            const int64_t ekeys[3] = {key_of(px, inv_res), key_of(py, inv_res),
                                      key_of(pz, inv_res)};
            int64_t need = blocks_needed(okeys, ekeys);
            if (m.nb[0] + need > cap || 2 * (m.nb[0] + need) > hcap) {
                resume[1] = i;
                resume[2] = need;
                status = NEED_SPACE;
                goto out;
            }
            /* need 0: an end outside the keys, a ray that marks nothing */
            if (need > 0 && ray(&m, okeys, ekeys, ox, oy, oz, px, py, pz, res, part) < 0) {
                status = CORRUPT;
                goto out;
            }
            counts[1] += 1;
            counts[2] += clipped;
        }
    }
    apply_pending(&m, miss, cmin, cmax, use_simd);
    resume[0] = 2;
    resume[1] = 0;
out:
    Py_END_ALLOW_THREADS;
    release(b, 11);
    if (status == CORRUPT) {
        PyErr_SetString(PyExc_ValueError, "integrate_scan: the hash table names blocks beyond nb"
                                          " or has no empty slot");
        return NULL;
    }
    if (status == BAD_RESUME) {
        PyErr_SetString(PyExc_ValueError, "integrate_scan: resume is out of range");
        return NULL;
    }
    if (status == OUTSIDE) { /* never: the window holds every ray (see win_geom) */
        PyErr_SetString(PyExc_RuntimeError, "integrate_scan: a ray ends outside its scan window");
        return NULL;
    }
    return PyLong_FromLong(status);
}

/* rehash(htab, bkeys, nb): fill the empty table htab (all -1) with blocks 0..nb-1. */
static PyObject *rehash(PyObject *self, PyObject *args) {
    PyObject *ho, *ko;
    long long nb;
    if (!PyArg_ParseTuple(args, "OOL", &ho, &ko, &nb)) return NULL;
    Buf b[2];
    memset(b, 0, sizeof(b));
    if (get(ho, &b[0], "htab", 'i', 1, 0, 0, 1) || get(ko, &b[1], "bkeys", 'q', 1, 0, 0, 0)) {
        release(b, 2);
        return NULL;
    }
    Py_ssize_t hcap = rows(&b[0]);
    if (nb < 0 || nb > rows(&b[1]) || nb >= hcap || (hcap & (hcap - 1)) != 0) {
        release(b, 2);
        PyErr_SetString(PyExc_ValueError, "rehash: inconsistent arrays");
        return NULL;
    }
    int32_t *htab = (int32_t *)b[0].v.buf;
    const int64_t *bkeys = (const int64_t *)b[1].v.buf;
    int64_t mask = (int64_t)hcap - 1;
    for (Py_ssize_t i = 0; i < hcap; i++) { /* an empty table: every block finds a slot */
        if (htab[i] >= 0) {
            release(b, 2);
            PyErr_SetString(PyExc_ValueError, "rehash: htab must be empty (all -1)");
            return NULL;
        }
    }
    for (long long i = 0; i < nb; i++) {
        int64_t h = hash_of(bkeys[i], mask);
        while (htab[h] >= 0) h = (h + 1) & mask;
        htab[h] = (int32_t)i;
    }
    release(b, 2);
    Py_RETURN_NONE;
}

/* lookup(keys, htab, bkeys, lo, out): log-odds out (N,) float32 of unsigned keys (N, 3)
 * int64, NaN where unknown. */
static PyObject *lookup(PyObject *self, PyObject *args) {
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "OOOOO", &o[0], &o[1], &o[2], &o[3], &o[4])) return NULL;
    Buf b[5];
    memset(b, 0, sizeof(b));
    if (get(o[0], &b[0], "keys", 'q', 2, 3, 0, 0) || get(o[1], &b[1], "htab", 'i', 1, 0, 0, 0) ||
        get(o[2], &b[2], "bkeys", 'q', 1, 0, 0, 0) ||
        get(o[3], &b[3], "lo", 'f', 2, BLOCK_VOXELS, 0, 0) ||
        get(o[4], &b[4], "out", 'f', 1, 0, 0, 1)) {
        release(b, 5);
        return NULL;
    }
    Py_ssize_t n = rows(&b[0]), hcap = rows(&b[1]);
    if (rows(&b[4]) != n || hcap < 1 || (hcap & (hcap - 1)) != 0 || rows(&b[2]) != rows(&b[3])) {
        release(b, 5);
        PyErr_SetString(PyExc_ValueError, "lookup: inconsistent arrays");
        return NULL;
    }
    const int64_t *keys = (const int64_t *)b[0].v.buf;
    const int32_t *htab = (const int32_t *)b[1].v.buf;
    const int64_t *bkeys = (const int64_t *)b[2].v.buf;
    const float *lo = (const float *)b[3].v.buf;
    float *out = (float *)b[4].v.buf;
    int64_t mask = (int64_t)hcap - 1, nbk = rows(&b[2]);
    Py_BEGIN_ALLOW_THREADS;
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t kx = keys[3 * i], ky = keys[3 * i + 1], kz = keys[3 * i + 2];
        out[i] = NAN;
        if (!(in_range(kx) && in_range(ky) && in_range(kz))) continue;
        int64_t packed = (kx >> 4) | ((ky >> 4) << 12) | ((kz >> 4) << 24);
        int64_t h = hash_of(packed, mask);
        for (int64_t probes = 0; probes <= mask; probes++) { /* a full table: unknown */
            int64_t idx = htab[h];
            if (idx < 0 || idx >= nbk) break; /* empty, or a table of other arrays */
            if (bkeys[idx] == packed) {
                out[i] = lo[idx * BLOCK_VOXELS + local_of(kx, ky, kz)];
                break;
            }
            h = (h + 1) & mask;
        }
    }
    Py_END_ALLOW_THREADS;
    release(b, 5);
    Py_RETURN_NONE;
}

/* count_known(lo, nb, out): known (non-NaN) voxels of blocks 0..nb-1 into out (nb,) int64. */
static PyObject *count_known(PyObject *self, PyObject *args) {
    PyObject *lo_o, *out_o;
    long long nb;
    if (!PyArg_ParseTuple(args, "OLO", &lo_o, &nb, &out_o)) return NULL;
    Buf b[2];
    memset(b, 0, sizeof(b));
    if (get(lo_o, &b[0], "lo", 'f', 2, BLOCK_VOXELS, 0, 0) ||
        get(out_o, &b[1], "out", 'q', 1, 0, 0, 1)) {
        release(b, 2);
        return NULL;
    }
    if (nb < 0 || nb > rows(&b[0]) || rows(&b[1]) != nb) {
        release(b, 2);
        PyErr_SetString(PyExc_ValueError, "count_known: inconsistent arrays");
        return NULL;
    }
    const float *lo = (const float *)b[0].v.buf;
    int64_t *out = (int64_t *)b[1].v.buf;
    for (long long i = 0; i < nb; i++) {
        const float *row = lo + i * BLOCK_VOXELS;
        int64_t c = 0;
        for (int j = 0; j < BLOCK_VOXELS; j++) c += (row[j] == row[j]);
        out[i] = c;
    }
    release(b, 2);
    Py_RETURN_NONE;
}

/* export_known(lo, bkeys, order, starts, keys_out, vals_out): the known voxels of blocks order
 * (block order[i] from row starts[i]) as signed keys (K, 3) int32 and log-odds (K,) float32,
 * voxels in local (z, y, x) order. */
static PyObject *export_known(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf b[6];
    memset(b, 0, sizeof(b));
    if (get(o[0], &b[0], "lo", 'f', 2, BLOCK_VOXELS, 0, 0) ||
        get(o[1], &b[1], "bkeys", 'q', 1, 0, 0, 0) || get(o[2], &b[2], "order", 'q', 1, 0, 0, 0) ||
        get(o[3], &b[3], "starts", 'q', 1, 0, 0, 0) ||
        get(o[4], &b[4], "keys_out", 'i', 2, 3, 0, 1) || get(o[5], &b[5], "vals_out", 'f', 1, 0, 0, 1)) {
        release(b, 6);
        return NULL;
    }
    Py_ssize_t n = rows(&b[2]), cap = rows(&b[0]), kout = rows(&b[5]);
    if (rows(&b[3]) != n || rows(&b[1]) != cap || rows(&b[4]) != kout) {
        release(b, 6);
        PyErr_SetString(PyExc_ValueError, "export_known: inconsistent arrays");
        return NULL;
    }
    const float *lo = (const float *)b[0].v.buf;
    const int64_t *bkeys = (const int64_t *)b[1].v.buf;
    const int64_t *order = (const int64_t *)b[2].v.buf;
    const int64_t *starts = (const int64_t *)b[3].v.buf;
    int32_t *keys = (int32_t *)b[4].v.buf;
    float *vals = (float *)b[5].v.buf;
    int bad = 0;
    for (Py_ssize_t i = 0; i < n && !bad; i++) {
        int64_t blk = order[i];
        if (blk < 0 || blk >= cap) {
            bad = 1;
            break;
        }
        int64_t pk = bkeys[blk];
        int32_t x0 = (int32_t)((pk & 0xFFF) * 16 - TREE_MAX);
        int32_t y0 = (int32_t)(((pk >> 12) & 0xFFF) * 16 - TREE_MAX);
        int32_t z0 = (int32_t)((pk >> 24) * 16 - TREE_MAX);
        int64_t r = starts[i];
        const float *row = lo + blk * BLOCK_VOXELS;
        for (int j = 0; j < BLOCK_VOXELS; j++) {
            float v = row[j];
            if (v != v) continue;
            if (r < 0 || r >= kout) {
                bad = 1;
                break;
            }
            keys[3 * r] = x0 + (j & 15);
            keys[3 * r + 1] = y0 + ((j >> 4) & 15);
            keys[3 * r + 2] = z0 + (j >> 8);
            vals[r] = v;
            r++;
        }
    }
    release(b, 6);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "export_known: rows out of range");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* -- OctoMap .bt / .ot bodies (_io_kernels.py: the same pre-order walk) -------------------- */
#define TREE_DEPTH 16
#define STACK_ROWS (TREE_DEPTH * 8 + 8)

typedef struct {
    int64_t k[3], d;
} Node;

/* Parse outputs: keys (L, 3) int64, depth (L,) int8, and code (L,) int8 or value (L,) float32. */
static int parse_args(PyObject *od, PyObject *ok, PyObject *odp, PyObject *ov, char vkind, Buf *b) {
    if (get(od, &b[0], "data", 'B', 1, 0, 0, 0) < 0 || get(ok, &b[1], "keys", 'q', 2, 3, 0, 1) < 0 ||
        get(odp, &b[2], "depth", 'b', 1, 0, 0, 1) < 0 || get(ov, &b[3], "values", vkind, 1, 0, 0, 1) < 0)
        return -1;
    if (rows(&b[1]) != rows(&b[2]) || rows(&b[2]) != rows(&b[3])) {
        PyErr_SetString(PyExc_ValueError, "keys, depth and values must have the same length");
        return -1;
    }
    return 0;
}

/* parse_bt(data, keys, depth, code) -> (status, leaves, inner): 0 done, -1 truncated, -2 a
 * voxel-level node with children, -3 more leaves than the arrays hold. */
static PyObject *parse_bt(PyObject *self, PyObject *args) {
    PyObject *od, *ok, *odp, *oc;
    if (!PyArg_ParseTuple(args, "OOOO", &od, &ok, &odp, &oc)) return NULL;
    Buf b[4] = {{0}};
    if (parse_args(od, ok, odp, oc, 'b', b) < 0) return release(b, 4), NULL;
    const uint8_t *data = b[0].v.buf;
    int64_t n = b[0].v.len, cap = rows(&b[2]), *keys = b[1].v.buf;
    int8_t *depth = b[2].v.buf, *code = b[3].v.buf;
    int64_t pos = 0, nl = 0, inner = 0, status = 0;
    Node stack[STACK_ROWS];
    int sp = 1;
    memset(&stack[0], 0, sizeof(Node));
    Py_BEGIN_ALLOW_THREADS
    while (sp > 0 && status == 0) {
        Node nd = stack[--sp];
        if (pos + 2 > n) { status = -1; break; }
        int64_t word = (int64_t)data[pos] | ((int64_t)data[pos + 1] << 8);
        pos += 2;
        inner += 1;
        int64_t bit = (int64_t)1 << (TREE_DEPTH - 1 - nd.d);
        for (int i = 7; i >= 0; i--) { /* inner children pushed in reverse: child 0 read first */
            if (((word >> (2 * i)) & 3) != 3) continue;
            if (nd.d + 1 >= TREE_DEPTH) { status = -2; break; }
            stack[sp++] = (Node){{nd.k[0] + (i & 1) * bit, nd.k[1] + ((i >> 1) & 1) * bit,
                                  nd.k[2] + ((i >> 2) & 1) * bit}, nd.d + 1};
        }
        for (int i = 0; i < 8 && status == 0; i++) {
            int64_t c = (word >> (2 * i)) & 3;
            if (c != 1 && c != 2) continue;
            if (nl >= cap) { status = -3; break; }
            keys[3 * nl] = nd.k[0] + (i & 1) * bit;
            keys[3 * nl + 1] = nd.k[1] + ((i >> 1) & 1) * bit;
            keys[3 * nl + 2] = nd.k[2] + ((i >> 2) & 1) * bit;
            depth[nl] = (int8_t)(nd.d + 1);
            code[nl] = (int8_t)c;
            nl += 1;
        }
    }
    Py_END_ALLOW_THREADS
    release(b, 4);
    return Py_BuildValue("LLL", (long long)status, (long long)nl, (long long)inner);
}

/* parse_ot(data, extra, keys, depth, value) -> (status, leaves, inner), as parse_bt; records
 * are float32 log-odds, `extra` bytes, a child mask. */
static PyObject *parse_ot(PyObject *self, PyObject *args) {
    PyObject *od, *ok, *odp, *ov;
    Py_ssize_t extra;
    if (!PyArg_ParseTuple(args, "OnOOO", &od, &extra, &ok, &odp, &ov)) return NULL;
    if (extra < 0 || extra > (1 << 20)) { /* OcTree node records carry a few bytes */
        PyErr_SetString(PyExc_ValueError, "extra must be between 0 and 2**20 bytes");
        return NULL;
    }
    Buf b[4] = {{0}};
    if (parse_args(od, ok, odp, ov, 'f', b) < 0) return release(b, 4), NULL;
    const uint8_t *data = b[0].v.buf;
    int64_t n = b[0].v.len, cap = rows(&b[2]), *keys = b[1].v.buf, rec = 4 + extra + 1;
    int8_t *depth = b[2].v.buf;
    float *value = b[3].v.buf;
    int64_t pos = 0, nl = 0, inner = 0, status = 0;
    Node stack[STACK_ROWS];
    int sp = 1;
    memset(&stack[0], 0, sizeof(Node));
    Py_BEGIN_ALLOW_THREADS
    while (sp > 0) {
        Node nd = stack[--sp];
        if (pos + rec > n) { status = -1; break; }
        float v;
        memcpy(&v, data + pos, 4);
        uint8_t mask = data[pos + 4 + extra];
        pos += rec;
        if (mask == 0) {
            if (nd.d == 0) continue;
            if (nl >= cap) { status = -3; break; }
            keys[3 * nl] = nd.k[0];
            keys[3 * nl + 1] = nd.k[1];
            keys[3 * nl + 2] = nd.k[2];
            depth[nl] = (int8_t)nd.d;
            value[nl] = v;
            nl += 1;
            continue;
        }
        if (nd.d >= TREE_DEPTH) { status = -2; break; }
        inner += 1;
        int64_t bit = (int64_t)1 << (TREE_DEPTH - 1 - nd.d);
        for (int i = 7; i >= 0; i--)
            if (mask & (1 << i))
                stack[sp++] = (Node){{nd.k[0] + (i & 1) * bit, nd.k[1] + ((i >> 1) & 1) * bit,
                                      nd.k[2] + ((i >> 2) & 1) * bit}, nd.d + 1};
    }
    Py_END_ALLOW_THREADS
    release(b, 4);
    return Py_BuildValue("LLL", (long long)status, (long long)nl, (long long)inner);
}

/* paths(window=-1, simd=-1) -> (window, simd, simd_available): which ways integrate_scan
 * traces rays (a value >= 0 sets it; simd only where the CPU has AVX2). For tests and the
 * benchmark, which compare the ways: every one gives the same map. */
static PyObject *paths(PyObject *self, PyObject *args) {
    int window = -1, simd = -1;
    if (!PyArg_ParseTuple(args, "|ii", &window, &simd)) return NULL;
    int avail = 0;
#ifdef HAVE_AVX2_PATH
    avail = __builtin_cpu_supports("avx2") ? 1 : 0;
#endif
    if (window >= 0) use_window = window ? 1 : 0;
    if (simd >= 0) use_simd = (simd && avail) ? 1 : 0;
    return Py_BuildValue("iii", use_window, use_simd, avail);
}

static PyMethodDef methods[] = {
    {"paths", paths, METH_VARARGS, "paths(window=-1, simd=-1) -> (window, simd, simd_available)"},
    {"integrate_scan", integrate_scan, METH_VARARGS,
     "integrate_scan(points, origin, res, maxrange, minrange, hit, miss, cmin, cmax, scan, part,"
     " resume, htab, bkeys, lo, bits, tags, nb, counts[, win]) -> status (0 done, 1 need space,"
     " 3 need a window of resume[2] words)"},
    {"rehash", rehash, METH_VARARGS, "rehash(htab, bkeys, nb)"},
    {"lookup", lookup, METH_VARARGS, "lookup(keys, htab, bkeys, lo, out)"},
    {"count_known", count_known, METH_VARARGS, "count_known(lo, nb, out)"},
    {"parse_bt", parse_bt, METH_VARARGS,
     "parse_bt(data, keys, depth, code) -> (status, leaves, inner)"},
    {"parse_ot", parse_ot, METH_VARARGS,
     "parse_ot(data, extra, keys, depth, value) -> (status, leaves, inner)"},
    {"export_known", export_known, METH_VARARGS,
     "export_known(lo, bkeys, order, starts, keys_out, vals_out)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cgrid",
                                    "Occupancy-grid kernels in C (see _cgrid.c).", -1, methods};

PyMODINIT_FUNC PyInit__cgrid(void) {
#ifdef HAVE_AVX2_PATH
    __builtin_cpu_init();
    use_simd = __builtin_cpu_supports("avx2") ? 1 : 0;
#else
    use_simd = 0;
#endif
    PyObject *mod = PyModule_Create(&module);
    if (!mod) return NULL;
    if (PyModule_AddIntConstant(mod, "DONE", DONE) < 0 ||
        PyModule_AddIntConstant(mod, "NEED_SPACE", NEED_SPACE) < 0 ||
        PyModule_AddIntConstant(mod, "NEED_WINDOW", NEED_WINDOW) < 0 ||
        PyModule_AddIntConstant(mod, "BITS_ROW", BITS_ROW) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
