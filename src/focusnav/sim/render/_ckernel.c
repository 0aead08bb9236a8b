/* Pinhole ray casting of boxes and vertical cylinders, with footprint-filtered texturing.
 *
 * The C twin of _raycast.py (cast_pinhole + radiance_at + TextureAtlas.sample): the same
 * arithmetic per pixel, so the two agree to rounding. Speed: primitives are binned into
 * screen tiles; each image row is intersected first (each tile's primitives over the
 * tile's pixels, branch-free), then its hits' footprints, texture plans and fetches run as
 * separate loops so neighbouring pixels' latency chains overlap. Plain C99 (setup.py adds
 * -fno-math-errno -fno-trapping-math so that the branch-free loops vectorise; the IEEE
 * results are the same); buffers arrive through the buffer protocol (C-contiguous,
 * checked in Python).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define EPS 1e-9
#define NEAR 1e-4
#define MAX_ANISO 4
#define TILE 16 /* pixels per side of the screen tiles primitives are binned into */

typedef struct {
    const float *data;
    const int64_t *offset, *size, *nlev;
    const double *texel;
    int64_t maxl;
} Atlas;

/* 2**-l (exact), and the probe offsets ((j + 0.5) / n - 0.5) along the major axis for n
 * probes: tables filled once at import with the same double arithmetic */
static double INV_POW2[64];
static double PROBE_OFF[MAX_ANISO + 1][MAX_ANISO];

static void init_tables(void) {
    for (int l = 0; l < 64; l++) INV_POW2[l] = 1.0 / (double)((uint64_t)1 << l);
    for (int n = 1; n <= MAX_ANISO; n++)
        for (int j = 0; j < n; j++) PROBE_OFF[n][j] = (j + 0.5) / (double)n - 0.5;
}

/* floor() as an integer, exact for |x| < 2**53 (no libm call without SSE4.1). */
static inline int64_t ifloor(double x) {
    int64_t i = (int64_t)x;
    return i - (x < (double)i);
}

/* Index modulo n (n > 0): a bit mask for the power-of-two tiles, else the general rule. */
static inline int64_t wrap(int64_t i, int64_t n) {
    if ((n & (n - 1)) == 0) return i & (n - 1);
    return (i % n + n) % n;
}

#if defined(__GNUC__)
#define HOT_INLINE static inline __attribute__((always_inline))
#else
#define HOT_INLINE static inline
#endif

/* The kernels' entry points are also compiled for AVX2 and chosen at load time (GCC/clang
 * function multiversioning on x86-64 ELF): twice the vector width for the branch-free
 * loops. No FMA contraction (ISO C99 turns it off, and the AVX2 target has no FMA): the
 * same IEEE operations in the same order, so both versions give the same bits
 * (tests/sim/render/test_kernel_isa.py compares them). The helpers they call are always
 * inlined, so they are compiled for both. */
#if defined(__x86_64__) && defined(__ELF__) && defined(__has_attribute)
#if __has_attribute(target_clones) && !defined(FOCUSNAV_NO_CLONES)
#define HAVE_CLONES 1
#define CLONES __attribute__((target_clones("avx2", "default")))
#endif
#endif
#ifndef CLONES
#define CLONES
#endif

HOT_INLINE double bilinear(const Atlas *A, int64_t k, double u, double v, int64_t lev) {
    int64_t n = A->size[k * A->maxl + lev];
    int64_t base = A->offset[k * A->maxl + lev];
    double scale = INV_POW2[lev]; /* = ldexp(1, -lev), exactly */
    double x = u * scale - 0.5, y = v * scale - 0.5;
    int64_t x0 = ifloor(x), y0 = ifloor(y);
    double fx = x - (double)x0, fy = y - (double)y0;
    int64_t xi, yi, xj, yj;
    if ((n & (n - 1)) == 0) {
        int64_t mk = n - 1;
        xi = x0 & mk, yi = y0 & mk, xj = (x0 + 1) & mk, yj = (y0 + 1) & mk;
    } else {
        xi = wrap(x0, n), yi = wrap(y0, n);
        xj = wrap(xi + 1, n), yj = wrap(yi + 1, n);
    }
    const float *d = A->data + base;
    double v00 = d[yi * n + xi], v01 = d[yi * n + xj], v10 = d[yj * n + xi], v11 = d[yj * n + xj];
    double top = v00 + fx * (v01 - v00), bot = v10 + fx * (v11 - v10);
    return top + fy * (bot - top);
}

/* A footprint-filtered lookup, planned (probe count, mip levels, major axis) and then
 * fetched; the two halves run as separate loops over a row so that the latency chains of
 * neighbouring pixels overlap. */
typedef struct {
    double u, v, maj, ns, fl, ax, ay;
    int64_t l0, l1;
    int n, two;
} Probe;

/* (ax, ay) is the major axis, needed only for n > 1 probes: cos2 = cos(2 angle), and sin2
 * has the sign of sin(2 angle) (the angle is in (-pi/2, pi/2]). n = 0: a constant texture. */
static inline void plan(const Atlas *A, int64_t k, double s, double t, double fmaj, double fmin,
                        double cos2, double sin2, Probe *pr) {
    int64_t nl = A->nlev[k];
    if (nl == 1) {
        pr->n = 0;
        return;
    }
    double tx = A->texel[k];
    double u = s / tx, v = t / tx, maj = fmaj / tx, mnr = fmin / tx;
    if (mnr < 1e-6) mnr = 1e-6;
    double q = maj / mnr; /* ns = ceil(q) clamped to [1, MAX_ANISO] */
    double ns;
    if (q > MAX_ANISO)
        ns = MAX_ANISO;
    else {
        int c = (int)q;
        ns = c < q ? c + 1 : c;
        if (ns < 1) ns = 1;
    }
    int n = (int)ns;
    double width = maj / ns > mnr ? maj / ns : mnr;
    double lev = width > 1.0 ? log2(width) : 0.0;
    if (lev > nl - 1.0) lev = nl - 1.0;
    int64_t l0 = ifloor(lev);
    double fl = lev - (double)l0;
    int64_t l1 = l0 + 1 < nl - 1 ? l0 + 1 : nl - 1;
    pr->two = fl != 0.0 && l1 != l0; /* else a + fl (b - a) is exactly a */
    pr->ax = 1.0;
    pr->ay = 0.0;
    if (n > 1) {
        double c2 = cos2 > 1.0 ? 1.0 : (cos2 < -1.0 ? -1.0 : cos2);
        pr->ax = sqrt(0.5 * (1.0 + c2));
        pr->ay = copysign(sqrt(0.5 * (1.0 - c2)), sin2);
    }
    pr->u = u;
    pr->v = v;
    pr->maj = maj;
    pr->ns = ns;
    pr->fl = fl;
    pr->l0 = l0;
    pr->l1 = l1;
    pr->n = n;
}

static inline double fetch(const Atlas *A, int64_t k, const Probe *pr) {
    if (pr->n == 0) return A->data[A->offset[k * A->maxl]];
    double out = 0.0, ns = pr->ns;
    /* a / ns is a * (1 / ns) exactly when ns is a power of two */
    double inv = pr->n == 3 ? 0.0 : 1.0 / ns;
    const double *offs = PROBE_OFF[pr->n];
    for (int j = 0; j < pr->n; j++) {
        double off = offs[j] * pr->maj;
        double uu = pr->u + off * pr->ax, vv = pr->v + off * pr->ay;
        double a = bilinear(A, k, uu, vv, pr->l0);
        if (pr->two) {
            double b = bilinear(A, k, uu, vv, pr->l1);
            a = a + pr->fl * (b - a);
        }
        out += inv != 0.0 ? a * inv : a / ns;
    }
    return out;
}

/* fetch() for four pixels at once in AVX2 (one pixel per lane): the same double operations
 * in the same order, without FMA (separate multiplies and adds), so the same bits. The
 * probes run to the largest count of the four, each lane adding only its own; the second
 * mip level is fetched when any lane needs it and blended in where it does. Texel indices
 * are 32-bit and the tiles powers of two (fetch4_ok checks the atlas); coordinates beyond
 * 2**30 texels, or NaN, send the four pixels to fetch(). Returns 0 when it did not fetch. */
#ifdef HAVE_CLONES
#include <immintrin.h>
static int CPU_AVX2 = 0; /* set once at import; isa() reads it too */

