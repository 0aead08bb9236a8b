/*
 * One-pass region sums of the paper's focus measure (sum of absolute differences
 * between neighbouring pixels) for uint8 and uint16 images.
 *
 * region_sad(images, row_edges, col_edges, lag, dark, sat, max_clipped_fraction)
 *     -> (sharpness, clipped, bad)
 *
 *   images     (n, H, W) ndarray or sequence of n (H, W) ndarrays, all uint8 or all
 *              uint16, same shape, unit stride along x (any row and image strides)
 *   row_edges  (rows + 1,) intp ndarray, region row boundaries (0 ... H)
 *   col_edges  (cols + 1,) intp ndarray, region column boundaries (0 ... W)
 *   lag        row lag of the vertical pairs: 1 (sad) or 2 (sad_interlaced)
 *   dark, sat  a pixel is "clipped" when v <= dark or v >= sat
 *
 *   sharpness  (n, rows, cols) float64: horizontal pairs (x, x+1) and vertical pairs
 *              (y, y+lag) whose both pixels lie in the region
 *   clipped    (n, rows, cols) float64: number of clipped pixels per region
 *   bad        (rows, cols) bool: more than max_clipped_fraction of a region's pixels
 *              clipped in any image
 *
 * classify(sharpness, floor, bad, min_margin) -> (labels, margin)
 *
 *   The labelling rule shared by every measure (see focusnav.perception._depth).
 *
 * Differences are taken in int, so uint8 cannot wrap. The inner loops are written in
 * the shape gcc -O3 turns into packed sum-of-absolute-differences instructions
 * (psadbw on x86-64; gcc has the same sum-of-absolute-differences pattern for aarch64
 * NEON); plain C99, no intrinsics.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- uint8 loops */
/* Unrolling matters here: a region row is only a few vector iterations long (80 bytes
 * for the paper's frame), so loop overhead is a large share of the time (about -25 % with it). */
static uint32_t sad_u8(const uint8_t *restrict a, const uint8_t *restrict b, npy_intp n)
{
    uint32_t s = 0;
#pragma GCC unroll 2
    for (npy_intp i = 0; i < n; i++)
        s += (uint32_t)abs((int)a[i] - (int)b[i]);
    return s;
}

/* Pixels with v <= dark or v >= sat: (v - (dark + 1)) mod 256 >= sat - dark - 1. */
static uint32_t clip_u8(const uint8_t *restrict a, npy_intp n, uint8_t lo, uint32_t range)
{
    uint32_t s = 0;
    for (npy_intp i = 0; i < n; i++)
        s += (uint32_t)((uint8_t)(a[i] - lo)) >= range;
    return s;
}

static void minmax_u8(const uint8_t *restrict a, npy_intp n, long *mn, long *mx)
{
    uint8_t lo = 255, hi = 0;
    for (npy_intp i = 0; i < n; i++) {
        const uint8_t v = a[i];
        lo = v < lo ? v : lo;
        hi = v > hi ? v : hi;
    }
    *mn = lo;
    *mx = hi;
}

/* --------------------------------------------------------------- uint16 loops */
static uint64_t sad_u16(const uint16_t *restrict a, const uint16_t *restrict b, npy_intp n)
{
    uint64_t s = 0;
    for (npy_intp i = 0; i < n; i++)
        s += (uint32_t)abs((int32_t)a[i] - (int32_t)b[i]);
    return s;
}

static uint32_t clip_u16(const uint16_t *restrict a, npy_intp n, uint16_t lo, uint32_t range)
{
    uint32_t s = 0;
    for (npy_intp i = 0; i < n; i++)
        s += (uint32_t)((uint16_t)(a[i] - lo)) >= range;
    return s;
}

static void minmax_u16(const uint16_t *restrict a, npy_intp n, long *mn, long *mx)
{
    uint16_t lo = 65535, hi = 0;
    for (npy_intp i = 0; i < n; i++) {
        const uint16_t v = a[i];
        lo = v < lo ? v : lo;
        hi = v > hi ? v : hi;
    }
    *mn = lo;
    *mx = hi;
}

/* ------------------------------------------------------------- one image */
typedef struct {
    const char *base;
    npy_intp row_stride;
} image_t;

typedef struct {
    const npy_intp *re, *ce;
    int rows, cols, lag;
    long dark, sat;   /* clipped: v <= dark or v >= sat */
    long lo, range;   /* the same as one unsigned compare: (v - lo) mod 2^bits >= range */
    int all_clipped;  /* range <= 0: every pixel is clipped */
} plan_t;

