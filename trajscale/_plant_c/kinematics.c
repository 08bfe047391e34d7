/* ------------------------------------------------------- frame_positions
 *
 * frame_positions(fk, place, model, data, frames, translations, q_buf, qs,
 *                 out) -> None
 *
 * The loop of scaling.py's _tool_error: for each row q of qs (samples x
 * nq), fk(model, data, q_buf) with q_buf holding q, then for each frame j
 * place(model, data, frames[j]) and out[j, k] = translations[j] (3
 * numbers each: references into data.oMf that the update refreshes).
 * fk and place are pinocchio.forwardKinematics and updateFramePlacement,
 * called as the Python would; out is frames x samples x 3.
 */

#include "common.h"

PyObject *
frame_positions(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError,
                        "frame_positions(fk, place, model, data, frames, "
                        "translations, q_buf, qs, out)");
        return NULL;
    }
    PyObject *fk = args[0], *place = args[1], *model = args[2],
             *data = args[3], *frames = args[4], *where = args[5],
             *q_buf = args[6];
    if (!PyTuple_Check(frames) || !PyTuple_Check(where) ||
        PyTuple_GET_SIZE(frames) != PyTuple_GET_SIZE(where)) {
        PyErr_SetString(PyExc_TypeError,
                        "frame_positions: frames and translations must be "
                        "tuples of the same length");
        return NULL;
    }
    Py_ssize_t nf = PyTuple_GET_SIZE(frames);
    Py_buffer qb, qs, out;
    if (PyObject_GetBuffer(q_buf, &qb,
                           PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) <
        0)
        return NULL;
    Py_ssize_t nq = qb.len / (Py_ssize_t)sizeof(double);
    if (qb.itemsize != (Py_ssize_t)sizeof(double) || nq < 1) {
        PyBuffer_Release(&qb);
        PyErr_SetString(PyExc_ValueError,
                        "frame_positions: q_buf must be float64 numbers");
        return NULL;
    }
    if (PyObject_GetBuffer(args[7], &qs, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) <
        0) {
        PyBuffer_Release(&qb);
        return NULL;
    }
    Py_ssize_t samples = qs.len / (Py_ssize_t)sizeof(double) / nq;
    if (qs.itemsize != (Py_ssize_t)sizeof(double) ||
        qs.len != samples * nq * (Py_ssize_t)sizeof(double) ||
        vec(args[8], &out, 3 * nf * samples, 1, "out") < 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError,
                            "frame_positions: qs must be samples x nq float64 "
                            "numbers");
        PyBuffer_Release(&qb);
        PyBuffer_Release(&qs);
        return NULL;
    }
    Py_buffer *views = PyMem_Calloc((size_t)(nf > 0 ? nf : 1), sizeof(Py_buffer));
    Py_ssize_t held = 0;
    int ok = views != NULL;
    if (!ok)
        PyErr_NoMemory();
    for (Py_ssize_t j = 0; ok && j < nf; j++) {
        if (vec(PyTuple_GET_ITEM(where, j), &views[j], 3, 0,
                "a translation") < 0)
            ok = 0;
        else
            held++;
    }
    double *qrow = qs.buf, *dst = out.buf, *qcur = qb.buf;
    PyObject *fk_args[3] = {model, data, q_buf};
    for (Py_ssize_t k = 0; ok && k < samples; k++) {
        memcpy(qcur, qrow + k * nq, sizeof(double) * (size_t)nq);
        PyObject *r = PyObject_Vectorcall(fk, fk_args, 3, NULL);
        if (r == NULL) {
            ok = 0;
            break;
        }
        Py_DECREF(r);
        for (Py_ssize_t j = 0; j < nf; j++) {
            PyObject *place_args[3] = {model, data, PyTuple_GET_ITEM(frames, j)};
            r = PyObject_Vectorcall(place, place_args, 3, NULL);
            if (r == NULL) {
                ok = 0;
                break;
            }
            Py_DECREF(r);
            memcpy(dst + (j * samples + k) * 3, views[j].buf, 3 * sizeof(double));
        }
    }
    for (Py_ssize_t j = 0; j < held; j++)
        PyBuffer_Release(&views[j]);
    PyMem_Free(views);
    PyBuffer_Release(&qb);
    PyBuffer_Release(&qs);
    PyBuffer_Release(&out);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}