__attribute__((target("avx2"))) static inline __m256d bilinear4(const float *data, __m256d u,
                                                                  __m256d v, __m256d scale,
                                                                  __m128i base, __m128i n,
                                                                  __m256d *bad) {
    const __m256d half = _mm256_set1_pd(0.5), lim = _mm256_set1_pd(1073741824.0);
    const __m256d absm = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    __m256d x = _mm256_sub_pd(_mm256_mul_pd(u, scale), half);
    __m256d y = _mm256_sub_pd(_mm256_mul_pd(v, scale), half);
    /* out of range: flagged (the masked indices below stay inside the tile regardless) */
    __m256d ox = _mm256_cmp_pd(_mm256_and_pd(x, absm), lim, _CMP_NLT_UQ);
    __m256d oy = _mm256_cmp_pd(_mm256_and_pd(y, absm), lim, _CMP_NLT_UQ);
    *bad = _mm256_or_pd(*bad, _mm256_or_pd(ox, oy));
    __m256d x0 = _mm256_floor_pd(x), y0 = _mm256_floor_pd(y);
    __m256d fx = _mm256_sub_pd(x, x0), fy = _mm256_sub_pd(y, y0);
    const __m128i one = _mm_set1_epi32(1);
    __m128i mk = _mm_sub_epi32(n, one);
    __m128i xi32 = _mm256_cvtpd_epi32(x0), yi32 = _mm256_cvtpd_epi32(y0);
    __m128i xi = _mm_and_si128(xi32, mk), xj = _mm_and_si128(_mm_add_epi32(xi32, one), mk);
    __m128i yi = _mm_add_epi32(base, _mm_mullo_epi32(_mm_and_si128(yi32, mk), n));
    __m128i yj32 = _mm_and_si128(_mm_add_epi32(yi32, one), mk);
    __m128i yj = _mm_add_epi32(base, _mm_mullo_epi32(yj32, n));
    int32_t i00[4], i01[4], i10[4], i11[4];
    _mm_storeu_si128((__m128i *)i00, _mm_add_epi32(yi, xi));
    _mm_storeu_si128((__m128i *)i10, _mm_add_epi32(yj, xi));
    __m256d v00, v01, v10, v11;
    if (_mm_movemask_epi8(_mm_cmpeq_epi32(xi, mk)) == 0) {
        /* no lane wraps in x: each row's two texels are adjacent, read as one pair */
#define PAIRS(ix, lo, hi)                                                                    \
    do {                                                                                     \
        __m128 qa = _mm_loadh_pi(_mm_loadl_pi(_mm_setzero_ps(), (const __m64 *)(data + ix[0])), \
                                 (const __m64 *)(data + ix[1]));                             \
        __m128 qb = _mm_loadh_pi(_mm_loadl_pi(_mm_setzero_ps(), (const __m64 *)(data + ix[2])), \
                                 (const __m64 *)(data + ix[3]));                             \
        lo = _mm256_cvtps_pd(_mm_shuffle_ps(qa, qb, _MM_SHUFFLE(2, 0, 2, 0)));               \
        hi = _mm256_cvtps_pd(_mm_shuffle_ps(qa, qb, _MM_SHUFFLE(3, 1, 3, 1)));               \
    } while (0)
        PAIRS(i00, v00, v01);
        PAIRS(i10, v10, v11);
#undef PAIRS
    } else {
        _mm_storeu_si128((__m128i *)i01, _mm_add_epi32(yi, xj));
        _mm_storeu_si128((__m128i *)i11, _mm_add_epi32(yj, xj));
#define LD4(ix) _mm256_cvtps_pd(_mm_setr_ps(data[ix[0]], data[ix[1]], data[ix[2]], data[ix[3]]))
        v00 = LD4(i00), v01 = LD4(i01), v10 = LD4(i10), v11 = LD4(i11);
#undef LD4
    }
    __m256d top = _mm256_add_pd(v00, _mm256_mul_pd(fx, _mm256_sub_pd(v01, v00)));
    __m256d bot = _mm256_add_pd(v10, _mm256_mul_pd(fx, _mm256_sub_pd(v11, v10)));
    return _mm256_add_pd(top, _mm256_mul_pd(fy, _mm256_sub_pd(bot, top)));
}

#define SET4(f) _mm256_set_pd(pr[3].f, pr[2].f, pr[1].f, pr[0].f)
__attribute__((target("avx2"))) static int fetch4(const Atlas *A, const int64_t *k,
                                                  const Probe *pr, double *out) {
    int maxn = 0, anytwo = 0, anyconst = 0;
    for (int l = 0; l < 4; l++) {
        if (pr[l].n > maxn) maxn = pr[l].n;
        anytwo |= pr[l].two;
        anyconst |= pr[l].n == 0;
    }
    if (anyconst) return 0; /* a constant texture among them: fetch() */
    int64_t r[4] = {k[0] * A->maxl, k[1] * A->maxl, k[2] * A->maxl, k[3] * A->maxl};
    const __m256d zero = _mm256_setzero_pd();
    __m256d vu = SET4(u), vv = SET4(v), vmaj = SET4(maj), vax = SET4(ax), vay = SET4(ay);
    __m256d vfl = SET4(fl), vns = SET4(ns);
    /* per lane: a mip level's 2**-l, first texel and tile size */
#define LEV4(T, f, l) T(f[r[3] + pr[3].l], f[r[2] + pr[2].l], f[r[1] + pr[1].l], f[r[0] + pr[0].l])
#define SCALE4(x3, x2, x1, x0) _mm256_set_pd(INV_POW2[x3], INV_POW2[x2], INV_POW2[x1], INV_POW2[x0])
#define INT4(x3, x2, x1, x0) \
    _mm_set_epi32((int32_t)(x3), (int32_t)(x2), (int32_t)(x1), (int32_t)(x0))
    __m256d s0 = SCALE4(pr[3].l0, pr[2].l0, pr[1].l0, pr[0].l0);
    __m256d s1 = SCALE4(pr[3].l1, pr[2].l1, pr[1].l1, pr[0].l1);
    __m128i vb0 = LEV4(INT4, A->offset, l0), vn0 = LEV4(INT4, A->size, l0);
    __m128i vb1 = LEV4(INT4, A->offset, l1), vn1 = LEV4(INT4, A->size, l1);
#undef LEV4
#undef SCALE4
    /* a / ns is a * (1 / ns) exactly when ns is a power of two (as fetch()) */
    __m256d vinv = _mm256_div_pd(_mm256_set1_pd(1.0), vns);
    __m128i vnp = INT4(pr[3].n, pr[2].n, pr[1].n, pr[0].n);
    __m256d muse = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(
        _mm_xor_si128(_mm_cmpeq_epi32(vnp, _mm_set1_epi32(3)), _mm_set1_epi32(-1))));
    __m256d mtwo = _mm256_castsi256_pd(
        _mm256_cvtepi32_epi64(INT4(-pr[3].two, -pr[2].two, -pr[1].two, -pr[0].two)));
#undef INT4
    __m256d acc = zero, bad = zero;
    for (int j = 0; j < maxn; j++) {
        __m256d offs = _mm256_set_pd(PROBE_OFF[pr[3].n][j], PROBE_OFF[pr[2].n][j],
                                     PROBE_OFF[pr[1].n][j], PROBE_OFF[pr[0].n][j]);
        __m256d live = _mm256_castsi256_pd(
            _mm256_cvtepi32_epi64(_mm_cmpgt_epi32(vnp, _mm_set1_epi32(j))));
        __m256d off = _mm256_mul_pd(offs, vmaj);
        __m256d uu = _mm256_add_pd(vu, _mm256_mul_pd(off, vax));
        __m256d vv2 = _mm256_add_pd(vv, _mm256_mul_pd(off, vay));
        __m256d a = bilinear4(A->data, uu, vv2, s0, vb0, vn0, &bad);
        if (anytwo) {
            __m256d b = bilinear4(A->data, uu, vv2, s1, vb1, vn1, &bad);
            __m256d ab = _mm256_add_pd(a, _mm256_mul_pd(vfl, _mm256_sub_pd(b, a)));
            a = _mm256_blendv_pd(a, ab, mtwo);
        }
        __m256d term = _mm256_blendv_pd(_mm256_div_pd(a, vns), _mm256_mul_pd(a, vinv), muse);
        acc = _mm256_blendv_pd(acc, _mm256_add_pd(acc, term), live);
    }
    if (_mm256_movemask_pd(bad) != 0) return 0;
    _mm256_storeu_pd(out, acc);
    return 1;
}
#undef SET4

/* fetch4's preconditions on the atlas: 32-bit texel indices and power-of-two tiles. */
static int fetch4_ok(const Atlas *A, Py_ssize_t n_data, Py_ssize_t n_tex) {
    if (!CPU_AVX2 || n_data >= ((Py_ssize_t)1 << 31)) return 0;
    for (Py_ssize_t i = 0; i < n_tex * A->maxl; i++) {
        int64_t n = A->size[i];
        if (n != 0 && (n & (n - 1)) != 0) return 0;
    }
    return 1;
}
#endif

