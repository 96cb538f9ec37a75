/* The compiled kernels of collabslam.merge (search, hough, fit, and the evidence counts),
 * built ahead of time when the package is installed (a CPython extension, no numba: a
 * merge need not pay numba's start-up, about a second per process). The algorithms are
 * documented in the Python modules that wrap these functions (search.py, hough.py,
 * fit.py, evidence.py); this file repeats the arithmetic of the earlier numba kernels
 * operation for operation, so the results are bit-identical to them. Build flags keep
 * floating point strict (no contraction to FMA).
 *
 * Arrays arrive through the buffer protocol (numpy arrays, C-contiguous, of the dtypes the
 * wrappers pass); outputs are written into arrays the wrappers allocate.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* floor(x) as an integer for the table lookups: exactly (int64_t)floor(x) for every finite
 * |x| < 2^63 (truncation towards zero, one less when that rounded up), inline instead of a
 * call to libm's floor, which the compiler cannot inline without SSE4.1. */
static inline int64_t ifloor(double x) {
    int64_t i = (int64_t)x;
    return i - ((double)i > x);
}

/* -- buffers ------------------------------------------------------------------------ */

typedef struct {
    Py_buffer view;
    int held;
} Buf;

static int get(PyObject *obj, Buf *b, Py_ssize_t itemsize, int ndim, int writable,
               const char *what) {
    int flags = PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) {
        return -1;
    }
    b->held = 1;
    if (b->view.itemsize != itemsize || b->view.ndim != ndim) {
        PyErr_Format(PyExc_TypeError,
                     "%s: expected a %d-d C-contiguous array of %zd-byte items", what,
                     ndim, itemsize);
        return -1;
    }
    return 0;
}

static void release(Buf *bufs, int n) {
    for (int i = 0; i < n; i++) {
        if (bufs[i].held) {
            PyBuffer_Release(&bufs[i].view);
            bufs[i].held = 0;
        }
    }
}

#define LEN(b) ((b).view.shape[0])
#define ROWS(b) ((b).view.shape[0])
#define COLS(b) ((b).view.shape[1])

/* -- search: tables and scores -------------------------------------------------------- */

static PyObject *py_wall_lut(PyObject *self, PyObject *args) {
    PyObject *o_dt, *o_cls, *o_out;
    double reach, clear, scale;
    long penalty;
    if (!PyArg_ParseTuple(args, "OOdddlO", &o_dt, &o_cls, &reach, &clear, &scale, &penalty,
                          &o_out)) {
        return NULL;
    }
    Buf b[3];
    memset(b, 0, sizeof b);
    if (get(o_dt, &b[0], 4, 2, 0, "dt") < 0 || get(o_cls, &b[1], 1, 2, 0, "cls") < 0 ||
        get(o_out, &b[2], 1, 2, 1, "out") < 0) {
        release(b, 3);
        return NULL;
    }
    Py_ssize_t h = ROWS(b[0]), w = COLS(b[0]);
    if (ROWS(b[1]) != h || COLS(b[1]) != w || ROWS(b[2]) != h || COLS(b[2]) != w) {
        release(b, 3);
        PyErr_SetString(PyExc_ValueError, "dt, cls and out must have one shape");
        return NULL;
    }
    const float *dt = (const float *)b[0].view.buf;
    const uint8_t *cls = (const uint8_t *)b[1].view.buf;
    int8_t *out = (int8_t *)b[2].view.buf;
    for (Py_ssize_t i = 0; i < h * w; i++) {
        double d = (double)dt[i];
        int8_t v = 0;
        if (cls[i] == 1 && d > clear) {
            v = (int8_t)penalty;
        } else if (d < reach) {
            /* the argument is > 0 (0 <= d < reach): truncation is floor, inline */
            v = (int8_t)(int64_t)((1.0 - d / reach) * scale + 0.5);
        }
        out[i] = v;
    }
    release(b, 3);
    Py_RETURN_NONE;
}

