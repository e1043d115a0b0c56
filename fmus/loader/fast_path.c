/* forklift-cosim FMU loader, part of fmu_loader.c (included there: one translation unit, all
 * static; not compiled alone): the fast path of the hot calls, set/get/doStep straight on the
 * registered Python slave. */
/* ---- the fast path ------------------------------------------------------------------------ */
typedef void *PyObj;
static struct {
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    PyObj (*float_from_double)(double);
    double (*float_as_double)(PyObj);
    int (*list_set_item)(PyObj, ptrdiff_t, PyObj); /* steals the item */
    PyObj (*list_get_item)(PyObj, ptrdiff_t);      /* borrowed */
    ptrdiff_t (*list_size)(PyObj);
    PyObj (*vectorcall)(PyObj, PyObj const *, size_t, PyObj);
    PyObj (*call_no_args)(PyObj);
    int (*is_true)(PyObj);
    void (*inc_ref)(PyObj);
    void (*dec_ref)(PyObj);
    PyObj (*err_occurred)(void);
    void (*err_fetch)(PyObj *, PyObj *, PyObj *);
    void (*err_restore)(PyObj, PyObj, PyObj);    /* steals all three */
    int (*gil_check)(void);
    PyObj (*object_str)(PyObj);
    const char *(*unicode_as_utf8)(PyObj);
    PyObj (*get_attr)(PyObj, const char *);
    PyObj (*tuple_get_item)(PyObj, ptrdiff_t);     /* borrowed */
    ptrdiff_t (*tuple_size)(PyObj);
    char *(*bytes_as_string)(PyObj);
    ptrdiff_t (*bytes_size)(PyObj);
    long (*long_as_long)(PyObj);
    PyObj (*long_from_long)(long);
    PyObj (*bool_from_long)(long);
    int resolved;                                  /* 1 all found, -1 some missing */
} py;

static int resolve_fast_path_api(void) {
    if (py.resolved) return py.resolved;
#define PY_API(field, symbol) if (!(*(void **)&py.field = dlsym(RTLD_DEFAULT, symbol))) { py.resolved = -1; return -1; }
    PY_API(gil_ensure, "PyGILState_Ensure") PY_API(gil_release, "PyGILState_Release")
    PY_API(float_from_double, "PyFloat_FromDouble") PY_API(float_as_double, "PyFloat_AsDouble")
    PY_API(list_set_item, "PyList_SetItem") PY_API(list_get_item, "PyList_GetItem") PY_API(list_size, "PyList_Size")
    PY_API(vectorcall, "PyObject_Vectorcall") PY_API(call_no_args, "PyObject_CallNoArgs")
    PY_API(is_true, "PyObject_IsTrue") PY_API(inc_ref, "Py_IncRef") PY_API(dec_ref, "Py_DecRef")
    PY_API(err_occurred, "PyErr_Occurred") PY_API(err_fetch, "PyErr_Fetch")
    PY_API(err_restore, "PyErr_Restore") PY_API(gil_check, "PyGILState_Check") PY_API(object_str, "PyObject_Str")
    PY_API(unicode_as_utf8, "PyUnicode_AsUTF8") PY_API(get_attr, "PyObject_GetAttrString")
    PY_API(tuple_get_item, "PyTuple_GetItem") PY_API(tuple_size, "PyTuple_Size")
    PY_API(bytes_as_string, "PyBytes_AsString") PY_API(bytes_size, "PyBytes_Size") PY_API(long_as_long, "PyLong_AsLong")
    PY_API(long_from_long, "PyLong_FromLong") PY_API(bool_from_long, "PyBool_FromLong")
#undef PY_API
    py.resolved = 1;
    return 1;
}

/* The host's logger, called with no Python exception set (relay). pythonfmu 0.7 drains the slave's
 * log queue right after a Python call failed and before it fetches that call's exception
 * (handle_py_exception), so it runs Python code under a set exception, which the C API leaves
 * undefined. Measured with fmpy on fmi2ExitInitializationMode raising FmuFailure: under 3.12 the
 * exception is gone by the time the message reaches this relay (pythonfmu then reports "unknown
 * error"), under 3.13 it is still set; the host's logger, if it is Python (fmpy's ctypes
 * callback), then fails at its first C call with a SystemError that ctypes prints as unraisable,
 * and the message that names the bad parameter is lost. Set aside here and restored after,
 * the exception reaches pythonfmu's own report too. */