/* Ray-primitive hits over the pixels [c0, c1) of a row (rays from o along DX, DY, DZ): a
 * box (x, y, half sizes, z0, z1, cos and sin of its yaw) by the slab test in its own
 * frame, face 2 axis + (ray going down that axis); a vertical cylinder (x, y, r, z0, z1)
 * by its side (face 6) and, seen from above or below, its cap (5 top, 4 bottom); a hit
 * nearer than NEAR does not count. Where the primitive is strictly nearer than the
 * pixel's nearest hit so far (best, primitive bp, face bf), it replaces it, so ties keep
 * the lower index when the primitives come in index order. The arithmetic of
 * _raycast.py per pixel, branch-free (the compiler may vectorise it); primitive and face
 * are doubles (exact) so that the loop has one element width. */
HOT_INLINE void span_box(const double *o, const double *restrict DX, const double *restrict DY,
                         const double *restrict DZ, const double *b, double pi, int64_t c0,
                         int64_t c1, double *restrict best, double *restrict bp,
                         double *restrict bf) {
    double x = b[0], y = b[1], hx = b[2], hy = b[3], z0 = b[4], z1 = b[5], c = b[6], s = b[7];
    double ox = o[0] - x, oy = o[1] - y;
    double lo0 = c * ox + s * oy, lo1 = -s * ox + c * oy, lo2 = o[2];
    double lb0 = -hx, lb1 = -hy, lb2 = z0, hb0 = hx, hb1 = hy, hb2 = z1;
    for (int64_t k = c0; k < c1; k++) {
        double d0 = DX[k], d1 = DY[k], d2 = DZ[k];
        double l0 = c * d0 + s * d1, l1 = -s * d0 + c * d1, l2 = d2;
        double s0 = l0 < 0 ? -EPS : EPS, s1 = l1 < 0 ? -EPS : EPS, s2 = l2 < 0 ? -EPS : EPS;
        double q0 = fabs(l0) < EPS ? s0 : l0;
        double q1 = fabs(l1) < EPS ? s1 : l1;
        double q2 = fabs(l2) < EPS ? s2 : l2;
        double i0 = 1.0 / q0, i1 = 1.0 / q1, i2 = 1.0 / q2;
        double a0 = (lb0 - lo0) * i0, e0 = (hb0 - lo0) * i0;
        double a1 = (lb1 - lo1) * i1, e1 = (hb1 - lo1) * i1;
        double a2 = (lb2 - lo2) * i2, e2 = (hb2 - lo2) * i2;
        double n0 = a0 < e0 ? a0 : e0, f0 = a0 > e0 ? a0 : e0;
        double n1 = a1 < e1 ? a1 : e1, f1 = a1 > e1 ? a1 : e1;
        double n2 = a2 < e2 ? a2 : e2, f2 = a2 > e2 ? a2 : e2;
        double ax = n1 > n0 ? 1.0 : 0.0; /* doubles throughout: vectorised as one width */
        double tnear = n1 > n0 ? n1 : n0;
        ax = n2 > tnear ? 2.0 : ax;
        tnear = n2 > tnear ? n2 : tnear;
        double tfar = f0 < f1 ? f0 : f1;
        tfar = f2 < tfar ? f2 : tfar;
        double neg0 = l0 < 0 ? 1.0 : 0.0, neg1 = l1 < 0 ? 1.0 : 0.0, neg2 = l2 < 0 ? 1.0 : 0.0;
        double neg = ax == 0.0 ? neg0 : neg1;
        neg = ax == 2.0 ? neg2 : neg;
        double face = 2.0 * ax + neg;
        int64_t hit = (tnear <= tfar) & (tnear > NEAR);
        double t = hit ? tnear : INFINITY;
        double bo = best[k], po = bp[k], fo = bf[k];
        int64_t nearer = t < bo;
        double bn = nearer ? t : bo, pn = nearer ? pi : po, fn = nearer ? face : fo;
        best[k] = bn;
        bp[k] = pn;
        bf[k] = fn;
    }
}

HOT_INLINE void span_cyl(const double *o, const double *restrict DX, const double *restrict DY,
                         const double *restrict DZ, const double *cy, double pi, int64_t c0,
                         int64_t c1, double *restrict best, double *restrict bp,
                         double *restrict bf) {
    double x = cy[0], y = cy[1], r = cy[2], z0 = cy[3], z1 = cy[4];
    double ox = o[0] - x, oy = o[1] - y, oz = o[2];
    double cc = ox * ox + oy * oy - r * r, rr = r * r;
    int64_t cap = oz > z1 || oz < z0;
    double capface = oz > z1 ? 5.0 : 4.0;
    double zc = oz > z1 ? z1 : z0;
    for (int64_t k = c0; k < c1; k++) {
        double dx = DX[k], dy = DY[k], dz = DZ[k];
        double a = dx * dx + dy * dy, bq = ox * dx + oy * dy;
        double disc = bq * bq - a * cc;
        int64_t side = (disc >= 0) & (a > EPS);
        double ts = (-bq - sqrt(side ? disc : 0.0)) / (side ? a : 1.0);
        double zs = oz + ts * dz;
        int64_t on_side = side & (ts > NEAR) & (zs >= z0) & (zs <= z1);
        double t_side = on_side ? ts : INFINITY;
        double q = fabs(dz) < EPS ? EPS : dz;
        double tc = (zc - oz) / q;
        double px = ox + tc * dx, py = oy + tc * dy;
        int64_t on_cap = cap & (tc > NEAR) & (px * px + py * py <= rr);
        double t_cap = on_cap ? tc : INFINITY;
        int64_t use_side = t_side <= t_cap;
        double t = use_side ? t_side : t_cap;
        double face = use_side ? 6.0 : capface;
        double bo = best[k], po = bp[k], fo = bf[k];
        int64_t nearer = t < bo;
        double bn = nearer ? t : bo, pn = nearer ? pi : po, fn = nearer ? face : fo;
        best[k] = bn;
        bp[k] = pn;
        bf[k] = fn;
    }
}

typedef struct {
    const double *boxes, *cyls, *mat;
    const int32_t *tex;
    int64_t nb, nc;
    double sky;
} Prims;

/* Surface coordinates and shading of a hit (the steps of _raycast.radiance_at up to the
 * footprint's axes); its footprint's second moments and axes are in Moments, one array
 * per quantity (so that the axes' loop vectorises). */
typedef struct {
    double su, sv, sh;
    int64_t pi;
    Py_ssize_t idx;
} Hit;

typedef struct {
    double *aa, *bb, *cc, *scale, *fmaj, *fmin, *cos2;
} Moments;