/* Sum of lut at the points moved by one pose q = R(phi)(p - u) + v (see search.py). */
static double score_one(const int8_t *lut, Py_ssize_t h, Py_ssize_t w, const double *xs,
                        const double *ys, Py_ssize_t n, double c, double s, double ux,
                        double uy, double vx, double vy) {
    int64_t acc = 0; /* a sum of int8 values: exact, and the same as summing doubles */
    for (Py_ssize_t i = 0; i < n; i++) {
        double dx = xs[i] - ux;
        double dy = ys[i] - uy;
        int64_t col = ifloor(c * dx - s * dy + vx);
        int64_t row = ifloor(s * dx + c * dy + vy);
        if (0 <= row && row < h && 0 <= col && col < w) {
            acc += lut[row * w + col];
        }
    }
    return (double)acc;
}

static double score_pose(const int8_t *lut, Py_ssize_t h, Py_ssize_t w, const double *xs,
                         const double *ys, Py_ssize_t n, double cx, double cy, double theta,
                         double tx, double ty, int inverse) {
    double c = cos(theta);
    double s = sin(theta);
    if (inverse) {
        return score_one(lut, h, w, xs, ys, n, c, -s, tx, ty, cx, cy);
    }
    return score_one(lut, h, w, xs, ys, n, c, s, cx, cy, tx, ty);
}

static PyObject *py_score_poses(PyObject *self, PyObject *args) {
    PyObject *o_lut, *o_xs, *o_ys, *o_th, *o_tx, *o_ty, *o_out;
    double cx, cy;
    int inverse;
    if (!PyArg_ParseTuple(args, "OOOddOOOpO", &o_lut, &o_xs, &o_ys, &cx, &cy, &o_th, &o_tx,
                          &o_ty, &inverse, &o_out)) {
        return NULL;
    }
    Buf b[7];
    memset(b, 0, sizeof b);
    if (get(o_lut, &b[0], 1, 2, 0, "lut") < 0 || get(o_xs, &b[1], 8, 1, 0, "xs") < 0 ||
        get(o_ys, &b[2], 8, 1, 0, "ys") < 0 || get(o_th, &b[3], 8, 1, 0, "thetas") < 0 ||
        get(o_tx, &b[4], 8, 1, 0, "txs") < 0 || get(o_ty, &b[5], 8, 1, 0, "tys") < 0 ||
        get(o_out, &b[6], 8, 1, 1, "out") < 0) {
        release(b, 7);
        return NULL;
    }
    Py_ssize_t n = LEN(b[1]), p = LEN(b[3]);
    if (LEN(b[2]) != n || LEN(b[4]) != p || LEN(b[5]) != p || LEN(b[6]) != p) {
        release(b, 7);
        PyErr_SetString(PyExc_ValueError, "point and pose arrays of unequal lengths");
        return NULL;
    }
    const int8_t *lut = (const int8_t *)b[0].view.buf;
    const double *xs = b[1].view.buf, *ys = b[2].view.buf, *th = b[3].view.buf;
    const double *tx = b[4].view.buf, *ty = b[5].view.buf;
    double *out = b[6].view.buf;
    Py_ssize_t h = ROWS(b[0]), w = COLS(b[0]);
    Py_BEGIN_ALLOW_THREADS for (Py_ssize_t k = 0; k < p; k++) {
        out[k] = score_pose(lut, h, w, xs, ys, n, cx, cy, th[k], tx[k], ty[k], inverse);
    }
    Py_END_ALLOW_THREADS release(b, 7);
    Py_RETURN_NONE;
}

/* -- search: the pattern search ------------------------------------------------------- */

static void rotate(const double *xs, const double *ys, Py_ssize_t n, double cx, double cy,
                   double theta, double *rx, double *ry) {
    double c = cos(theta);
    double s = sin(theta);
    for (Py_ssize_t i = 0; i < n; i++) {
        double dx = xs[i] - cx;
        double dy = ys[i] - cy;
        rx[i] = c * dx - s * dy;
        ry[i] = s * dx + c * dy;
    }
}

