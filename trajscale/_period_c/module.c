/* trajscale._period: the online period's kernels (see common.h). */
#define PERIOD_MODULE_MAIN
#include "kernels.h"

static PyMethodDef period_methods[] = {
    {"spline_evaluate", (PyCFunction)(void (*)(void))spline_evaluate, METH_FASTCALL,
     "spline_evaluate(coef, knots, x) -> (Gamma, Gamma', Gamma'')."},
    {"ellipse_evaluate", (PyCFunction)(void (*)(void))ellipse_evaluate, METH_FASTCALL,
     "ellipse_evaluate(center, axis_a, axis_b, x) -> (Gamma, Gamma', Gamma'')."},
    {"limit_tripped", (PyCFunction)(void (*)(void))limit_tripped, METH_FASTCALL,
     "limit_tripped(q, q_dot, low, high) -> first joint tripped, or -1."},
    {"all_within", (PyCFunction)(void (*)(void))all_within, METH_FASTCALL,
     "all_within(a, b, tol) -> whether |a - b| <= tol everywhere (b None: |a|)."},
    {NULL},
};

static struct PyModuleDef period_module = {
    PyModuleDef_HEAD_INIT, "trajscale._period",
    "The online period's kernels, compiled (see trajscale.screen, trajscale.monitor, "
    "trajscale.bounds, trajscale.path).",
    -1, period_methods,
};

PyMODINIT_FUNC
PyInit__period(void)
{
    import_array();
    if (follow_intern() < 0)
        return NULL;
    PyTypeObject *types[] = {&ScreenType, &ResidualType, &EstimatorType, &LocalType,
                             &FollowType, &LoopType, &StageType};
    const char *names[] = {"ScreenCore", "ResidualCore", "EstimatorCore",
                           "LocalBoundsCore", "FollowCore", "LoopCore", "StageCore"};
    for (int i = 0; i < 7; i++)
        if (PyType_Ready(types[i]) < 0)
            return NULL;
    PyObject *m = PyModule_Create(&period_module);
    if (m == NULL)
        return NULL;
    for (int i = 0; i < 7; i++) {
        Py_INCREF(types[i]);
        if (PyModule_AddObject(m, names[i], (PyObject *)types[i]) < 0) {
            Py_DECREF(types[i]);
            Py_DECREF(m);
            return NULL;
        }
    }
    return m;
}