static inline void geom(const Prims *P, const double *o, const double *d, double t, int64_t pi,
                        int face, const double *du, const double *dv, Hit *h,
                        const Moments *M, int64_t at) {
    double p[3] = {o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
    double n[3] = {0, 0, 0}, tan[3] = {0, 0, 0}, bit[3] = {0, 0, 0};
    double s, v = p[2];
    int top = face == 4 || face == 5;
    if (top) {
        n[2] = face == 5 ? 1.0 : -1.0;
        tan[0] = 1.0;
        bit[1] = 1.0;
        s = p[0];
        v = p[1];
    } else if (pi < P->nb) {
        const double *b = P->boxes + 8 * pi;
        double c = b[6], sn = b[7];
        double sign = face % 2 == 1 ? 1.0 : -1.0;
        int alongx = face < 2;
        n[0] = (alongx ? c : -sn) * sign;
        n[1] = (alongx ? sn : c) * sign;
        tan[0] = alongx ? -sn : c;
        tan[1] = alongx ? c : sn;
        bit[2] = 1.0;
        s = tan[0] * p[0] + tan[1] * p[1];
    } else {
        const double *cy = P->cyls + 5 * (pi - P->nb);
        double lx = p[0] - cy[0], ly = p[1] - cy[1], r = cy[2];
        n[0] = lx / r;
        n[1] = ly / r;
        tan[0] = -ly / r;
        tan[1] = lx / r;
        double phi = atan2(ly, lx);
        s = r * fabs(phi);
        if (phi < 0) {
            tan[0] = -tan[0];
            tan[1] = -tan[1];
        }
        bit[2] = 1.0;
    }
    double nd = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
    if (fabs(nd) < 1e-12) nd = -1e-12;
    double jac[2][2];
    const double *dx[2] = {du, dv};
    for (int q = 0; q < 2; q++) {
        double ndx = n[0] * dx[q][0] + n[1] * dx[q][1] + n[2] * dx[q][2];
        double dp[3];
        for (int a = 0; a < 3; a++) dp[a] = t * (dx[q][a] - ndx / nd * d[a]);
        jac[q][0] = tan[0] * dp[0] + tan[1] * dp[1] + tan[2] * dp[2];
        jac[q][1] = bit[0] * dp[0] + bit[1] * dp[1] + bit[2] * dp[2];
    }
    double scale = P->mat[4 * pi + 2];
    double a0 = jac[0][0], a1 = jac[0][1], b0 = jac[1][0], b1 = jac[1][1];
    M->aa[at] = a0 * a0 + b0 * b0;
    M->bb[at] = a0 * a1 + b0 * b1;
    M->cc[at] = a1 * a1 + b1 * b1;
    M->scale[at] = scale;
    h->su = s / scale;
    h->sv = v / scale;
    h->sh = 0.8 + 0.2 * n[2] + 0.1 * (0.6 * n[0] + 0.8 * n[1]);
    h->pi = pi;
}

/* The footprint's axes from its second moments, over a row's hits: three branch-free
 * loops (the compiler vectorises each; as one loop it did not). */
HOT_INLINE void axes(const Moments *M, int64_t n) {
    const double *restrict A = M->aa, *restrict B = M->bb, *restrict C = M->cc;
    const double *restrict S = M->scale;
    double *restrict FM = M->fmaj, *restrict Fm = M->fmin, *restrict C2 = M->cos2;
    for (int64_t i = 0; i < n; i++) {
        double aa = A[i], bb = B[i], cc = C[i];
        double half = 0.5 * (aa + cc);
        double root = sqrt(0.25 * (aa - cc) * (aa - cc) + bb * bb);
        FM[i] = sqrt(half + root) / S[i];
        C2[i] = root; /* for the loops below */
    }
    for (int64_t i = 0; i < n; i++) {
        double root = C2[i], aa = A[i], cc = C[i];
        double hm = 0.5 * (aa + cc) - root;
        Fm[i] = sqrt(hm > 0 ? hm : 0.0) / S[i];
    }
    for (int64_t i = 0; i < n; i++) {
        /* major-axis direction at half the angle of (aa - cc, 2 bb): plan() takes its
         * double-angle cosine and the sign of bb instead of atan2/cos/sin */
        double root = C2[i], aa = A[i], cc = C[i];
        double rq = root > 0 ? root : 1.0;
        C2[i] = root > 0 ? (aa - cc) / (2.0 * rq) : 1.0;
    }
}

/* cast_shade(cam, W, H, boxes, nb, cyls, nc, bbox, tex, mat, sky,
 *            data, offset, size, nlev, texel, maxl, exclude_or_None, out_rad, out_dep, out_prim,
 *            row0, row1)
 * cam: 15 doubles (centre, forward, right, down, focal, cx, cy).
 * exclude (int32 H*W): < -1 skips the pixel, otherwise the primitive to leave out.
 * Only the rows row0 <= row < row1 of the (H, W) outputs are written: every row is cast on
 * its own, so a frame cast in bands (one per thread) is the frame cast whole. */
CLONES static PyObject *cast_shade(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer cam, boxes, cyls, bbox, tex, mat, data, offset, size, nlev, texel, excl;
    Py_buffer orad, odep, oprim;
    PyObject *exclude_obj;
    Py_ssize_t W, H, nb, nc, maxl, row0, row1;
    double sky;
    if (!PyArg_ParseTuple(args, "y*nny*ny*ny*y*y*dy*y*y*y*y*nOw*w*w*nn", &cam, &W, &H, &boxes,
                          &nb, &cyls, &nc, &bbox, &tex, &mat, &sky, &data, &offset, &size, &nlev,
                          &texel, &maxl, &exclude_obj, &orad, &odep, &oprim, &row0, &row1))
        return NULL;
    if (row0 < 0) row0 = 0;
    if (row1 > H) row1 = H;
    const int32_t *ex = NULL;
    int have_ex = exclude_obj != Py_None;
    if (have_ex) {
        if (PyObject_GetBuffer(exclude_obj, &excl, PyBUF_SIMPLE) < 0) return NULL;
        ex = (const int32_t *)excl.buf;
    }
    const double *C = (const double *)cam.buf;
    Prims P = {(const double *)boxes.buf, (const double *)cyls.buf, (const double *)mat.buf,
               (const int32_t *)tex.buf, nb, nc, sky};
    Atlas A = {(const float *)data.buf, (const int64_t *)offset.buf, (const int64_t *)size.buf,
               (const int64_t *)nlev.buf, (const double *)texel.buf, maxl};
    const int64_t *bx = (const int64_t *)bbox.buf;
    float *rad = (float *)orad.buf, *dep = (float *)odep.buf;
    int32_t *prim = (int32_t *)oprim.buf;
    const double *o = C, *fw = C + 3, *rt = C + 6, *dn = C + 9;
    double focal = C[12], ppx = C[13], ppy = C[14];
    double du[3] = {rt[0] / focal, rt[1] / focal, rt[2] / focal};
    double dv[3] = {dn[0] / focal, dn[1] / focal, dn[2] / focal};
    int64_t np_ = nb + nc;
    /* bin the primitives' screen boxes into TILE x TILE pixel tiles, in index order (so the
     * nearest-hit ties go to the lowest index, as when every primitive is tried) */
    int64_t ntx = (W + TILE - 1) / TILE, nty = (H + TILE - 1) / TILE, nt = ntx * nty;
    int64_t *start = calloc((size_t)nt + 1, sizeof(int64_t));
    int64_t total = 0;
    for (int64_t i = 0; i < np_ && start; i++) {
        const int64_t *q = bx + 4 * i;
        if (q[0] >= q[1] || q[2] >= q[3]) continue;
        for (int64_t ty = q[0] / TILE; ty <= (q[1] - 1) / TILE; ty++)
            for (int64_t tx = q[2] / TILE; tx <= (q[3] - 1) / TILE; tx++) start[ty * ntx + tx + 1]++;
    }
    for (int64_t t = 0; t < nt && start; t++) start[t + 1] += start[t];
    if (start) total = start[nt];
    int32_t *list = start ? malloc((size_t)(total > 0 ? total : 1) * sizeof(int32_t)) : NULL;
    int64_t *fillp = start ? malloc((size_t)nt * sizeof(int64_t)) : NULL;
    Hit *hits = malloc((size_t)(W > 0 ? W : 1) * sizeof(Hit));
    double *mom = malloc((size_t)(W > 0 ? W : 1) * 7 * sizeof(double));
    Moments M = {mom, NULL, NULL, NULL, NULL, NULL, NULL};
    if (mom) {
        double **f[] = {&M.aa, &M.bb, &M.cc, &M.scale, &M.fmaj, &M.fmin, &M.cos2};
        for (int q = 0; q < 7; q++) *f[q] = mom + q * (W > 0 ? W : 1);
    }
    /* one row's rays and nearest hits (primitive and face as doubles, exact: one vector
     * width for the compiler) */
    double *rows_d = malloc((size_t)(W > 0 ? W : 1) * 6 * sizeof(double));
    double *RX = rows_d, *RY = rows_d ? rows_d + W : NULL, *RZ = rows_d ? rows_d + 2 * W : NULL,
           *RB = rows_d ? rows_d + 3 * W : NULL, *RP = rows_d ? rows_d + 4 * W : NULL,
           *RF = rows_d ? rows_d + 5 * W : NULL;
    Probe *probes = malloc((size_t)(W > 0 ? W : 1) * sizeof(Probe));
    double *mods = malloc((size_t)(W > 0 ? W : 1) * sizeof(double)); /* the fetched texels */
    if (!start || !list || !fillp || !hits || !probes || !rows_d || !mom || !mods) {
        free(mods);
        free(rows_d);
        free(mom);
        free(start);
        free(list);
        free(fillp);
        free(hits);
        free(probes);
        if (have_ex) PyBuffer_Release(&excl);
        Py_buffer *all0[] = {&cam, &boxes, &cyls, &bbox, &tex, &mat, &data, &offset,
                             &size, &nlev, &texel, &orad, &odep, &oprim};
        for (size_t i = 0; i < sizeof(all0) / sizeof(all0[0]); i++) PyBuffer_Release(all0[i]);
        return PyErr_NoMemory();
    }
    memcpy(fillp, start, (size_t)nt * sizeof(int64_t));
    for (int64_t i = 0; i < np_; i++) {
        const int64_t *q = bx + 4 * i;
        if (q[0] >= q[1] || q[2] >= q[3]) continue;
        for (int64_t ty = q[0] / TILE; ty <= (q[1] - 1) / TILE; ty++)
            for (int64_t tx = q[2] / TILE; tx <= (q[3] - 1) / TILE; tx++)
                list[fillp[ty * ntx + tx]++] = (int32_t)i;
    }
    int use4 = 0;
#ifdef HAVE_CLONES
    use4 = fetch4_ok(&A, data.len / (Py_ssize_t)sizeof(float), nlev.len / (Py_ssize_t)8);
#endif
    (void)use4;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t row = row0; row < row1; row++) {
        double b = (row - ppy) / focal;
        const int64_t *trow = start + (row / TILE) * ntx;
        int64_t nh = 0;
        /* the row's rays */
        for (Py_ssize_t col = 0; col < W; col++) {
            double a = (col - ppx) / focal;
            RX[col] = fw[0] + a * rt[0] + b * dn[0];
            RY[col] = fw[1] + a * rt[1] + b * dn[1];
            RZ[col] = fw[2] + a * rt[2] + b * dn[2];
            RB[col] = INFINITY;
            RP[col] = -1.0;
            RF[col] = 0.0;
        }
        if (!have_ex) {
            /* each tile's primitives over the tile's pixels */
            for (int64_t tx = 0; tx < ntx; tx++) {
                int64_t c0 = tx * TILE, c1 = c0 + TILE < W ? c0 + TILE : W;
                for (int64_t li = trow[tx]; li < trow[tx + 1]; li++) {
                    int64_t i = list[li];
                    const int64_t *q = bx + 4 * i;
                    if (row < q[0] || row >= q[1]) continue;
                    int64_t lo = q[2] > c0 ? q[2] : c0, hi = q[3] < c1 ? q[3] : c1;
                    if (lo >= hi) continue;
                    if (i < nb)
                        span_box(o, RX, RY, RZ, P.boxes + 8 * i, (double)i, lo, hi, RB, RP, RF);
                    else
                        span_cyl(o, RX, RY, RZ, P.cyls + 5 * (i - nb), (double)i, lo, hi, RB, RP,
                                 RF);
                }
            }
        } else {
            /* pixel by pixel: only the pixels asked for, each leaving one primitive out */
            for (Py_ssize_t col = 0; col < W; col++) {
                int64_t skip = ex[row * W + col];
                if (skip < -1) continue; /* not asked for */
                for (int64_t li = trow[col / TILE]; li < trow[col / TILE + 1]; li++) {
                    int64_t i = list[li];
                    const int64_t *q = bx + 4 * i;
                    if (row < q[0] || row >= q[1] || col < q[2] || col >= q[3] || i == skip)
                        continue;
                    if (i < nb)
                        span_box(o, RX, RY, RZ, P.boxes + 8 * i, (double)i, col, col + 1, RB, RP,
                                 RF);
                    else
                        span_cyl(o, RX, RY, RZ, P.cyls + 5 * (i - nb), (double)i, col, col + 1,
                                 RB, RP, RF);
                }
            }
        }
        /* the nearest hits out, and the hit pixels' surface geometry */
        for (Py_ssize_t col = 0; col < W; col++) {
            Py_ssize_t idx = row * W + col;
            if (have_ex && ex[idx] < -1) {
                prim[idx] = -1;
                dep[idx] = NAN;
                rad[idx] = NAN;
                continue;
            }
            int64_t bp = (int64_t)RP[col];
            prim[idx] = (int32_t)bp;
            dep[idx] = (float)RB[col];
            if (bp < 0) {
                rad[idx] = (float)sky;
                continue;
            }
            double d[3] = {RX[col], RY[col], RZ[col]};
            geom(&P, o, d, RB[col], bp, (int)RF[col], du, dv, hits + nh, &M, nh);
            hits[nh++].idx = idx;
        }
        axes(&M, nh);
        for (int64_t i = 0; i < nh; i++) {
            Hit *h = hits + i;
            plan(&A, P.tex[h->pi], h->su, h->sv, M.fmaj[i], M.fmin[i], M.cos2[i], M.bb[i],
                 probes + i);
        }
        int64_t i4 = 0;
#ifdef HAVE_CLONES
        if (use4)
            for (; i4 + 4 <= nh; i4 += 4) {
                int64_t kk[4];
                for (int l = 0; l < 4; l++) kk[l] = P.tex[hits[i4 + l].pi];
                if (!fetch4(&A, kk, probes + i4, mods + i4))
                    for (int l = 0; l < 4; l++) mods[i4 + l] = fetch(&A, kk[l], probes + i4 + l);
            }
#endif
        for (int64_t i = i4; i < nh; i++) mods[i] = fetch(&A, P.tex[hits[i].pi], probes + i);
        for (int64_t i = 0; i < nh; i++) {
            const Hit *h = hits + i;
            const double *m = P.mat + 4 * h->pi;
            double mod = mods[i];
            double refl = 1.0 + m[1] * mod;
            refl = m[0] * (refl > 0.02 ? refl : 0.02);
            rad[h->idx] = (float)(m[3] * h->sh * refl);
        }
    }
    Py_END_ALLOW_THREADS
    free(mods);
    free(rows_d);
    free(mom);
    free(start);
    free(list);
    free(fillp);
    free(hits);
    free(probes);
    if (have_ex) PyBuffer_Release(&excl);
    Py_buffer *all[] = {&cam, &boxes, &cyls, &bbox, &tex, &mat, &data, &offset,
                        &size, &nlev, &texel, &orad, &odep, &oprim};
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    Py_RETURN_NONE;
}