static double score_shifted(const int8_t *lut, Py_ssize_t h, Py_ssize_t w, const double *rx,
                            const double *ry, Py_ssize_t n, double tx, double ty) {
    int64_t acc = 0; /* as in score_one */
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t col = ifloor(rx[i] + tx);
        int64_t row = ifloor(ry[i] + ty);
        if (0 <= row && row < h && 0 <= col && col < w) {
            acc += lut[row * w + col];
        }
    }
    return (double)acc;
}

#define MAX_MOVES 64

static PyObject *py_pattern(PyObject *self, PyObject *args) {
    PyObject *o_lut, *o_xs, *o_ys, *o_lutb, *o_xa, *o_ya, *o_lutf, *o_xf, *o_yf;
    PyObject *o_gt, *o_gx, *o_gy;
    double cx, cy, theta, tx, ty, step, dtheta, min_step;
    Py_ssize_t moves;
    if (!PyArg_ParseTuple(args, "OOOddOOOOOOddddddnOOO", &o_lut, &o_xs, &o_ys, &cx, &cy,
                          &o_lutb, &o_xa, &o_ya, &o_lutf, &o_xf, &o_yf, &theta, &tx, &ty,
                          &step, &dtheta, &min_step, &moves, &o_gt, &o_gx, &o_gy)) {
        return NULL;
    }
    Buf b[12];
    memset(b, 0, sizeof b);
    if (get(o_lut, &b[0], 1, 2, 0, "lut") < 0 || get(o_xs, &b[1], 8, 1, 0, "xs") < 0 ||
        get(o_ys, &b[2], 8, 1, 0, "ys") < 0 || get(o_lutb, &b[3], 1, 2, 0, "lut_b") < 0 ||
        get(o_xa, &b[4], 8, 1, 0, "xa") < 0 || get(o_ya, &b[5], 8, 1, 0, "ya") < 0 ||
        get(o_lutf, &b[6], 1, 2, 0, "lut_f") < 0 || get(o_xf, &b[7], 8, 1, 0, "xf") < 0 ||
        get(o_yf, &b[8], 8, 1, 0, "yf") < 0 || get(o_gt, &b[9], 8, 1, 0, "gt") < 0 ||
        get(o_gx, &b[10], 8, 1, 0, "gx") < 0 || get(o_gy, &b[11], 8, 1, 0, "gy") < 0) {
        release(b, 12);
        return NULL;
    }
    Py_ssize_t ns = LEN(b[1]), na = LEN(b[4]), nf = LEN(b[7]), m = LEN(b[9]);
    if (LEN(b[2]) != ns || LEN(b[5]) != na || LEN(b[8]) != nf || LEN(b[10]) != m ||
        LEN(b[11]) != m || m > MAX_MOVES || m < 1) {
        release(b, 12);
        PyErr_SetString(PyExc_ValueError, "pattern search: arrays of unequal lengths");
        return NULL;
    }
    const int8_t *lut = b[0].view.buf, *lutb = b[3].view.buf, *lutf = b[6].view.buf;
    Py_ssize_t h = ROWS(b[0]), w = COLS(b[0]);
    Py_ssize_t hb = ROWS(b[3]), wb = COLS(b[3]);
    Py_ssize_t hf = ROWS(b[6]), wf = COLS(b[6]);
    const double *xs = b[1].view.buf, *ys = b[2].view.buf;
    const double *xa = b[4].view.buf, *ya = b[5].view.buf;
    const double *xf = b[7].view.buf, *yf = b[8].view.buf;
    const double *gt = b[9].view.buf, *gx = b[10].view.buf, *gy = b[11].view.buf;
    double *rxs = malloc((size_t)(ns > 0 ? ns : 1) * 2 * sizeof(double));
    double *rxf = malloc((size_t)(nf > 0 ? nf : 1) * 2 * sizeof(double));
    if (rxs == NULL || rxf == NULL) {
        free(rxs);
        free(rxf);
        release(b, 12);
        return PyErr_NoMemory();
    }
    double *rys = rxs + (ns > 0 ? ns : 1), *ryf = rxf + (nf > 0 ? nf : 1);
    double best;
    Py_BEGIN_ALLOW_THREADS;
    best = score_pose(lut, h, w, xs, ys, ns, cx, cy, theta, tx, ty, 0) +
           score_pose(lutb, hb, wb, xa, ya, na, cx, cy, theta, tx, ty, 1) +
           score_pose(lutf, hf, wf, xf, yf, nf, cx, cy, theta, tx, ty, 0);
    double rot_theta = NAN;
    double pt[MAX_MOVES], px[MAX_MOVES], py[MAX_MOVES], scores[MAX_MOVES];
    /* The previous move's poses and scores (and its centre, scored `best`): a pose of the
       new move that equals one of them exactly (same doubles) has that score -- every
       score is a sum of int8 table values, so it is a function of the pose alone -- and
       is not scored again (after a move, 3-5 of the 8 translation neighbours were
       neighbours or the centre before). */
    double qt[MAX_MOVES + 1], qx[MAX_MOVES + 1], qy[MAX_MOVES + 1], qs[MAX_MOVES + 1];
    int known[MAX_MOVES];
    Py_ssize_t nq = 0;
    while (step >= min_step) {
        nq = 0; /* a new step size: no pose of the last one recurs (in general) */
        for (Py_ssize_t move = 0; move < moves; move++) {
            for (Py_ssize_t k = 0; k < m; k++) {
                pt[k] = theta + gt[k] * dtheta;
                px[k] = tx + gx[k] * step;
                py[k] = ty + gy[k] * step;
                known[k] = 0;
                for (Py_ssize_t j = 0; j < nq; j++) {
                    if (qt[j] == pt[k] && qx[j] == px[k] && qy[j] == py[k]) {
                        scores[k] = qs[j];
                        known[k] = 1;
                        break;
                    }
                }
            }
            if (theta != rot_theta) {
                rotate(xs, ys, ns, cx, cy, theta, rxs, rys);
                rotate(xf, yf, nf, cx, cy, theta, rxf, ryf);
                rot_theta = theta;
            }
            for (Py_ssize_t k = 0; k < m; k++) {
                if (!known[k]) {
                    scores[k] =
                        score_pose(lutb, hb, wb, xa, ya, na, cx, cy, pt[k], px[k], py[k], 1);
                }
            }
            for (Py_ssize_t k = 0; k < m; k++) {
                if (known[k]) {
                    continue;
                }
                if (pt[k] == theta) {
                    scores[k] += score_shifted(lut, h, w, rxs, rys, ns, px[k], py[k]);
                    scores[k] += score_shifted(lutf, hf, wf, rxf, ryf, nf, px[k], py[k]);
                } else {
                    scores[k] += score_pose(lut, h, w, xs, ys, ns, cx, cy, pt[k], px[k], py[k], 0);
                    scores[k] +=
                        score_pose(lutf, hf, wf, xf, yf, nf, cx, cy, pt[k], px[k], py[k], 0);
                }
            }
            Py_ssize_t k = 0; /* argmax: the first maximum (NaN first, as numpy's) */
            for (Py_ssize_t j = 1; j < m; j++) {
                if (isnan(scores[k])) {
                    break;
                }
                if (scores[j] > scores[k] || isnan(scores[j])) {
                    k = j;
                }
            }
            if (scores[k] <= best + 1e-9) {
                break;
            }
            for (Py_ssize_t j = 0; j < m; j++) {
                qt[j] = pt[j];
                qx[j] = px[j];
                qy[j] = py[j];
                qs[j] = scores[j];
            }
            qt[m] = theta;
            qx[m] = tx;
            qy[m] = ty;
            qs[m] = best;
            nq = m + 1;
            best = scores[k];
            theta = theta + gt[k] * dtheta;
            tx = tx + gx[k] * step;
            ty = ty + gy[k] * step;
        }
        step /= 2.0;
        dtheta /= 2.0;
    }
    Py_END_ALLOW_THREADS;
    free(rxs);
    free(rxf);
    release(b, 12);
    return Py_BuildValue("(dddd)", best, theta, tx, ty);
}