static void to_host_logger(Instance *instance, fmi2String name, fmi2Status status, fmi2String category,
                           const char *message) {
    PyObj type = NULL, value = NULL, traceback = NULL;
    int set_aside = resolve_fast_path_api() > 0 && py.gil_check() && py.err_occurred();
    if (set_aside) py.err_fetch(&type, &value, &traceback);
    instance->logger(instance->environment, name, status, category, "%s", message);
    if (set_aside) py.err_restore(type, value, traceback);
}

/* The instance whose fmi2Instantiate (or fmi2Reset) is running on this thread: the one a
 * registering slave belongs to. */
static __thread Instance *registering;

static void drop_fast_path(Instance *instance) {
    if (!instance->values) return;
    int gil = py.gil_ensure();
    py.dec_ref(instance->values);
    py.dec_ref(instance->do_step);
    py.dec_ref(instance->log_queue);
    py.dec_ref(instance->drain_log);
    py.gil_release(gil);
    free(instance->tunable);
    instance->values = instance->do_step = instance->log_queue = instance->drain_log = NULL;
    instance->tunable = NULL;
}

/* Called by the slave (FmuBase.__init__, through ctypes.PyDLL: the GIL is held) with what
 * FmuBase._fmi_fast_path() returns: (values list, bound do_step, log queue list, bound drain
 * method, bytes of tunable flags). 0: registered; -1: not inside our fmi2Instantiate, or the
 * tuple is not as expected (the slow path stays). */
EXPORT int forklift_cosim_register(PyObj fast) {
    Instance *instance = registering;
    if (!instance || !fast || resolve_fast_path_api() < 0 || py.tuple_size(fast) != 5) return -1;
    PyObj values = py.tuple_get_item(fast, 0), do_step = py.tuple_get_item(fast, 1);
    PyObj log_queue = py.tuple_get_item(fast, 2), drain_log = py.tuple_get_item(fast, 3);
    PyObj tunable = py.tuple_get_item(fast, 4);
    ptrdiff_t n = py.list_size(values);
    if (n < 0 || py.list_size(log_queue) < 0 || py.bytes_size(tunable) != n || (size_t)n != config.n_types) {
        if (py.err_occurred()) { PyObj a, b, c; py.err_fetch(&a, &b, &c); if (a) py.dec_ref(a); if (b) py.dec_ref(b); if (c) py.dec_ref(c); }
        return -1;
    }
    char *flags = malloc((size_t)n + 1);
    if (!flags) return -1;
    memcpy(flags, py.bytes_as_string(tunable), (size_t)n);
    drop_fast_path(instance);
    py.inc_ref(values);
    py.inc_ref(do_step);
    py.inc_ref(log_queue);
    py.inc_ref(drain_log);
    instance->values = values;
    instance->do_step = do_step;
    instance->log_queue = log_queue;
    instance->drain_log = drain_log;
    instance->tunable = flags;
    instance->n_values = (size_t)n;
    return 0;
}

/* The pending Python exception as an fmi2Error message; the GIL is held. */
static void log_python_error(Instance *instance, const char *call) {
    PyObj type = NULL, value = NULL, traceback = NULL;
    py.err_fetch(&type, &value, &traceback);
    PyObj text = value ? py.object_str(value) : NULL;
    const char *message = text ? py.unicode_as_utf8(text) : NULL;
    if (!message && py.err_occurred()) { PyObj a, b, c; py.err_fetch(&a, &b, &c); if (a) py.dec_ref(a); if (b) py.dec_ref(b); if (c) py.dec_ref(c); }
    log_to(instance->logger, instance->environment, instance->name, fmi2Error, "%s: %s", call,
           message ? message : "a Python exception without a message");
    instance->reported = 1;
    if (text) py.dec_ref(text);
    if (type) py.dec_ref(type);
    if (value) py.dec_ref(value);
    if (traceback) py.dec_ref(traceback);
}

