/* The A* kernels of collabslam.nav.astar, compiled ahead of time when the package is
 * installed (a CPython extension; no numba, so `collabslam plan` starts in a fraction of a
 * second). The algorithm and its documentation are in astar.py; this file repeats the
 * arithmetic of the earlier numba kernels operation for operation (float64 sums in the same
 * order, f rounded to float32 for the queue key), so paths, costs and expansion counts are
 * bit-identical to them. Build flags keep floating point strict (no contraction to FMA).
 *
 * Arrays arrive through the buffer protocol (numpy arrays, C-contiguous; the Python
 * wrappers in astar.py make sure of the dtypes). Results that are arrays come back as
 * bytes, which astar.py views with numpy.frombuffer.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_RINGS 64
#define TIE_BREAK 1e-7
static const double SQRT2 = 1.4142135623730951;

/* -- buffers ------------------------------------------------------------------------ */

static int get_buffer(PyObject *obj, Py_buffer *view, Py_ssize_t itemsize, int ndim,
                      int writable, const char *what) {
    int flags = PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        return -1;
    }
    if (view->itemsize != itemsize || view->ndim != ndim) {
        PyErr_Format(PyExc_TypeError,
                     "%s: expected a %d-d C-contiguous array of %zd-byte items", what,
                     ndim, itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* One array argument: the object, where its view goes, and what get_buffer checks. */
typedef struct {
    PyObject *obj;
    Py_buffer *view;
    Py_ssize_t itemsize;
    int ndim;
    int writable;
    const char *what;
} BufferSpec;

/* Every buffer of specs[0..count), in order; on a failure the ones already taken are
   released and -1 returned (the error set by get_buffer). */
static int get_buffers(const BufferSpec *specs, int count) {
    for (int i = 0; i < count; i++) {
        const BufferSpec *s = &specs[i];
        if (get_buffer(s->obj, s->view, s->itemsize, s->ndim, s->writable, s->what) < 0) {
            while (i-- > 0) {
                PyBuffer_Release(specs[i].view);
            }
            return -1;
        }
    }
    return 0;
}

static void release_buffers(const BufferSpec *specs, int count) {
    for (int i = 0; i < count; i++) {
        PyBuffer_Release(specs[i].view);
    }
}

/* -- the 4-ary heap ------------------------------------------------------------------- */

static inline void sift_down(uint64_t *heap, Py_ssize_t size, uint64_t key) {
    Py_ssize_t i = 0;
    for (;;) {
        Py_ssize_t child = 4 * i + 1;
        if (child >= size) {
            break;
        }
        Py_ssize_t best = child;
        uint64_t bkey = heap[child];
        Py_ssize_t end = child + 4 < size ? child + 4 : size;
        for (Py_ssize_t c = child + 1; c < end; c++) {
            if (heap[c] < bkey) {
                bkey = heap[c];
                best = c;
            }
        }
        if (key <= bkey) {
            break;
        }
        heap[i] = bkey;
        i = best;
    }
    if (size > 0) {
        heap[i] = key;
    }
}

/* -- goal rings ----------------------------------------------------------------------- */

/* Fills sums[0..MAX_RINGS]; returns how many entries are valid. */
static Py_ssize_t goal_rings_impl(const float *padded, Py_ssize_t h, Py_ssize_t w,
                                  Py_ssize_t gr, Py_ssize_t gc, double *sums) {
    double total = 0.0;
    for (Py_ssize_t k = 0; k <= MAX_RINGS; k++) {
        sums[k] = 0.0;
    }
    for (Py_ssize_t k = 0; k < MAX_RINGS; k++) {
        double best = INFINITY;
        Py_ssize_t r0 = gr - k > 0 ? gr - k : 0;
        Py_ssize_t r1 = gr + k < h - 1 ? gr + k : h - 1;
        for (Py_ssize_t r = r0; r <= r1; r++) {
            int on_edge = r == gr - k || r == gr + k;
            Py_ssize_t step = on_edge ? 1 : 2 * k;
            Py_ssize_t c = gc - k;
            while (c <= gc + k) {
                if (0 <= c && c < w) {
                    double v = (double)padded[r * w + c];
                    if (v < best) {
                        best = v;
                    }
                }
                c += step > 0 ? step : 1;
            }
        }
        if (!(best > 0.0) || best == INFINITY) {
            return k + 1;
        }
        total += best;
        sums[k + 1] = total;
    }
    return MAX_RINGS + 1;
}

static PyObject *py_goal_rings(PyObject *self, PyObject *args) {
    PyObject *obj;
    Py_ssize_t gr, gc;
    if (!PyArg_ParseTuple(args, "Onn", &obj, &gr, &gc)) {
        return NULL;
    }
    Py_buffer pad;
    if (get_buffer(obj, &pad, 4, 2, 0, "padded") < 0) {
        return NULL;
    }
    double sums[MAX_RINGS + 1];
    Py_ssize_t n = goal_rings_impl((const float *)pad.buf, pad.shape[0], pad.shape[1], gr,
                                   gc, sums);
    PyBuffer_Release(&pad);
    return PyBytes_FromStringAndSize((const char *)sums, n * (Py_ssize_t)sizeof(double));
}

/* -- the search ----------------------------------------------------------------------- */

/* ``target`` (NULL, or one byte per padded cell, ``n_targets`` of them set): a search
 * without a goal stops once every target cell is closed; the g of a closed cell is final,
 * so every target's g is what the full search gives. */
static Py_ssize_t search_impl(const float *flat, Py_ssize_t h, Py_ssize_t w,
                              Py_ssize_t start, Py_ssize_t goal, int use_heuristic,
                              double *g, int32_t *parent, uint32_t *stamp, uint32_t gen,
                              const uint8_t *target, Py_ssize_t n_targets, int *nomem) {
    const uint32_t closed_mark = gen + 1u;
    const uint32_t open_mark = gen;
    const Py_ssize_t offs[8] = {-w, w, -1, 1, -w - 1, -w + 1, w - 1, w + 1};
    const Py_ssize_t drow[8] = {-1, 1, 0, 0, -1, -1, 1, 1};
    const Py_ssize_t dcol[8] = {0, 0, -1, 1, -1, 1, -1, 1};
    const int side_a[8] = {0, 0, 0, 0, 0, 0, 1, 1};
    const int side_b[8] = {0, 0, 0, 0, 2, 3, 2, 3};
    const double length[8] = {1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2};
    int ok[4] = {0, 0, 0, 0};
    int heur = use_heuristic && goal >= 0;
    Py_ssize_t gr = goal >= 0 ? goal / w : 0;
    Py_ssize_t gc = goal >= 0 ? goal - gr * w : 0;
    double rings[MAX_RINGS + 1] = {0.0};
    Py_ssize_t last_ring = 0;
    if (heur) {
        last_ring = goal_rings_impl(flat, h, w, gr, gc, rings) - 1;
    }
    const double scale = 1.0 + TIE_BREAK;
    const uint64_t low = 0xFFFFFFFFull;
    Py_ssize_t cap = (Py_ssize_t)1 << 16;
    uint64_t *heap = (uint64_t *)malloc((size_t)cap * sizeof(uint64_t));
    if (heap == NULL) {
        *nomem = 1;
        return 0;
    }
    g[start] = 0.0;
    parent[start] = -1;
    stamp[start] = open_mark;
    heap[0] = (uint64_t)start;
    Py_ssize_t size = 1;
    Py_ssize_t expanded = 0;
    while (size > 0) {
        Py_ssize_t cur = (Py_ssize_t)(heap[0] & low);
        if (stamp[cur] == closed_mark) { /* a stale entry: pop it */
            size -= 1;
            sift_down(heap, size, heap[size]);
            continue;
        }
        stamp[cur] = closed_mark;
        expanded += 1;
        if (cur == goal) {
            break;
        }
        if (target != NULL && target[cur] && --n_targets == 0) {
            break;
        }
        int root_free = 1;
        double gcur = g[cur];
        Py_ssize_t rcur = cur / w;
        Py_ssize_t ccur = cur - rcur * w;
        for (int k = 0; k < 8; k++) {
            Py_ssize_t nxt = cur + offs[k];
            float cn = flat[nxt];
            if (k < 4) {
                ok[k] = cn != INFINITY;
            } else if (!(ok[side_a[k]] && ok[side_b[k]])) {
                continue; /* no corner cutting */
            }
            if (cn == INFINITY) {
                continue;
            }
            uint32_t sn = stamp[nxt];
            if (sn == closed_mark) {
                continue;
            }
            double ng = gcur + length[k] * (1.0 + (double)cn);
            if (sn == open_mark && ng >= g[nxt]) {
                continue;
            }
            g[nxt] = ng;
            parent[nxt] = (int32_t)cur;
            stamp[nxt] = open_mark;
            double f = ng;
            if (heur) {
                Py_ssize_t dr = rcur + drow[k] - gr;
                Py_ssize_t dc = ccur + dcol[k] - gc;
                dr = dr < 0 ? -dr : dr;
                dc = dc < 0 ? -dc : dc;
                Py_ssize_t lo = dr < dc ? dr : dc;
                Py_ssize_t hi = dr < dc ? dc : dr;
                double octile = (double)(dr + dc) + (SQRT2 - 2.0) * (double)lo;
                f += (octile + rings[hi < last_ring ? hi : last_ring]) * scale;
            }
            float f32 = (float)f;
            uint32_t bits;
            memcpy(&bits, &f32, sizeof bits);
            uint64_t key = ((uint64_t)bits << 32) | (uint64_t)nxt;
            if (root_free) {
                root_free = 0;
                sift_down(heap, size, key);
                continue;
            }
            if (size >= cap) {
                cap *= 2;
                uint64_t *grown = (uint64_t *)realloc(heap, (size_t)cap * sizeof(uint64_t));
                if (grown == NULL) {
                    free(heap);
                    *nomem = 1;
                    return expanded;
                }
                heap = grown;
            }
            Py_ssize_t j = size; /* push: sift the hole up */
            size += 1;
            while (j > 0) {
                Py_ssize_t p = (j - 1) >> 2;
                if (heap[p] <= key) {
                    break;
                }
                heap[j] = heap[p];
                j = p;
            }
            heap[j] = key;
        }
        if (root_free) { /* nothing pushed: pop the expanded cell */
            size -= 1;
            sift_down(heap, size, heap[size]);
        }
    }
    free(heap);
    return expanded;
}

static PyObject *py_search(PyObject *self, PyObject *args) {
    PyObject *o_pad, *o_g, *o_parent, *o_stamp;
    Py_ssize_t start, goal;
    int use_heuristic;
    unsigned long gen;
    if (!PyArg_ParseTuple(args, "OnnpOOOk", &o_pad, &start, &goal, &use_heuristic, &o_g,
                          &o_parent, &o_stamp, &gen)) {
        return NULL;
    }
    Py_buffer pad, g, parent, stamp;
    const BufferSpec specs[] = {{o_pad, &pad, 4, 2, 0, "padded"},
                                {o_g, &g, 8, 1, 1, "g"},
                                {o_parent, &parent, 4, 1, 1, "parent"},
                                {o_stamp, &stamp, 4, 1, 1, "stamp"}};
    const int nspecs = (int)(sizeof specs / sizeof specs[0]);
    if (get_buffers(specs, nspecs) < 0) {
        return NULL;
    }
    Py_ssize_t h = pad.shape[0], w = pad.shape[1], n = h * w;
    PyObject *result = NULL;
    if (g.shape[0] != n || parent.shape[0] != n || stamp.shape[0] != n) {
        PyErr_SetString(PyExc_ValueError, "work arrays must have the padded grid's size");
    } else if (start < 0 || start >= n || goal >= n) {
        PyErr_SetString(PyExc_ValueError, "start or goal outside the padded grid");
    } else {
        int nomem = 0;
        Py_ssize_t expanded;
        Py_BEGIN_ALLOW_THREADS expanded = search_impl(
            (const float *)pad.buf, h, w, start, goal, use_heuristic, (double *)g.buf,
            (int32_t *)parent.buf, (uint32_t *)stamp.buf, (uint32_t)gen, NULL, 0, &nomem);
        Py_END_ALLOW_THREADS if (nomem) {
            PyErr_NoMemory();
        }
        else {
            result = PyLong_FromSsize_t(expanded);
        }
    }
    release_buffers(specs, nspecs);
    return result;
}

static PyObject *py_dijkstra_to(PyObject *self, PyObject *args) {
    PyObject *o_pad, *o_targets, *o_g, *o_parent, *o_stamp;
    Py_ssize_t start;
    unsigned long gen;
    if (!PyArg_ParseTuple(args, "OnOOOOk", &o_pad, &start, &o_targets, &o_g, &o_parent,
                          &o_stamp, &gen)) {
        return NULL;
    }
    Py_buffer pad, targets, g, parent, stamp;
    const BufferSpec specs[] = {{o_pad, &pad, 4, 2, 0, "padded"},
                                {o_targets, &targets, 8, 1, 0, "targets"},
                                {o_g, &g, 8, 1, 1, "g"},
                                {o_parent, &parent, 4, 1, 1, "parent"},
                                {o_stamp, &stamp, 4, 1, 1, "stamp"}};
    const int nspecs = (int)(sizeof specs / sizeof specs[0]);
    if (get_buffers(specs, nspecs) < 0) {
        return NULL;
    }
    Py_ssize_t h = pad.shape[0], w = pad.shape[1], n = h * w;
    const int64_t *tix = (const int64_t *)targets.buf;
    Py_ssize_t nt = targets.shape[0];
    PyObject *result = NULL;
    uint8_t *mark = NULL;
    if (g.shape[0] != n || parent.shape[0] != n || stamp.shape[0] != n) {
        PyErr_SetString(PyExc_ValueError, "work arrays must have the padded grid's size");
    } else if (start < 0 || start >= n) {
        PyErr_SetString(PyExc_ValueError, "start outside the padded grid");
    } else if ((mark = (uint8_t *)calloc((size_t)n, 1)) == NULL) {
        PyErr_NoMemory();
    } else {
        Py_ssize_t distinct = 0;
        int bad = 0;
        for (Py_ssize_t i = 0; i < nt; i++) {
            int64_t k = tix[i];
            if (k < 0 || k >= n) {
                bad = 1;
                break;
            }
            if (!mark[k]) {
                mark[k] = 1;
                distinct += 1;
            }
        }
        if (bad) {
            PyErr_SetString(PyExc_ValueError, "a target outside the padded grid");
        } else {
            int nomem = 0;
            Py_ssize_t expanded = 0;
            /* no target: nothing to reach, nothing to search */
            if (distinct > 0) {
                Py_BEGIN_ALLOW_THREADS expanded = search_impl(
                    (const float *)pad.buf, h, w, start, -1, 0, (double *)g.buf,
                    (int32_t *)parent.buf, (uint32_t *)stamp.buf, (uint32_t)gen, mark,
                    distinct, &nomem);
                Py_END_ALLOW_THREADS
            }
            if (nomem) {
                PyErr_NoMemory();
            } else {
                result = PyLong_FromSsize_t(expanded);
            }
        }
        free(mark);
    }
    release_buffers(specs, nspecs);
    return result;
}

/* -- backtracking --------------------------------------------------------------------- */

static PyObject *py_chain(PyObject *self, PyObject *args) {
    PyObject *o_parent;
    Py_ssize_t goal;
    if (!PyArg_ParseTuple(args, "On", &o_parent, &goal)) {
        return NULL;
    }
    Py_buffer parent;
    if (get_buffer(o_parent, &parent, 4, 1, 0, "parent") < 0) {
        return NULL;
    }
    const int32_t *p = (const int32_t *)parent.buf;
    Py_ssize_t size = parent.shape[0];
    if (goal < 0 || goal >= size) {
        PyBuffer_Release(&parent);
        PyErr_SetString(PyExc_ValueError, "goal outside the parent array");
        return NULL;
    }
    Py_ssize_t n = 1;
    Py_ssize_t cur = goal;
    while (p[cur] >= 0) {
        cur = p[cur];
        n += 1;
        if (n > size) {
            PyBuffer_Release(&parent);
            PyErr_SetString(PyExc_ValueError, "the parent array holds a cycle");
            return NULL;
        }
    }
    PyObject *out = PyBytes_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
    if (out != NULL) {
        int64_t *o = (int64_t *)PyBytes_AS_STRING(out);
        cur = goal;
        for (Py_ssize_t i = n - 1; i >= 0; i--) {
            o[i] = (int64_t)cur;
            cur = p[cur];
        }
    }
    PyBuffer_Release(&parent);
    return out;
}

/* -- line of sight -------------------------------------------------------------------- */

static double segment_cost_impl(const float *cost, Py_ssize_t w, Py_ssize_t r0, Py_ssize_t c0,
                                Py_ssize_t r1, Py_ssize_t c1) {
    Py_ssize_t dr = r1 - r0, dc = c1 - c0;
    Py_ssize_t nr = dr < 0 ? -dr : dr, nc = dc < 0 ? -dc : dc;
    Py_ssize_t sr = dr > 0 ? 1 : -1, sc = dc > 0 ? 1 : -1;
    Py_ssize_t r = r0, c = c0;
    Py_ssize_t touched = 1;
    /* float32 sums, as the numba kernel did (its float() of a float32 stays float32) */
    float acc = cost[r * w + c];
    if (!isfinite(acc)) {
        return INFINITY;
    }
    Py_ssize_t ir = 0, ic = 0;
    while (ir < nr || ic < nc) {
        Py_ssize_t decision = (1 + 2 * ir) * nc - (1 + 2 * ic) * nr;
        if (decision == 0) {
            if (!(isfinite(cost[(r + sr) * w + c]) && isfinite(cost[r * w + c + sc]))) {
                return INFINITY;
            }
            r += sr;
            c += sc;
            ir += 1;
            ic += 1;
        } else if (decision < 0) {
            r += sr;
            ir += 1;
        } else {
            c += sc;
            ic += 1;
        }
        float v = cost[r * w + c];
        if (!isfinite(v)) {
            return INFINITY;
        }
        acc += v;
        touched += 1;
    }
    double len = hypot((double)dr, (double)dc);
    return len * (1.0 + (double)acc / (double)touched);
}

static int in_grid(Py_ssize_t h, Py_ssize_t w, Py_ssize_t r, Py_ssize_t c) {
    return 0 <= r && r < h && 0 <= c && c < w;
}

static PyObject *py_segment_cost(PyObject *self, PyObject *args) {
    PyObject *o_cost;
    Py_ssize_t r0, c0, r1, c1;
    if (!PyArg_ParseTuple(args, "Onnnn", &o_cost, &r0, &c0, &r1, &c1)) {
        return NULL;
    }
    Py_buffer cost;
    if (get_buffer(o_cost, &cost, 4, 2, 0, "cost") < 0) {
        return NULL;
    }
    Py_ssize_t h = cost.shape[0], w = cost.shape[1];
    if (!in_grid(h, w, r0, c0) || !in_grid(h, w, r1, c1)) {
        PyBuffer_Release(&cost);
        PyErr_SetString(PyExc_IndexError, "segment end outside the cost grid");
        return NULL;
    }
    double v = segment_cost_impl((const float *)cost.buf, w, r0, c0, r1, c1);
    PyBuffer_Release(&cost);
    return PyFloat_FromDouble(v);
}

static PyObject *py_shortcut(PyObject *self, PyObject *args) {
    PyObject *o_cost, *o_path, *o_cum;
    if (!PyArg_ParseTuple(args, "OOO", &o_cost, &o_path, &o_cum)) {
        return NULL;
    }
    Py_buffer cost, path, cum;
    const BufferSpec specs[] = {{o_cost, &cost, 4, 2, 0, "cost"},
                                {o_path, &path, 8, 2, 0, "path"},
                                {o_cum, &cum, 8, 1, 0, "cum"}};
    const int nspecs = (int)(sizeof specs / sizeof specs[0]);
    if (get_buffers(specs, nspecs) < 0) {
        return NULL;
    }
    Py_ssize_t h = cost.shape[0], w = cost.shape[1], n = path.shape[0];
    const int64_t *pt = (const int64_t *)path.buf;
    const double *cu = (const double *)cum.buf;
    const float *cst = (const float *)cost.buf;
    PyObject *out = NULL;
    int valid = path.shape[1] == 2 && cum.shape[0] == n && n > 0;
    for (Py_ssize_t i = 0; valid && i < n; i++) {
        valid = in_grid(h, w, pt[2 * i], pt[2 * i + 1]);
    }
    if (!valid) {
        PyErr_SetString(PyExc_ValueError, "path cells outside the grid or cum of another size");
    } else {
        int64_t *keep = (int64_t *)malloc((size_t)n * sizeof(int64_t));
        if (keep == NULL) {
            PyErr_NoMemory();
        } else {
            Py_ssize_t m = 1, i = 0;
            keep[0] = 0;
            while (i < n - 1) {
                Py_ssize_t j = i + 1;
                while (j + 1 < n) {
                    double seg = segment_cost_impl(cst, w, pt[2 * i], pt[2 * i + 1],
                                                   pt[2 * (j + 1)], pt[2 * (j + 1) + 1]);
                    if (seg > cu[j + 1] - cu[i] + 1e-9) {
                        break;
                    }
                    j += 1;
                }
                keep[m] = (int64_t)j;
                m += 1;
                i = j;
            }
            out = PyBytes_FromStringAndSize((const char *)keep, m * (Py_ssize_t)sizeof(int64_t));
            free(keep);
        }
    }
    release_buffers(specs, nspecs);
    return out;
}

/* -- module --------------------------------------------------------------------------- */

static PyMethodDef methods[] = {
    {"search", py_search, METH_VARARGS,
     "search(padded, start, goal, use_heuristic, g, parent, stamp, gen) -> expanded"},
    {"dijkstra_to", py_dijkstra_to, METH_VARARGS,
     "dijkstra_to(padded, start, targets, g, parent, stamp, gen) -> expanded (stops once "
     "every target is closed)"},
    {"goal_rings", py_goal_rings, METH_VARARGS,
     "goal_rings(padded, gr, gc) -> bytes of float64 ring bounds"},
    {"chain", py_chain, METH_VARARGS, "chain(parent, goal) -> bytes of int64 flat indices"},
    {"segment_cost", py_segment_cost, METH_VARARGS,
     "segment_cost(cost, r0, c0, r1, c1) -> cost in cells (inf when blocked)"},
    {"shortcut", py_shortcut, METH_VARARGS,
     "shortcut(cost, path, cum) -> bytes of int64 indices of the kept vertices"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_astar",
    "Ahead-of-time compiled A* kernels of collabslam.nav.astar.", -1, methods,
};

PyMODINIT_FUNC PyInit__astar(void) { return PyModule_Create(&module); }