/* -- hough ---------------------------------------------------------------------------- */

static PyObject *py_spectrum(PyObject *self, PyObject *args) {
    PyObject *o_xs, *o_ys, *o_ang, *o_out;
    double rmax;
    if (!PyArg_ParseTuple(args, "OOOdO", &o_xs, &o_ys, &o_ang, &rmax, &o_out)) {
        return NULL;
    }
    Buf b[4];
    memset(b, 0, sizeof b);
    if (get(o_xs, &b[0], 8, 1, 0, "xs") < 0 || get(o_ys, &b[1], 8, 1, 0, "ys") < 0 ||
        get(o_ang, &b[2], 8, 1, 0, "angles") < 0 || get(o_out, &b[3], 8, 1, 1, "out") < 0) {
        release(b, 4);
        return NULL;
    }
    Py_ssize_t n = LEN(b[0]), na = LEN(b[2]);
    if (LEN(b[1]) != n || LEN(b[3]) != na || !(rmax >= 0.0) || rmax > 1e9) {
        release(b, 4);
        PyErr_SetString(PyExc_ValueError, "spectrum: bad lengths or radius");
        return NULL;
    }
    const double *xs = b[0].view.buf, *ys = b[1].view.buf, *ang = b[2].view.buf;
    double *out = b[3].view.buf;
    Py_ssize_t nrho = (Py_ssize_t)(2.0 * rmax) + 3;
    /* an integer histogram: the counts (and their squares and sum, in the same order) are
       the same as a double histogram's */
    int32_t *hist = malloc((size_t)nrho * sizeof(int32_t));
    if (hist == NULL) {
        release(b, 4);
        return PyErr_NoMemory();
    }
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS;
    for (Py_ssize_t k = 0; k < na && !bad; k++) {
        double c = cos(ang[k]);
        double s = sin(ang[k]);
        memset(hist, 0, (size_t)nrho * sizeof(int32_t));
        for (Py_ssize_t i = 0; i < n; i++) {
            /* the argument is >= 1 for centred points (|rho| <= rmax): truncation is floor */
            Py_ssize_t j = (Py_ssize_t)(xs[i] * c + ys[i] * s + rmax + 1.0);
            if (j < 0 || j >= nrho) {
                bad = 1;
                break;
            }
            hist[j] += 1;
        }
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < nrho; j++) {
            double v = (double)hist[j];
            acc += v * v;
        }
        out[k] = acc;
    }
    Py_END_ALLOW_THREADS;
    free(hist);
    release(b, 4);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "spectrum: a point lies farther than rmax");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* -- fit ------------------------------------------------------------------------------ */

