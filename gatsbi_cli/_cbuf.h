/* Array arguments of gatsbi's C extensions, through the buffer protocol (no NumPy headers
 * needed to build): each is requested C-contiguous (and writable for outputs), its element type
 * and shape are checked, and a wrong one is a TypeError (type, layout) or ValueError (shape)
 * naming the argument. Included by every gatsbi_cli/<package>/_c*.c. */
#ifndef GATSBI_CBUF_H
#define GATSBI_CBUF_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

typedef struct {
    Py_buffer v;
    int held;
} Buf;

/* Release the first n buffers that are held. */
static inline void release(Buf *b, int n) {
    for (int i = 0; i < n; i++)
        if (b[i].held) {
            PyBuffer_Release(&b[i].v);
            b[i].held = 0;
        }
}

/* Take `o` into `b`. kind: 'f' float32, 'd' float64, 'i' int32, 'q' int64, 'Q' uint64,
 * 'b' int8, 'B' uint8, 'y' raw bytes (any one-byte format: uint8, int8 or char), '?' bool. ndim is checked when >= 0; d1 (shape[1]) and d2 (shape[2]) when > 0.
 * Returns 0, or -1 with the exception set (the caller releases what it took). */
static inline int get(PyObject *o, Buf *b, const char *name, char kind, int ndim, Py_ssize_t d1,
                      Py_ssize_t d2, int writable) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, &b->v, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->v.format ? b->v.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok;
    switch (kind) {
    case 'f': ok = (*f == 'f' && b->v.itemsize == 4); break;
    case 'd': ok = (*f == 'd' && b->v.itemsize == 8); break;
    case 'i': ok = ((*f == 'i' || *f == 'l') && b->v.itemsize == 4); break;
    case 'q': ok = ((*f == 'q' || *f == 'l') && b->v.itemsize == 8); break;
    case 'b': ok = (*f == 'b' && b->v.itemsize == 1); break;
    case 'Q': ok = ((*f == 'Q' || *f == 'L') && b->v.itemsize == 8); break;
    case 'B': ok = (*f == 'B' && b->v.itemsize == 1); break;
    case 'y': ok = ((*f == 'B' || *f == 'b' || *f == 'c') && b->v.itemsize == 1); break;
    default: ok = (*f == '?' && b->v.itemsize == 1); break;
    }
    if (!ok || f[1] != '\0') {
        PyErr_Format(PyExc_TypeError, "%s has the wrong element type (format %s)", name, f);
        return -1;
    }
    if ((ndim >= 0 && b->v.ndim != ndim) || (d1 > 0 && (b->v.ndim < 2 || b->v.shape[1] != d1)) ||
        (d2 > 0 && (b->v.ndim < 3 || b->v.shape[2] != d2))) {
        PyErr_Format(PyExc_ValueError, "%s has the wrong shape", name);
        return -1;
    }
    return 0;
}

/* Elements of a taken buffer, and its first dimension (0 for a scalar). */
static inline Py_ssize_t count(const Buf *b) { return b->v.len / b->v.itemsize; }
static inline Py_ssize_t rows(const Buf *b) { return b->v.ndim ? b->v.shape[0] : 0; }

/* get() of an array of exactly n elements (any shape when ndim < 0). */
static inline int get_n(PyObject *o, Buf *b, const char *name, char kind, int ndim,
                        Py_ssize_t n, int writable) {
    if (get(o, b, name, kind, ndim, 0, 0, writable) < 0) return -1;
    if (count(b) != n) {
        PyErr_Format(PyExc_ValueError, "%s has the wrong shape", name);
        return -1;
    }
    return 0;
}

#endif