/* ---------------------------------------------------------------- layered defocus
 * The per-pixel steps of _defocus's banded compositor, with the same float arithmetic as
 * its NumPy expressions (so the results are identical). Windows are (r0, r1, c0, c1) of a
 * frame W pixels wide; window outputs are contiguous. */

#define RELEASE(...)                                                         \
    do {                                                                     \
        Py_buffer *all_[] = {__VA_ARGS__};                                   \
        for (size_t i_ = 0; i_ < sizeof(all_) / sizeof(all_[0]); i_++)       \
            PyBuffer_Release(all_[i_]);                                      \
    } while (0)

/* layer_weights(dio f64[H*W], layers f64[n], H, W, j i32[H*W], w f32[H*W],
 *               rmin, rmax i32[H], cmin, cmax i32[W]):
 * j = clip(searchsorted(layers, dio, "right") - 1, 0, n - 2), w = clip((dio - layers[j]) /
 * gap, 0, 1) (0 where gap = 0 or n = 1), and j's min and max per row and per column. */
CLONES static PyObject *layer_weights(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bd, bl, bj, bw, brn, brx, bcn, bcx;
    Py_ssize_t H, W;
    if (!PyArg_ParseTuple(args, "y*y*nnw*w*w*w*w*w*", &bd, &bl, &H, &W, &bj, &bw, &brn, &brx,
                          &bcn, &bcx))
        return NULL;
    const double *d = bd.buf, *L = bl.buf;
    Py_ssize_t n = bl.len / (Py_ssize_t)sizeof(double);
    int32_t *J = bj.buf, *rmin = brn.buf, *rmax = brx.buf, *cmin = bcn.buf, *cmax = bcx.buf;
    float *Wt = bw.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t c = 0; c < W; c++) {
        cmin[c] = INT32_MAX;
        cmax[c] = INT32_MIN;
    }
    for (Py_ssize_t r = 0; r < H; r++) {
        int32_t lo_r = INT32_MAX, hi_r = INT32_MIN;
        Py_ssize_t prev = -1;
        for (Py_ssize_t c = 0; c < W; c++) {
            Py_ssize_t idx = r * W + c;
            double x = d[idx], w = 0.0;
            Py_ssize_t j = 0;
            if (n > 1) {
                Py_ssize_t lo = 0, hi = n; /* count of layers <= x; NaN sorts last */
                if (x != x)
                    lo = n;
                else if (prev >= 0 && L[prev] <= x && (prev + 1 == n || x < L[prev + 1]))
                    lo = prev + 1; /* the count of the pixel before (neighbours share it) */
                else
                    while (lo < hi) {
                        Py_ssize_t mid = (lo + hi) / 2;
                        if (L[mid] <= x)
                            lo = mid + 1;
                        else
                            hi = mid;
                    }
                prev = lo - 1;
                j = lo - 1;
                if (j < 0) j = 0;
                if (j > n - 2) j = n - 2;
                double gap = L[j + 1] - L[j];
                w = gap > 0 ? (x - L[j]) / gap : 0.0;
                w = w < 0.0 ? 0.0 : (w > 1.0 ? 1.0 : w);
            }
            J[idx] = (int32_t)j;
            Wt[idx] = (float)w;
            if (j < lo_r) lo_r = (int32_t)j;
            if (j > hi_r) hi_r = (int32_t)j;
            if (j < cmin[c]) cmin[c] = (int32_t)j;
            if (j > cmax[c]) cmax[c] = (int32_t)j;
        }
        rmin[r] = lo_r;
        rmax[r] = hi_r;
    }
    Py_END_ALLOW_THREADS
    RELEASE(&bd, &bl, &bj, &bw, &brn, &brx, &bcn, &bcx);
    Py_RETURN_NONE;
}

/* One row of coverage() and of behind(): restrict arguments and one element width
 * (int32, float), so that the compiler vectorises them. */