/* Bilinear distance at (x, y) (cell centres at +0.5) and the interpolant's gradient. */
static int sample(const float *dt, Py_ssize_t h, Py_ssize_t w, double x, double y, double *d,
                  double *gx, double *gy) {
    double u = x - 0.5;
    double v = y - 0.5;
    if (u < 0.0 || v < 0.0) {
        return 0;
    }
    Py_ssize_t c0 = (Py_ssize_t)u;
    Py_ssize_t r0 = (Py_ssize_t)v;
    if (c0 >= w - 1 || r0 >= h - 1) {
        return 0;
    }
    double fx = u - (double)c0;
    double fy = v - (double)r0;
    double d00 = (double)dt[r0 * w + c0];
    double d01 = (double)dt[r0 * w + c0 + 1];
    double d10 = (double)dt[(r0 + 1) * w + c0];
    double d11 = (double)dt[(r0 + 1) * w + c0 + 1];
    *d = (1.0 - fy) * ((1.0 - fx) * d00 + fx * d01) + fy * ((1.0 - fx) * d10 + fx * d11);
    *gx = (1.0 - fy) * (d01 - d00) + fy * (d11 - d10);
    *gy = (1.0 - fx) * (d10 - d00) + fx * (d11 - d01);
    return 1;
}

static PyObject *py_normal_equations(PyObject *self, PyObject *args) {
    PyObject *o_dt, *o_cls, *o_xs, *o_ys;
    double theta, tx, ty, cx, cy, radius;
    int inverse;
    if (!PyArg_ParseTuple(args, "OOOOddddddp", &o_dt, &o_cls, &o_xs, &o_ys, &theta, &tx, &ty,
                          &cx, &cy, &radius, &inverse)) {
        return NULL;
    }
    Buf b[4];
    memset(b, 0, sizeof b);
    if (get(o_dt, &b[0], 4, 2, 0, "dt") < 0 || get(o_cls, &b[1], 1, 2, 0, "cls") < 0 ||
        get(o_xs, &b[2], 8, 1, 0, "xs") < 0 || get(o_ys, &b[3], 8, 1, 0, "ys") < 0) {
        release(b, 4);
        return NULL;
    }
    Py_ssize_t h = ROWS(b[1]), w = COLS(b[1]), n = LEN(b[2]);
    if (ROWS(b[0]) != h || COLS(b[0]) != w || LEN(b[3]) != n) {
        release(b, 4);
        PyErr_SetString(PyExc_ValueError, "normal equations: unequal shapes");
        return NULL;
    }
    const float *dt = b[0].view.buf;
    const uint8_t *cls = b[1].view.buf;
    const double *xs = b[2].view.buf, *ys = b[3].view.buf;
    double co = cos(theta);
    double si = sin(theta);
    double hh[9] = {0.0}, g[3] = {0.0};
    Py_ssize_t cnt = 0;
    double sse = 0.0;
    for (Py_ssize_t k = 0; k < n; k++) {
        double ax = 0.0, ay = 0.0, px = 0.0, py = 0.0, qx, qy;
        if (inverse) {
            ax = xs[k] - tx;
            ay = ys[k] - ty;
            qx = co * ax + si * ay + cx;
            qy = -si * ax + co * ay + cy;
        } else {
            px = xs[k] - cx;
            py = ys[k] - cy;
            qx = co * px - si * py + tx;
            qy = si * px + co * py + ty;
        }
        if (qx < 0.0 || qy < 0.0 || qx >= (double)w || qy >= (double)h ||
            cls[(Py_ssize_t)qy * w + (Py_ssize_t)qx] == 0) {
            continue;
        }
        double d, gx, gy;
        if (!sample(dt, h, w, qx, qy, &d, &gx, &gy) || d >= radius) {
            continue;
        }
        double jac[3];
        if (inverse) {
            jac[0] = gx * (-si * ax + co * ay) + gy * (-co * ax - si * ay);
            jac[1] = -(gx * co - gy * si);
            jac[2] = -(gx * si + gy * co);
        } else {
            jac[0] = gx * (-si * px - co * py) + gy * (co * px - si * py);
            jac[1] = gx;
            jac[2] = gy;
        }
        for (int a = 0; a < 3; a++) {
            g[a] += jac[a] * d;
            for (int c = 0; c < 3; c++) {
                hh[3 * a + c] += jac[a] * jac[c];
            }
        }
        cnt += 1;
        sse += d * d;
    }
    release(b, 4);
    return Py_BuildValue("((ddddddddd)(ddd)nd)", hh[0], hh[1], hh[2], hh[3], hh[4], hh[5],
                         hh[6], hh[7], hh[8], g[0], g[1], g[2], cnt, sse);
}