/* What the slave logged during the call, to the relay (as pythonfmu's flush would); GIL held. */
static void drain_log(Instance *instance) {
    if (py.list_size(instance->log_queue) <= 0) return;
    PyObj entries = py.call_no_args(instance->drain_log);
    if (!entries) {
        log_python_error(instance, "draining the FMU's log");
        return;
    }
    ptrdiff_t n = py.list_size(entries);
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj entry = py.list_get_item(entries, k);
        long status = py.long_as_long(py.tuple_get_item(entry, 0));
        const char *category = py.unicode_as_utf8(py.tuple_get_item(entry, 1));
        const char *message = py.unicode_as_utf8(py.tuple_get_item(entry, 2));
        if (category && message && status >= fmi2OK && status <= fmi2Pending)
            relay(instance, instance->name, (fmi2Status)status, category, "%s", message);
    }
    py.dec_ref(entries);
    if (py.err_occurred()) log_python_error(instance, "draining the FMU's log");
}

static fmi2Status fast_set_real(Instance *instance, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj value = py.float_from_double(v[k]);
        if (!value || py.list_set_item(instance->values, (ptrdiff_t)vr[k], value) < 0) {
            log_python_error(instance, "fmi2SetReal");
            status = fmi2Error;
            break;
        }
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_get_real(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        double value = item ? py.float_as_double(item) : -1.0;
        if (value == -1.0 && py.err_occurred()) {
            log_python_error(instance, "fmi2GetReal");
            status = fmi2Error;
            break;
        }
        v[k] = value;
    }
    py.gil_release(gil);
    return status;
}

/* Integers (and Enumerations) and Booleans as pythonfmu's get_integer/get_boolean would give
 * them (int(value), bool(value)), and set as the Python int or bool its set path would store. */
static fmi2Status fast_get_integer(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        long value = item ? py.long_as_long(item) : -1;
        if (value == -1 && py.err_occurred()) {
            log_python_error(instance, "fmi2GetInteger");
            status = fmi2Error;
            break;
        }
        if (value > INT_MAX || value < INT_MIN) {
            log_to(instance->logger, instance->environment, instance->name, fmi2Error,
                   "fmi2GetInteger: value reference %u holds %ld, outside fmi2Integer", vr[k], value);
            instance->reported = 1;
            status = fmi2Error;
            break;
        }
        v[k] = (fmi2Integer)value;
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_get_boolean(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        int truth = item ? py.is_true(item) : -1;
        if (truth < 0) {
            log_python_error(instance, "fmi2GetBoolean");
            status = fmi2Error;
            break;
        }
        v[k] = truth ? 1 : 0; /* fmi2True, fmi2False */
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_set_integer(Instance *instance, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Integer v[], int boolean) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj value = boolean ? py.bool_from_long(v[k] != 0) : py.long_from_long(v[k]);
        if (!value || py.list_set_item(instance->values, (ptrdiff_t)vr[k], value) < 0) {
            log_python_error(instance, boolean ? "fmi2SetBoolean" : "fmi2SetInteger");
            status = fmi2Error;
            break;
        }
    }
    py.gil_release(gil);
    return status;
}

static int any_tunable(const Instance *instance, const fmi2ValueReference vr[], size_t n) {
    for (size_t k = 0; k < n; k++)
        if (instance->tunable[vr[k]]) return 1;
    return 0;
}

static fmi2Status fast_do_step(Instance *instance, fmi2Real t, fmi2Real h) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2Error;
    /* slot 0 is free for the bound method's self (PY_VECTORCALL_ARGUMENTS_OFFSET): no copy */
    PyObj slots[3] = {NULL, py.float_from_double(t), py.float_from_double(h)};
    PyObj *args = slots + 1;
    if (args[0] && args[1]) {
        PyObj result = py.vectorcall(instance->do_step, args, 2 | ((size_t)1 << (8 * sizeof(size_t) - 1)), NULL);
        if (result) {
            int ok = py.is_true(result);
            py.dec_ref(result);
            status = ok > 0 ? fmi2OK : fmi2Discard;
            if (ok < 0) log_python_error(instance, "fmi2DoStep");
        } else {
            log_python_error(instance, "fmi2DoStep");
        }
    } else {
        log_python_error(instance, "fmi2DoStep");
    }
    if (args[0]) py.dec_ref(args[0]);
    if (args[1]) py.dec_ref(args[1]);
    drain_log(instance);
    py.gil_release(gil);
    return status;
}