HOT_INLINE void coverage_row(const int32_t *restrict jr, const float *restrict wr,
                             const float *restrict rr, Py_ssize_t n, int32_t k,
                             float *restrict ar, float *restrict cr) {
    for (Py_ssize_t c = 0; c < n; c++) {
        int32_t j = jr[c];
        float w = wr[c];
        float a = j == k ? 1.0f - w : (j == k - 1 ? w : 0.0f);
        ar[c] = a;
        cr[c] = a * rr[c];
    }
}

HOT_INLINE void behind_row(const int32_t *restrict jr, const float *restrict wr,
                           const uint8_t *restrict mr, Py_ssize_t n, int32_t m,
                           float *restrict orow) {
    for (Py_ssize_t c = 0; c < n; c++) {
        int32_t j = jr[c];
        float w = wr[c];
        float v = j >= m ? w + (1.0f - w) : (j == m - 1 ? w : 0.0f);
        orow[c] = mr[c] ? v : 0.0f;
    }
}

/* coverage(j, w, rad, W, r0, r1, c0, c1, k, a_out, c_out): layer k's coverage
 * a = (j == k) (1 - w) + (j == k - 1) w and premultiplied radiance c = a rad on a window. */
CLONES static PyObject *coverage(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bj, bw, br, ba, bc;
    Py_ssize_t W, r0, r1, c0, c1, k;
    if (!PyArg_ParseTuple(args, "y*y*y*nnnnnnw*w*", &bj, &bw, &br, &W, &r0, &r1, &c0, &c1, &k,
                          &ba, &bc))
        return NULL;
    const int32_t *J = bj.buf;
    const float *Wt = bw.buf, *R = br.buf;
    float *A = ba.buf, *C = bc.buf;
    Py_ssize_t ww = c1 - c0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = r0; r < r1; r++)
        coverage_row(J + r * W + c0, Wt + r * W + c0, R + r * W + c0, ww, (int32_t)k,
                     A + (r - r0) * ww, C + (r - r0) * ww);
    Py_END_ALLOW_THREADS
    RELEASE(&bj, &bw, &br, &ba, &bc);
    Py_RETURN_NONE;
}

/* behind(j, w, mask, W, r0, r1, c0, c1, m, out): on a window, where mask is set, the
 * coverage of the layers from m on: w + (1 - w) where j >= m, w where j = m - 1, else 0. */
CLONES static PyObject *behind(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bj, bw, bm, bo;
    Py_ssize_t W, r0, r1, c0, c1, m;
    if (!PyArg_ParseTuple(args, "y*y*y*nnnnnnw*", &bj, &bw, &bm, &W, &r0, &r1, &c0, &c1, &m,
                          &bo))
        return NULL;
    const int32_t *J = bj.buf;
    const float *Wt = bw.buf;
    const uint8_t *M = bm.buf;
    float *O = bo.buf;
    Py_ssize_t ww = c1 - c0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = r0; r < r1; r++)
        behind_row(J + r * W + c0, Wt + r * W + c0, M + (r - r0) * ww, ww, (int32_t)m,
                   O + (r - r0) * ww);
    Py_END_ALLOW_THREADS
    RELEASE(&bj, &bw, &bm, &bo);
    Py_RETURN_NONE;
}

/* One row of over() (restrict arguments, so that the compiler vectorises it). */
HOT_INLINE void over_row(const float *restrict src, Py_ssize_t n, float *restrict acr,
                         float *restrict aar) {
    for (Py_ssize_t c = 0; c < n; c++) {
        float cb = src[2 * c], ab = src[2 * c + 1];
        float t = 1.0f - ab;
        acr[c] = cb + t * acr[c];
        aar[c] = ab + t * aar[c];
    }
}

/* over(acc_c, acc_a, W, r0, r1, c0, c1, cab, Wf, fr0, fc0): composite a blurred layer
 * (cab: colour and coverage interleaved, Wf pixels wide, the window starting at its
 * (fr0, fc0)) over the accumulators: acc = layer + (1 - coverage) acc. */
CLONES static PyObject *over(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bc, ba, bcab;
    Py_ssize_t W, r0, r1, c0, c1, Wf, fr0, fc0;
    if (!PyArg_ParseTuple(args, "w*w*nnnnny*nnn", &bc, &ba, &W, &r0, &r1, &c0, &c1, &bcab, &Wf,
                          &fr0, &fc0))
        return NULL;
    float *AC = bc.buf, *AA = ba.buf;
    const float *CAB = bcab.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = r0; r < r1; r++)
        over_row(CAB + 2 * ((r - r0 + fr0) * Wf + fc0), c1 - c0, AC + r * W + c0, AA + r * W + c0);
    Py_END_ALLOW_THREADS
    RELEASE(&bc, &ba, &bcab);
    Py_RETURN_NONE;
}

/* add_window(dst, W, r0, r1, c0, c1, src, Ws, sr0, sc0): a blurred piece (src: colour and
 * coverage interleaved, Ws pixels wide) added into the frame-sized two-channel dst on the
 * rows [r0, r1) and columns [c0, c1), src's pixel (sr0, sc0) landing on (r0, c0): one IEEE
 * float add per value, as NumPy's dst[box] += src[window]. */
HOT_INLINE void add_row(float *restrict d, const float *restrict s, Py_ssize_t n) {
    for (Py_ssize_t i = 0; i < n; i++) d[i] += s[i];
}

CLONES static PyObject *add_window(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bd, bs;
    Py_ssize_t W, r0, r1, c0, c1, Ws, sr0, sc0;
    if (!PyArg_ParseTuple(args, "w*nnnnny*nnn", &bd, &W, &r0, &r1, &c0, &c1, &bs, &Ws, &sr0,
                          &sc0))
        return NULL;
    float *D = bd.buf;
    const float *S = bs.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = r0; r < r1; r++)
        add_row(D + 2 * (r * W + c0), S + 2 * ((r - r0 + sr0) * Ws + sc0), 2 * (c1 - c0));
    Py_END_ALLOW_THREADS
    RELEASE(&bd, &bs);
    Py_RETURN_NONE;
}

/* pair(c, a, Wsrc, sr0, sc0, r0, r1, c0, c1, out, Wout, dr0, dr1, dc0, dc1): a layer's
 * colour and coverage (c, a: Wsrc wide, their first pixel at (sr0, sc0) of the frame) as
 * the two interleaved channels of the window dst = [dr0, dr1) x [dc0, dc1) (out, Wout
 * wide): the rows [r0, r1) and columns [c0, c1) of the frame (inside both) copied, every
 * other value of out set to zero. */
CLONES static PyObject *pair(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bc, ba, bo;
    Py_ssize_t Ws, sr0, sc0, r0, r1, c0, c1, Wo, dr0, dr1, dc0, dc1;
    if (!PyArg_ParseTuple(args, "y*y*nnnnnnnw*nnnnn", &bc, &ba, &Ws, &sr0, &sc0, &r0, &r1, &c0,
                          &c1, &bo, &Wo, &dr0, &dr1, &dc0, &dc1))
        return NULL;
    const float *C = bc.buf, *A = ba.buf;
    float *O = bo.buf;
    Py_BEGIN_ALLOW_THREADS
    if (r0 >= r1 || c0 >= c1) {
        memset(O, 0, (size_t)((dr1 - dr0) * Wo) * 2 * sizeof(float));
    } else {
        for (Py_ssize_t r = dr0; r < dr1; r++) {
            float *orow = O + 2 * (r - dr0) * Wo;
            if (r < r0 || r >= r1) {
                memset(orow, 0, (size_t)Wo * 2 * sizeof(float));
                continue;
            }
            memset(orow, 0, (size_t)(c0 - dc0) * 2 * sizeof(float));
            const float *cr = C + (r - sr0) * Ws - sc0, *ar = A + (r - sr0) * Ws - sc0;
            for (Py_ssize_t q = c0; q < c1; q++) {
                orow[2 * (q - dc0)] = cr[q];
                orow[2 * (q - dc0) + 1] = ar[q];
            }
            memset(orow + 2 * (c1 - dc0), 0, (size_t)(dc1 - c1) * 2 * sizeof(float));
        }
    }
    Py_END_ALLOW_THREADS
    RELEASE(&bc, &ba, &bo);
    Py_RETURN_NONE;
}

/* over_boxes(acc_c, acc_a, W, scratch, boxes i64[4 n]): over() of the frame-sized
 * two-channel scratch on the union of the boxes (r0, r1, c0, c1), each pixel once, and
 * scratch set back to zero there. Outside the boxes scratch is zero, where over() would
 * give acc = 0 + 1 acc: the same values. Each row composites the merged column runs of
 * the boxes that cross it. */