/* -- evidence counts ------------------------------------------------------------------ */

static PyObject *py_cross_counts(PyObject *self, PyObject *args) {
    PyObject *o_cls, *o_dt, *o_xs, *o_ys, *o_cp;
    double c, s, tx, ty, match, clear;
    if (!PyArg_ParseTuple(args, "OOOOOdddddd", &o_cls, &o_dt, &o_xs, &o_ys, &o_cp, &c, &s, &tx,
                          &ty, &match, &clear)) {
        return NULL;
    }
    Buf b[5];
    memset(b, 0, sizeof b);
    if (get(o_cls, &b[0], 1, 2, 0, "cls_a") < 0 || get(o_dt, &b[1], 4, 2, 0, "dt_a") < 0 ||
        get(o_xs, &b[2], 8, 1, 0, "xs") < 0 || get(o_ys, &b[3], 8, 1, 0, "ys") < 0 ||
        get(o_cp, &b[4], 1, 1, 0, "cls_pts") < 0) {
        release(b, 5);
        return NULL;
    }
    Py_ssize_t h = ROWS(b[0]), w = COLS(b[0]), n = LEN(b[2]);
    if (ROWS(b[1]) != h || COLS(b[1]) != w || LEN(b[3]) != n || LEN(b[4]) != n) {
        release(b, 5);
        PyErr_SetString(PyExc_ValueError, "cross counts: unequal shapes");
        return NULL;
    }
    const uint8_t *cls = b[0].view.buf, *cp = b[4].view.buf;
    const float *dt = b[1].view.buf;
    const double *xs = b[2].view.buf, *ys = b[3].view.buf;
    int64_t out[6] = {0, 0, 0, 0, 0, 0};
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t col = ifloor(c * xs[i] - s * ys[i] + tx);
        int64_t row = ifloor(s * xs[i] + c * ys[i] + ty);
        if (row < 0 || row >= h || col < 0 || col >= w) {
            continue;
        }
        uint8_t ca = cls[row * w + col];
        if (ca == 0) {
            continue;
        }
        uint8_t cb = cp[i];
        out[0] += 1;
        if (ca == cb) {
            out[1] += 1;
        } else {
            out[2] += 1;
        }
        if (cb == 2) {
            out[3] += 1;
            double d = (double)dt[row * w + col];
            if (d <= match) {
                out[4] += 1;
            } else if (ca == 1 && d > clear) {
                out[5] += 1;
            }
        }
    }
    release(b, 5);
    return Py_BuildValue("(LLLLLL)", (long long)out[0], (long long)out[1], (long long)out[2],
                         (long long)out[3], (long long)out[4], (long long)out[5]);
}