/* The uint8 path is the hot one: it is kept free of per-pixel branches and dtype tests so
 * that each region row is three tight loops (horizontal SAD, vertical SAD and, only in
 * rows holding a clipped pixel, the clipped count). */
static void one_image_u8(image_t im, const plan_t *pl, uint64_t *acc, uint64_t *cnt,
                         double *sharp_out, double *clip_out)
{
    const npy_intp *re = pl->re, *ce = pl->ce;
    const int cols = pl->cols;
    const npy_intp width = ce[cols];
    for (int r = 0; r < pl->rows; r++) {
        const npy_intp y0 = re[r], y1 = re[r + 1];
        memset(acc, 0, sizeof(uint64_t) * (size_t)cols);
        memset(cnt, 0, sizeof(uint64_t) * (size_t)cols);
        for (npy_intp y = y0; y < y1; y++) {
            const uint8_t *p = (const uint8_t *)(im.base + y * im.row_stride);
            /* Horizontal pairs (x, x+1), x0 <= x < x1 - 1: summed over the full region
             * width (a multiple of the vector length in the common case) minus the one
             * pair that straddles the right edge, which keeps the loop free of a tail. */
            for (int c = 0; c < cols - 1; c++) {
                const npy_intp x0 = ce[c], w = ce[c + 1] - x0;
                acc[c] += sad_u8(p + x0 + 1, p + x0, w) -
                          (uint32_t)abs((int)p[x0 + w] - (int)p[x0 + w - 1]);
            }
            acc[cols - 1] += sad_u8(p + ce[cols - 1] + 1, p + ce[cols - 1],
                                    width - ce[cols - 1] - 1);
            if (y + pl->lag < y1) {
                const uint8_t *q = p + pl->lag * im.row_stride;
                for (int c = 0; c < cols; c++) {
                    const npy_intp x0 = ce[c];
                    acc[c] += sad_u8(q + x0, p + x0, ce[c + 1] - x0);
                }
            }
            /* A row with no clipped pixel (the usual case) skips the per-region count; the
             * min/max pass runs after the sums, while the row is still in L1. */
            if (!pl->all_clipped) {
                long mn, mx;
                minmax_u8(p, width, &mn, &mx);
                if (mn <= pl->dark || mx >= pl->sat)
                    for (int c = 0; c < cols; c++)
                        cnt[c] += clip_u8(p + ce[c], ce[c + 1] - ce[c], (uint8_t)pl->lo,
                                          (uint32_t)pl->range);
            }
        }
        for (int c = 0; c < cols; c++) {
            sharp_out[r * cols + c] = (double)acc[c];
            clip_out[r * cols + c] = pl->all_clipped ? (double)((y1 - y0) * (ce[c + 1] - ce[c]))
                                                     : (double)cnt[c];
        }
    }
}

static void one_image_u16(image_t im, const plan_t *pl, uint64_t *acc, uint64_t *cnt,
                          double *sharp_out, double *clip_out)
{
    const npy_intp *re = pl->re, *ce = pl->ce;
    const int cols = pl->cols;
    const npy_intp width = ce[cols];
    for (int r = 0; r < pl->rows; r++) {
        const npy_intp y0 = re[r], y1 = re[r + 1];
        memset(acc, 0, sizeof(uint64_t) * (size_t)cols);
        memset(cnt, 0, sizeof(uint64_t) * (size_t)cols);
        for (npy_intp y = y0; y < y1; y++) {
            const uint16_t *p = (const uint16_t *)(im.base + y * im.row_stride);
            const int has_v = (y + pl->lag < y1);
            const uint16_t *q =
                has_v ? (const uint16_t *)(im.base + (y + pl->lag) * im.row_stride) : p;
            long mn = 0, mx = 0;
            if (!pl->all_clipped) minmax_u16(p, width, &mn, &mx);
            const int count = !pl->all_clipped && (mn <= pl->dark || mx >= pl->sat);
            for (int c = 0; c < cols; c++) {
                const npy_intp x0 = ce[c], w = ce[c + 1] - x0;
                acc[c] += sad_u16(p + x0 + 1, p + x0, w - 1);
                if (has_v) acc[c] += sad_u16(q + x0, p + x0, w);
                if (count)
                    cnt[c] += clip_u16(p + x0, w, (uint16_t)pl->lo, (uint32_t)pl->range);
            }
        }
        for (int c = 0; c < cols; c++) {
            sharp_out[r * cols + c] = (double)acc[c];
            clip_out[r * cols + c] = pl->all_clipped ? (double)((y1 - y0) * (ce[c + 1] - ce[c]))
                                                     : (double)cnt[c];
        }
    }
}

