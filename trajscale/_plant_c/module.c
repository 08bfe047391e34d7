/* trajscale._plant: the plant's periods and simulate's recording (see
 * common.h). */
#include "common.h"

static PyMethodDef plant_functions[] = {
    {"frame_positions", (PyCFunction)(void (*)(void))frame_positions,
     METH_FASTCALL,
     "frame_positions(fk, place, model, data, frames, translations, q_buf, "
     "qs, out) -> None"},
    {NULL},
};

static struct PyModuleDef plant_module = {
    PyModuleDef_HEAD_INIT, "trajscale._plant",
    "The plant's period integrators and the simulation's recording, "
    "compiled (see trajscale.plant, trajscale.scaling).",
    -1,
    plant_functions,
};

PyMODINIT_FUNC
PyInit__plant(void)
{
    dp_tables();
    if (PyType_Ready(&DynType) < 0 || PyType_Ready(&LinType) < 0 ||
        PyType_Ready(&RecType) < 0)
        return NULL;
    if (rec_intern() < 0)
        return NULL;
    PyObject *m = PyModule_Create(&plant_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&DynType);
    if (PyModule_AddObject(m, "Dynamics", (PyObject *)&DynType) < 0) {
        Py_DECREF(&DynType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&LinType);
    if (PyModule_AddObject(m, "Linear", (PyObject *)&LinType) < 0) {
        Py_DECREF(&LinType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&RecType);
    if (PyModule_AddObject(m, "Recorder", (PyObject *)&RecType) < 0) {
        Py_DECREF(&RecType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "OK", DP_OK) < 0 ||
        PyModule_AddIntConstant(m, "SPLIT", DP_SPLIT) < 0 ||
        PyModule_AddIntConstant(m, "LIMIT", DP_LIMIT) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