/* -- module --------------------------------------------------------------------------- */

static PyMethodDef methods[] = {
    {"wall_lut", py_wall_lut, METH_VARARGS,
     "wall_lut(dt, cls, reach, clear, scale, penalty, out): a wall score table into out"},
    {"score_poses", py_score_poses, METH_VARARGS,
     "score_poses(lut, xs, ys, cx, cy, thetas, txs, tys, inverse, out)"},
    {"pattern", py_pattern, METH_VARARGS,
     "pattern(lut, xs, ys, cx, cy, lut_b, xa, ya, lut_f, xf, yf, theta, tx, ty, step, "
     "dtheta, min_step, moves, gt, gx, gy) -> (best, theta, tx, ty)"},
    {"spectrum", py_spectrum, METH_VARARGS, "spectrum(xs, ys, angles, rmax, out)"},
    {"normal_equations", py_normal_equations, METH_VARARGS,
     "normal_equations(dt, cls, xs, ys, theta, tx, ty, cx, cy, radius, inverse) -> "
     "(JtJ 9-tuple, Jtr 3-tuple, inliers, sse)"},
    {"cross_counts", py_cross_counts, METH_VARARGS,
     "cross_counts(cls_a, dt_a, xs, ys, cls_pts, c, s, tx, ty, match, clear) -> 6 counts"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels",
    "Ahead-of-time compiled kernels of collabslam.merge.", -1, methods,
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