static void make_plan(plan_t *pl, int is16, long dark, long sat)
{
    const long full = is16 ? 65536L : 256L;
    if (sat > full) sat = full; /* v >= full never holds: no saturated pixels */
    if (dark < -1) dark = -1;   /* v <= -1 never holds: no dark pixels */
    pl->dark = dark;
    pl->sat = sat;
    pl->lo = dark + 1;
    pl->range = sat - dark - 1;
    pl->all_clipped = 0;
    if (pl->range <= 0) pl->all_clipped = 1, pl->range = 0;
}

/* ------------------------------------------------------------- Python glue */
static PyObject *region_sad(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *seq_in;
    PyArrayObject *re_arr, *ce_arr;
    int lag;
    long dark, sat;
    double max_frac;
    if (!PyArg_ParseTuple(args, "OO!O!illd", &seq_in, &PyArray_Type, &re_arr, &PyArray_Type,
                          &ce_arr, &lag, &dark, &sat, &max_frac))
        return NULL;
    if (PyArray_TYPE(re_arr) != NPY_INTP || PyArray_TYPE(ce_arr) != NPY_INTP ||
        PyArray_NDIM(re_arr) != 1 || PyArray_NDIM(ce_arr) != 1 ||
        !PyArray_IS_C_CONTIGUOUS(re_arr) || !PyArray_IS_C_CONTIGUOUS(ce_arr)) {
        PyErr_SetString(PyExc_TypeError, "region_sad: edges must be 1-D contiguous intp arrays");
        return NULL;
    }
    if (lag < 1) {
        PyErr_SetString(PyExc_ValueError, "region_sad: lag must be >= 1");
        return NULL;
    }
    const int rows = (int)PyArray_DIM(re_arr, 0) - 1, cols = (int)PyArray_DIM(ce_arr, 0) - 1;
    const npy_intp *re = (const npy_intp *)PyArray_DATA(re_arr);
    const npy_intp *ce = (const npy_intp *)PyArray_DATA(ce_arr);
    if (rows < 1 || cols < 1) {
        PyErr_SetString(PyExc_ValueError, "region_sad: need at least one region");
        return NULL;
    }

    /* Either an (n, H, W) array (no per-image Python objects at all) or a sequence of
     * (H, W) arrays. */
    PyObject *seq = NULL;
    PyObject **items = NULL;
    PyArrayObject *arr3 = NULL;
    Py_ssize_t n;
    if (PyArray_Check(seq_in) && PyArray_NDIM((PyArrayObject *)seq_in) == 3) {
        arr3 = (PyArrayObject *)seq_in;
        n = PyArray_DIM(arr3, 0);
    } else {
        seq = PySequence_Fast(seq_in, "region_sad: images must be a sequence or (n, H, W) array");
        if (seq == NULL) return NULL;
        n = PySequence_Fast_GET_SIZE(seq);
        items = PySequence_Fast_ITEMS(seq);
    }
    if (n < 1) {
        Py_XDECREF(seq);
        PyErr_SetString(PyExc_ValueError, "region_sad: no images");
        return NULL;
    }
    image_t *ims = (image_t *)malloc(sizeof(image_t) * (size_t)n);
    uint64_t *acc = (uint64_t *)malloc(sizeof(uint64_t) * 2 * (size_t)cols);
    if (ims == NULL || acc == NULL) {
        free(ims);
        free(acc);
        Py_XDECREF(seq);
        return PyErr_NoMemory();
    }
    int type = -1;
    npy_intp h = 0, w = 0;
    if (arr3 != NULL) {
        type = PyArray_TYPE(arr3);
        h = PyArray_DIM(arr3, 1);
        w = PyArray_DIM(arr3, 2);
        if ((type != NPY_UINT8 && type != NPY_UINT16) ||
            PyArray_STRIDE(arr3, 2) != PyArray_ITEMSIZE(arr3))
            goto bad_image;
        for (Py_ssize_t k = 0; k < n; k++) {
            ims[k].base = (const char *)PyArray_DATA(arr3) + k * PyArray_STRIDE(arr3, 0);
            ims[k].row_stride = PyArray_STRIDE(arr3, 1);
        }
    }
    for (Py_ssize_t k = 0; arr3 == NULL && k < n; k++) {
        PyObject *o = items[k];
        if (!PyArray_Check(o)) goto bad_image;
        PyArrayObject *a = (PyArrayObject *)o;
        const int t = PyArray_TYPE(a);
        if (PyArray_NDIM(a) != 2 || (t != NPY_UINT8 && t != NPY_UINT16)) goto bad_image;
        if (k == 0) type = t, h = PyArray_DIM(a, 0), w = PyArray_DIM(a, 1);
        if (t != type || PyArray_DIM(a, 0) != h || PyArray_DIM(a, 1) != w) goto bad_image;
        if (PyArray_STRIDE(a, 1) != PyArray_ITEMSIZE(a)) goto bad_image;
        ims[k].base = (const char *)PyArray_DATA(a);
        ims[k].row_stride = PyArray_STRIDE(a, 0);
    }
    if (re[0] != 0 || re[rows] != h || ce[0] != 0 || ce[cols] != w) {
        PyErr_SetString(PyExc_ValueError, "region_sad: edges do not span the image");
        goto fail;
    }
    for (int r = 0; r < rows; r++)
        if (re[r + 1] - re[r] < 1) {
            PyErr_SetString(PyExc_ValueError, "region_sad: empty region row");
            goto fail;
        }
    for (int c = 0; c < cols; c++)
        if (ce[c + 1] - ce[c] < 1) {
            PyErr_SetString(PyExc_ValueError, "region_sad: empty region column");
            goto fail;
        }

    npy_intp dims[3] = {n, rows, cols};
    PyArrayObject *sharp = (PyArrayObject *)PyArray_SimpleNew(3, dims, NPY_FLOAT64);
    PyArrayObject *clip = (PyArrayObject *)PyArray_SimpleNew(3, dims, NPY_FLOAT64);
    PyArrayObject *bad = (PyArrayObject *)PyArray_SimpleNew(2, dims + 1, NPY_BOOL);
    if (sharp == NULL || clip == NULL || bad == NULL) {
        Py_XDECREF(sharp);
        Py_XDECREF(clip);
        Py_XDECREF(bad);
        goto fail;
    }
    double *sp = (double *)PyArray_DATA(sharp), *cp = (double *)PyArray_DATA(clip);
    npy_bool *bp = (npy_bool *)PyArray_DATA(bad);
    const int is16 = (type == NPY_UINT16);
    plan_t plan = {re, ce, rows, cols, lag, 0, 0, 0, 0, 0};
    make_plan(&plan, is16, dark, sat);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < n; k++) {
        if (is16)
            one_image_u16(ims[k], &plan, acc, acc + cols, sp + k * rows * cols,
                          cp + k * rows * cols);
        else
            one_image_u8(ims[k], &plan, acc, acc + cols, sp + k * rows * cols,
                         cp + k * rows * cols);
    }
    for (int r = 0; r < rows; r++)
        for (int c = 0; c < cols; c++) {
            const double limit = max_frac * (double)((re[r + 1] - re[r]) * (ce[c + 1] - ce[c]));
            npy_bool b = 0;
            for (Py_ssize_t k = 0; k < n; k++)
                b |= cp[(k * rows + r) * cols + c] > limit;
            bp[r * cols + c] = b;
        }
    Py_END_ALLOW_THREADS
    free(ims);
    free(acc);
    Py_XDECREF(seq);
    PyArray_CLEARFLAGS(sharp, NPY_ARRAY_WRITEABLE); /* becomes DepthMap.sharpness */
    return Py_BuildValue("NNN", (PyObject *)sharp, (PyObject *)clip, (PyObject *)bad);