CLONES static PyObject *over_boxes(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bc, ba, bsc, bb;
    Py_ssize_t W;
    if (!PyArg_ParseTuple(args, "w*w*nw*y*", &bc, &ba, &W, &bsc, &bb)) return NULL;
    float *AC = bc.buf, *AA = ba.buf, *SC = bsc.buf;
    const int64_t *B = bb.buf;
    Py_ssize_t n = bb.len / (Py_ssize_t)(4 * sizeof(int64_t));
    int64_t *run = malloc((size_t)(n > 0 ? n : 1) * 2 * sizeof(int64_t));
    if (!run) {
        RELEASE(&bc, &ba, &bsc, &bb);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    int64_t lo = INT64_MAX, hi = INT64_MIN;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (B[4 * i] < lo) lo = B[4 * i];
        if (B[4 * i + 1] > hi) hi = B[4 * i + 1];
    }
    for (int64_t r = lo; r < hi; r++) {
        Py_ssize_t m = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            const int64_t *q = B + 4 * i;
            if (r < q[0] || r >= q[1] || q[2] >= q[3]) continue;
            /* insertion by start column (the pieces come nearly sorted) */
            Py_ssize_t at = m++;
            while (at > 0 && run[2 * (at - 1)] > q[2]) {
                run[2 * at] = run[2 * (at - 1)];
                run[2 * at + 1] = run[2 * (at - 1) + 1];
                at--;
            }
            run[2 * at] = q[2];
            run[2 * at + 1] = q[3];
        }
        Py_ssize_t i = 0;
        while (i < m) {
            int64_t a = run[2 * i], b = run[2 * i + 1];
            for (i++; i < m && run[2 * i] <= b; i++)
                if (run[2 * i + 1] > b) b = run[2 * i + 1];
            float *src = SC + 2 * (r * W + a);
            over_row(src, b - a, AC + r * W + a, AA + r * W + a);
            memset(src, 0, (size_t)(b - a) * 2 * sizeof(float));
        }
    }
    Py_END_ALLOW_THREADS
    free(run);
    RELEASE(&bc, &ba, &bsc, &bb);
    Py_RETURN_NONE;
}

/* dioptre_bins(d f64[N], lo, bin_w, count u8[nb], bmin f64[nb], bmax f64[nb]): the
 * histogram of plan_layers (bin min(int((d - lo) / bin_w), nb - 1)): which bins are
 * occupied and each bin's smallest and largest value. */
CLONES static PyObject *dioptre_bins(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bd, bo, bn, bx;
    double lo, bw;
    if (!PyArg_ParseTuple(args, "y*ddw*w*w*", &bd, &lo, &bw, &bo, &bn, &bx)) return NULL;
    const double *d = bd.buf;
    Py_ssize_t n = bd.len / (Py_ssize_t)sizeof(double), nb = bo.len;
    uint8_t *occ = bo.buf;
    double *bmin = bn.buf, *bmax = bx.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t b = 0; b < nb; b++) {
        occ[b] = 0;
        bmin[b] = INFINITY;
        bmax[b] = -INFINITY;
    }
    /* neighbouring pixels mostly fall in one bin: its extremes are kept in registers
     * while the bin stays the same, and stored when it changes (the same values as
     * updating the arrays at every pixel, without a store-to-load chain through them) */
    int64_t cur = -1;
    double cmin = INFINITY, cmax = -INFINITY;
    for (Py_ssize_t i = 0; i < n; i++) {
        double x = d[i];
        int64_t b = (int64_t)((x - lo) / bw);
        if (b > nb - 1) b = nb - 1;
        if (b < 0) b = 0; /* not reached: lo is the minimum */
        if (b != cur) {
            if (cur >= 0) { /* cmin, cmax began as the stored extremes: no compare needed */
                bmin[cur] = cmin;
                bmax[cur] = cmax;
            }
            cur = b;
            occ[b] = 1;
            cmin = bmin[b];
            cmax = bmax[b];
        }
        if (x < cmin) cmin = x;
        if (x > cmax) cmax = x;
    }
    if (cur >= 0) {
        bmin[cur] = cmin;
        bmax[cur] = cmax;
    }
    Py_END_ALLOW_THREADS
    RELEASE(&bd, &bo, &bn, &bx);
    Py_RETURN_NONE;
}

/* dilate_rows(src u8[H*W], H, W, hw i32[2R+1], out u8[H*W]): binary dilation of a 0/1 mask
 * by a structuring element whose row R + dy is the run dx in [-hw[R + dy], hw[R + dy]]
 * (hw < 0: an empty row), the pixels outside the mask counting as 0: cv2.dilate with such
 * an element (an ellipse of getStructuringElement) and its default border, exactly, in
 * time that grows with the runs of 1s per row instead of with the element's area. Each
 * input row is read as runs; an output row marks the runs of the 2R + 1 rows around it,
 * widened by their half-widths, in a difference array. */
CLONES static PyObject *dilate_rows(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bs, bh, bo;
    Py_ssize_t H, W;
    if (!PyArg_ParseTuple(args, "y*nny*w*", &bs, &H, &W, &bh, &bo)) return NULL;
    const uint8_t *S = bs.buf;
    const int32_t *hw = bh.buf;
    uint8_t *O = bo.buf;
    Py_ssize_t nse = bh.len / (Py_ssize_t)sizeof(int32_t), R = nse / 2;
    if (bs.len < H * W || bo.len < H * W || nse % 2 != 1) {
        RELEASE(&bs, &bh, &bo);
        PyErr_SetString(PyExc_ValueError, "dilate_rows: buffer sizes do not match");
        return NULL;
    }
    /* runs of each row: [rs[i], re[i]) for i in [first[r], first[r + 1]) */
    Py_ssize_t maxruns = H * ((W + 1) / 2) + 1;
    Py_ssize_t *first = malloc((size_t)(H + 1) * sizeof(Py_ssize_t));
    int32_t *rs = malloc((size_t)maxruns * sizeof(int32_t));
    int32_t *re = malloc((size_t)maxruns * sizeof(int32_t));
    int32_t *diff = malloc((size_t)(W + 1) * sizeof(int32_t));
    if (!first || !rs || !re || !diff) {
        free(first);
        free(rs);
        free(re);
        free(diff);
        RELEASE(&bs, &bh, &bo);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t nr = 0;
    for (Py_ssize_t r = 0; r < H; r++) {
        first[r] = nr;
        const uint8_t *row = S + r * W;
        Py_ssize_t c = 0;
        while (c < W) {
            while (c < W && !row[c]) c++;
            if (c == W) break;
            Py_ssize_t c0 = c;
            while (c < W && row[c]) c++;
            rs[nr] = (int32_t)c0;
            re[nr] = (int32_t)c;
            nr++;
        }
    }
    first[H] = nr;
    for (Py_ssize_t r = 0; r < H; r++) {
        uint8_t *orow = O + r * W;
        int any = 0;
        for (Py_ssize_t dy = -R; dy <= R; dy++) {
            Py_ssize_t q = r + dy;
            int32_t h = hw[R + dy];
            if (q < 0 || q >= H || h < 0 || first[q] == first[q + 1]) continue;
            if (!any) {
                memset(diff, 0, (size_t)(W + 1) * sizeof(int32_t));
                any = 1;
            }
            for (Py_ssize_t i = first[q]; i < first[q + 1]; i++) {
                Py_ssize_t a = rs[i] - h, b = re[i] + h;
                if (a < 0) a = 0;
                if (b > W) b = W;
                diff[a]++;
                diff[b]--;
            }
        }
        if (!any) {
            memset(orow, 0, (size_t)W);
            continue;
        }
        int32_t run = 0;
        for (Py_ssize_t c = 0; c < W; c++) {
            run += diff[c];
            orow[c] = run > 0;
        }
    }
    Py_END_ALLOW_THREADS
    free(first);
    free(rs);
    free(re);
    free(diff);
    RELEASE(&bs, &bh, &bo);
    Py_RETURN_NONE;
}

/* pieces(support u8[H*W], H, W, pad, block, piece_cost): _defocus._pieces, the same
 * rectangles in the same order (the blurred pieces are summed in that order): the
 * support's bounding box, its cells of block x block px (from the box's corner) that hold
 * a pixel, each cell row's runs of such cells merged down the rows while a run keeps its
 * columns, each rectangle shrunk to the support inside it; the bounding box alone when
 * the box is small, every cell is occupied, or the pieces cost at least as much
 * ((rows + 2 pad + 2) (cols + 2 pad + 2) + piece_cost each). Returns a list of
 * (r0, r1, c0, c1), window coordinates; [] for an empty support. */
typedef struct {
    Py_ssize_t r0, r1, c0, c1;
} Rect;

/* Whether the n bytes at p are all 0 (8 at a time). */
static inline int all_zero(const uint8_t *p, Py_ssize_t n) {
    uint64_t acc = 0, w;
    Py_ssize_t i = 0;
    for (; i + 8 <= n; i += 8) {
        memcpy(&w, p + i, 8);
        acc |= w;
    }
    for (; i < n; i++) acc |= p[i];
    return acc == 0;
}

static int tight_box(const uint8_t *S, Py_ssize_t W, Rect in, Rect *out) {
    Py_ssize_t r0 = -1, r1 = -1, c0 = PY_SSIZE_T_MAX, c1 = -1;
    for (Py_ssize_t r = in.r0; r < in.r1; r++) {
        const uint8_t *row = S + r * W;
        Py_ssize_t a = in.c0, b = in.c1;
        /* skip zero runs a word at a time from each end */
        while (a + 8 <= b && all_zero(row + a, 8)) a += 8;
        while (a < b && !row[a]) a++;
        if (a == b) continue;
        while (b - 8 >= a && all_zero(row + b - 8, 8)) b -= 8;
        while (!row[b - 1]) b--;
        if (r0 < 0) r0 = r;
        r1 = r + 1;
        if (a < c0) c0 = a;
        if (b > c1) c1 = b;
    }
    if (r0 < 0) return 0;
    out->r0 = r0, out->r1 = r1, out->c0 = c0, out->c1 = c1;
    return 1;
}

static PyObject *rects_list(const Rect *rs, Py_ssize_t n) {
    PyObject *out = PyList_New(n);
    if (!out) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *t = Py_BuildValue("(nnnn)", rs[i].r0, rs[i].r1, rs[i].c0, rs[i].c1);
        if (!t) {
            Py_DECREF(out);
            return NULL;
        }
        PyList_SET_ITEM(out, i, t);
    }
    return out;
}