bad_image:
    PyErr_SetString(PyExc_TypeError,
                    "region_sad: images must be 2-D uint8 or uint16 arrays of one dtype and "
                    "shape, with unit stride along x");
fail:
    free(ims);
    free(acc);
    Py_XDECREF(seq);
    return NULL;
}

/* classify(sharpness, floor, bad, min_margin[, floor_scale]) -> (labels, margin)
 * A cell's floor for image k is floor_scale * floor[k] (floor broadcast over k if 2-D). */
static PyObject *classify(PyObject *self, PyObject *args)
{
    (void)self;
    PyArrayObject *sh, *fl, *bd;
    double min_margin, scale = 1.0;
    if (!PyArg_ParseTuple(args, "O!O!O!d|d", &PyArray_Type, &sh, &PyArray_Type, &fl,
                          &PyArray_Type, &bd, &min_margin, &scale))
        return NULL;
    if (PyArray_NDIM(sh) != 3 || PyArray_TYPE(sh) != NPY_FLOAT64 ||
        !PyArray_IS_C_CONTIGUOUS(sh)) {
        PyErr_SetString(PyExc_TypeError, "classify: sharpness must be (n, rows, cols) float64");
        return NULL;
    }
    const npy_intp n = PyArray_DIM(sh, 0), cells = PyArray_DIM(sh, 1) * PyArray_DIM(sh, 2);
    const npy_intp fsize = PyArray_SIZE(fl);
    if (PyArray_TYPE(fl) != NPY_FLOAT64 || !PyArray_IS_C_CONTIGUOUS(fl) ||
        (fsize != cells && fsize != n * cells)) {
        PyErr_SetString(PyExc_TypeError,
                        "classify: floor must be float64 (rows, cols) or (n, rows, cols)");
        return NULL;
    }
    if (PyArray_TYPE(bd) != NPY_BOOL || !PyArray_IS_C_CONTIGUOUS(bd) || PyArray_SIZE(bd) != cells) {
        PyErr_SetString(PyExc_TypeError, "classify: bad must be bool (rows, cols)");
        return NULL;
    }
    if (n < 2 || n > 127) {
        PyErr_SetString(PyExc_ValueError, "classify: need 2..127 images");
        return NULL;
    }
    npy_intp dims[2] = {PyArray_DIM(sh, 1), PyArray_DIM(sh, 2)};
    PyArrayObject *lab = (PyArrayObject *)PyArray_SimpleNew(2, dims, NPY_INT8);
    PyArrayObject *mar = (PyArrayObject *)PyArray_SimpleNew(2, dims, NPY_FLOAT64);
    if (lab == NULL || mar == NULL) {
        Py_XDECREF(lab);
        Py_XDECREF(mar);
        return NULL;
    }
    const double *s = (const double *)PyArray_DATA(sh), *f = (const double *)PyArray_DATA(fl);
    const npy_bool *b = (const npy_bool *)PyArray_DATA(bd);
    int8_t *lp = (int8_t *)PyArray_DATA(lab);
    double *mp = (double *)PyArray_DATA(mar);
    const npy_intp fstep = (fsize == cells) ? 0 : cells;
    for (npy_intp i = 0; i < cells; i++) {
        int invalid = b[i] != 0, all_below = 1;
        npy_intp win = 0;
        double best = -INFINITY, runner = -INFINITY;
        for (npy_intp k = 0; k < n; k++) {
            const double v = s[k * cells + i];
            if (!(v - v == 0.0)) invalid = 1; /* nan or +-inf */
            if (!(v < scale * f[k * fstep + i])) all_below = 0;
            if (v > best) {
                runner = best;
                best = v;
                win = k; /* strict: a tie keeps the nearer focus */
            } else if (v > runner) {
                runner = v;
            }
        }
        if (invalid) {
            lp[i] = -2;
            mp[i] = NAN;
            continue;
        }
        const double m = best / runner; /* inf if runner is 0, nan if both are */
        mp[i] = m;
        lp[i] = (all_below || !(m >= min_margin)) ? (int8_t)-1 : (int8_t)(n - 1 - win);
    }
    /* Read-only: they become DepthMap.labels and .margin. */
    PyArray_CLEARFLAGS(lab, NPY_ARRAY_WRITEABLE);
    PyArray_CLEARFLAGS(mar, NPY_ARRAY_WRITEABLE);
    return Py_BuildValue("NN", (PyObject *)lab, (PyObject *)mar);
}

static PyMethodDef methods[] = {
    {"region_sad", region_sad, METH_VARARGS,
     "region_sad(images, row_edges, col_edges, lag, dark, sat, max_clipped_fraction)"
     " -> (sharpness, clipped, bad)"},
    {"classify", classify, METH_VARARGS,
     "classify(sharpness, floor, bad, min_margin) -> (labels, margin)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_sadkernel",
    "C kernel: one-pass region sums of absolute neighbour differences (uint8/uint16).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__sadkernel(void)
{
    import_array();
    return PyModule_Create(&module);
}