CLONES static PyObject *pieces(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bs;
    Py_ssize_t H, W, pad, bsz, pcost;
    if (!PyArg_ParseTuple(args, "y*nnnnn", &bs, &H, &W, &pad, &bsz, &pcost)) return NULL;
    if (bs.len < H * W || bsz < 1) {
        PyBuffer_Release(&bs);
        PyErr_SetString(PyExc_ValueError, "pieces: buffer size or block does not match");
        return NULL;
    }
    const uint8_t *S = bs.buf;
    Rect box;
    Rect whole = {0, H, 0, W};
    if (!tight_box(S, W, whole, &box)) {
        PyBuffer_Release(&bs);
        return PyList_New(0);
    }
    Py_ssize_t hh = box.r1 - box.r0, ww = box.c1 - box.c0;
    if (hh * ww < 4 * bsz * bsz) {
        PyBuffer_Release(&bs);
        return rects_list(&box, 1);
    }
    Py_ssize_t nby = (hh + bsz - 1) / bsz, nbx = (ww + bsz - 1) / bsz;
    uint8_t *occ = calloc((size_t)(nby * nbx), 1);
    /* runs: per cell row at most (nbx + 1) / 2; rects at most all of them */
    Py_ssize_t maxr = nby * ((nbx + 1) / 2) + 1;
    Rect *rects = malloc((size_t)maxr * sizeof(Rect));
    Py_ssize_t *prev = malloc((size_t)(nbx + 1) * sizeof(Py_ssize_t)); /* rect of run at x0 */
    Py_ssize_t *prev_x1 = malloc((size_t)(nbx + 1) * sizeof(Py_ssize_t));
    Py_ssize_t *cur = malloc((size_t)(nbx + 1) * sizeof(Py_ssize_t));
    Py_ssize_t *cur_x1 = malloc((size_t)(nbx + 1) * sizeof(Py_ssize_t));
    if (!occ || !rects || !prev || !prev_x1 || !cur || !cur_x1) {
        free(occ), free(rects), free(prev), free(prev_x1), free(cur), free(cur_x1);
        PyBuffer_Release(&bs);
        return PyErr_NoMemory();
    }
    Py_ssize_t all = 1;
    for (Py_ssize_t r = 0; r < hh; r++) {
        const uint8_t *row = S + (box.r0 + r) * W + box.c0;
        uint8_t *orow = occ + (r / bsz) * nbx;
        for (Py_ssize_t bx = 0, c = 0; bx < nbx; bx++) {
            Py_ssize_t e = c + bsz < ww ? c + bsz : ww;
            if (!orow[bx]) orow[bx] = !all_zero(row + c, e - c);
            c = e;
        }
    }
    for (Py_ssize_t i = 0; i < nby * nbx; i++)
        if (!occ[i]) all = 0;
    PyObject *result = NULL;
    if (all) {
        result = rects_list(&box, 1);
        goto done;
    }
    Py_ssize_t nr = 0, prev_row = -2;
    for (Py_ssize_t x = 0; x <= nbx; x++) prev[x] = cur[x] = -1;
    for (Py_ssize_t by = 0; by < nby; by++) {
        const uint8_t *orow = occ + by * nbx;
        int any = 0;
        for (Py_ssize_t x = 0; x <= nbx; x++) cur[x] = -1;
        Py_ssize_t x = 0;
        while (x < nbx) {
            while (x < nbx && !orow[x]) x++;
            if (x == nbx) break;
            Py_ssize_t x0 = x;
            while (x < nbx && orow[x]) x++;
            any = 1;
            Py_ssize_t i = -1;
            if (prev_row == by - 1 && prev[x0] >= 0 && prev_x1[x0] == x) i = prev[x0];
            if (i < 0) {
                rects[nr].r0 = by, rects[nr].r1 = by + 1, rects[nr].c0 = x0, rects[nr].c1 = x;
                i = nr++;
            } else
                rects[i].r1 = by + 1;
            cur[x0] = i;
            cur_x1[x0] = x;
        }
        if (any) {
            /* the runs of this row are the ones the next row may continue */
            Py_ssize_t *t = prev;
            prev = cur, cur = t;
            t = prev_x1, prev_x1 = cur_x1, cur_x1 = t;
            prev_row = by;
        }
    }
    Py_ssize_t cost_pieces = 0;
    for (Py_ssize_t i = 0; i < nr; i++) {
        Rect cell = {box.r0 + rects[i].r0 * bsz, box.r0 + rects[i].r1 * bsz,
                     box.c0 + rects[i].c0 * bsz, box.c0 + rects[i].c1 * bsz};
        if (cell.r1 > box.r1) cell.r1 = box.r1;
        if (cell.c1 > box.c1) cell.c1 = box.c1;
        Rect t;
        tight_box(S, W, cell, &t); /* the cells were marked: not empty */
        rects[i] = t;
        cost_pieces += (t.r1 - t.r0 + 2 * pad + 2) * (t.c1 - t.c0 + 2 * pad + 2) + pcost;
    }
    Py_ssize_t cost_box = (hh + 2 * pad + 2) * (ww + 2 * pad + 2) + pcost;
    result = cost_pieces >= cost_box ? rects_list(&box, 1) : rects_list(rects, nr);
done:
    free(occ), free(rects), free(prev), free(prev_x1), free(cur), free(cur_x1);
    PyBuffer_Release(&bs);
    return result;
}

/* isa(): the instruction set the multiversioned kernels run with on this CPU. */
static PyObject *isa(PyObject *self, PyObject *args) {
    (void)self;
    (void)args;
#ifdef HAVE_CLONES
    if (CPU_AVX2) return PyUnicode_FromString("avx2");
#endif
    return PyUnicode_FromString("default");
}

static PyMethodDef methods[] = {
    {"isa", isa, METH_NOARGS, "The instruction set of the kernels on this CPU."},
    {"cast_shade", cast_shade, METH_VARARGS, "Ray cast and shade a pinhole camera."},
    {"layer_weights", layer_weights, METH_VARARGS, "Each pixel's layers and weight."},
    {"dioptre_bins", dioptre_bins, METH_VARARGS, "Occupied dioptre bins and their extremes."},
    {"coverage", coverage, METH_VARARGS, "A layer's coverage on a window."},
    {"behind", behind, METH_VARARGS, "Coverage of the nearer layers on a window."},
    {"over", over, METH_VARARGS, "Composite a blurred layer over the accumulators."},
    {"add_window", add_window, METH_VARARGS, "Add a blurred piece into a frame-sized sum."},
    {"over_boxes", over_boxes, METH_VARARGS, "Composite a sum of pieces on their boxes."},
    {"pair", pair, METH_VARARGS, "Colour and coverage as a two-channel window."},
    {"dilate_rows", dilate_rows, METH_VARARGS, "Binary dilation by a row-run element."},
    {"pieces", pieces, METH_VARARGS, "A layer support's pieces, filtered one by one."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ckernel",
                                    "Ray casting and texturing kernel.", -1, methods};

PyMODINIT_FUNC PyInit__ckernel(void) {
    init_tables();
#ifdef HAVE_CLONES
    __builtin_cpu_init();
    CPU_AVX2 = __builtin_cpu_supports("avx2");
#endif
    return PyModule_Create(&module);
}
