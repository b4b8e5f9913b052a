/* One row through a bundle's graph: the loop of `svae_lab.deploy.row_program`.
 *
 * `row_program.compile_graph` turns the operators an exported bundle uses (Clip, Gemm, MatMul,
 * Relu, Add, Sub, Mul, Div, Concat, Softmax; Slice, ReduceMin, GreaterOrEqual and Cast for the
 * authors' x_l flags) into a list of steps over float32 numpy buffers
 * it owns; `Program(steps, keep).run()` executes them for one scan. No allocation, no Python
 * object and no dispatch per operator: for one scan ONNX Runtime's own cost per run and per
 * operator is about a quarter of the SVAE's call (benchmarks/LATENCY.md), and its M = 1 product
 * reads one weight row at a time where this one reads four against the same input.
 *
 * `run()` keeps the GIL: a scan takes microseconds (svae_uni's about a millisecond), and a
 * thread that took the GIL meanwhile could keep the scan waiting up to Python's switch interval.
 *
 * The steps hold raw addresses. They are only ever built by row_program.py from arrays that
 * `keep` holds alive for the program's lifetime, and whose sizes it checked.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <string.h>

/* Must match row_program.STEP_DTYPE. */
enum { OP_CLIP = 1, OP_GEMV = 2, OP_RELU = 3, OP_ADD = 4, OP_SUB = 5, OP_MUL = 6, OP_DIV = 7,
       OP_COPY = 8, OP_SOFTMAX = 9, OP_MIN = 10, OP_GE = 11, OP_LAST = OP_GE };

typedef struct {
    int32_t op;
    int32_t n;      /* output length */
    int32_t k;      /* GEMV: input length; elementwise: 1 if b is a vector, 0 if a scalar */
    int32_t relu;   /* GEMV: ReLU fused on its output */
    const float *a; /* input */
    const float *b; /* GEMV: (n, k) weight, row-major; Clip: its lower bound; else 2nd operand */
    const float *c; /* GEMV: (n,) bias or NULL; Clip: its upper bound */
    float *out;
} Step;

/* Eight float32 lanes: GCC and Clang compile this to AVX2 FMAs (x86-64) or NEON pairs. */
typedef float lanes __attribute__((vector_size(32)));

static inline lanes load(const float *p) {
    lanes v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline float lane_sum(lanes v) {
    float s = 0.f;
    for (int i = 0; i < 8; i++) s += v[i];
    return s;
}

static inline float finish(float s, const float *bias, int i, int relu) {
    if (bias) s += bias[i];
    return relu && !(s > 0.f) ? 0.f : s;
}

/* out = W x + bias: four rows share each load of x, two accumulators a row. */
static void gemv(const Step *p) {
    const float *w = p->b, *x = p->a;
    const int n = p->n, k = p->k;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        const float *r0 = w + (size_t)i * k, *r1 = r0 + k, *r2 = r1 + k, *r3 = r2 + k;
        lanes a0 = {0}, a1 = {0}, a2 = {0}, a3 = {0}, b0 = {0}, b1 = {0}, b2 = {0}, b3 = {0};
        int j = 0;
        for (; j + 16 <= k; j += 16) {
            const lanes x0 = load(x + j), x1 = load(x + j + 8);
            a0 += load(r0 + j) * x0;
            b0 += load(r0 + j + 8) * x1;
            a1 += load(r1 + j) * x0;
            b1 += load(r1 + j + 8) * x1;
            a2 += load(r2 + j) * x0;
            b2 += load(r2 + j + 8) * x1;
            a3 += load(r3 + j) * x0;
            b3 += load(r3 + j + 8) * x1;
        }
        float s0 = lane_sum(a0 + b0), s1 = lane_sum(a1 + b1);
        float s2 = lane_sum(a2 + b2), s3 = lane_sum(a3 + b3);
        for (; j < k; j++) {
            s0 += r0[j] * x[j];
            s1 += r1[j] * x[j];
            s2 += r2[j] * x[j];
            s3 += r3[j] * x[j];
        }
        p->out[i] = finish(s0, p->c, i, p->relu);
        p->out[i + 1] = finish(s1, p->c, i + 1, p->relu);
        p->out[i + 2] = finish(s2, p->c, i + 2, p->relu);
        p->out[i + 3] = finish(s3, p->c, i + 3, p->relu);
    }
    for (; i < n; i++) {
        const float *row = w + (size_t)i * k;
        lanes acc = {0};
        int j = 0;
        for (; j + 8 <= k; j += 8) acc += load(row + j) * load(x + j);
        float s = lane_sum(acc);
        for (; j < k; j++) s += row[j] * x[j];
        p->out[i] = finish(s, p->c, i, p->relu);
    }
}

static void softmax(const Step *p) {
    const float *a = p->a;
    float *out = p->out;
    float top = a[0], total = 0.f;
    for (int i = 1; i < p->n; i++)
        if (a[i] > top) top = a[i];
    for (int i = 0; i < p->n; i++) total += out[i] = expf(a[i] - top);
    for (int i = 0; i < p->n; i++) out[i] /= total;
}

static void run_steps(const Step *steps, Py_ssize_t count) {
    for (Py_ssize_t s = 0; s < count; s++) {
        const Step *p = steps + s;
        const float *a = p->a, *b = p->b;
        float *out = p->out;
        const int n = p->n, stride = p->k; /* elementwise: b[i * stride] */
        switch (p->op) {
        case OP_CLIP: { /* NaN passes through, as ONNX Clip's does */
            const float low = b[0], high = p->c[0];
            for (int i = 0; i < n; i++) out[i] = a[i] < low ? low : (a[i] > high ? high : a[i]);
            break;
        }
        case OP_GEMV: gemv(p); break;
        case OP_RELU: for (int i = 0; i < n; i++) out[i] = a[i] > 0.f ? a[i] : 0.f; break;
        case OP_ADD: for (int i = 0; i < n; i++) out[i] = a[i] + b[i * stride]; break;
        case OP_SUB: for (int i = 0; i < n; i++) out[i] = a[i] - b[i * stride]; break;
        case OP_MUL: for (int i = 0; i < n; i++) out[i] = a[i] * b[i * stride]; break;
        case OP_DIV: for (int i = 0; i < n; i++) out[i] = a[i] / b[i * stride]; break;
        case OP_COPY: memmove(out, a, sizeof(float) * (size_t)n); break;
        case OP_SOFTMAX: softmax(p); break;
        case OP_MIN: { /* over the row, into out[0] */
            float least = a[0];
            for (int i = 1; i < n; i++)
                if (a[i] < least) least = a[i];
            out[0] = least;
            break;
        }
        case OP_GE: for (int i = 0; i < n; i++) out[i] = a[i] >= b[i * stride] ? 1.f : 0.f; break;
        }
    }
}

typedef struct {
    PyObject_HEAD
    Step *steps;
    Py_ssize_t count;
    PyObject *keep; /* what the steps point into */
} Program;

static void program_dealloc(Program *self) {
    PyMem_Free(self->steps);
    Py_XDECREF(self->keep);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *program_new(PyTypeObject *type, PyObject *args, PyObject *kwargs) {
    static char *names[] = {"steps", "keep", NULL};
    Py_buffer view;
    PyObject *keep;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "y*O", names, &view, &keep)) return NULL;
    if (view.len % (Py_ssize_t)sizeof(Step) != 0) {
        PyBuffer_Release(&view);
        return PyErr_Format(PyExc_ValueError, "steps: %zd bytes is not a whole number of %zu-byte "
                            "steps", view.len, sizeof(Step));
    }
    Program *self = (Program *)type->tp_alloc(type, 0);
    if (self == NULL) {
        PyBuffer_Release(&view);
        return NULL;
    }
    self->count = view.len / (Py_ssize_t)sizeof(Step);
    self->steps = PyMem_Malloc(view.len ? view.len : 1);
    if (self->steps == NULL) {
        PyBuffer_Release(&view);
        Py_DECREF(self);
        return PyErr_NoMemory();
    }
    memcpy(self->steps, view.buf, view.len);
    PyBuffer_Release(&view);
    for (Py_ssize_t s = 0; s < self->count; s++) {
        const Step *p = self->steps + s;
        if (p->op < OP_CLIP || p->op > OP_LAST || p->n <= 0 || p->k < 0 || !p->a || !p->out ||
            (p->op != OP_RELU && p->op != OP_COPY && p->op != OP_SOFTMAX && p->op != OP_MIN &&
             !p->b)) {
            PyErr_Format(PyExc_ValueError, "step %zd: op %d, n %d, k %d is not a step", s, p->op,
                         p->n, p->k);
            Py_DECREF(self);
            return NULL;
        }
    }
    Py_INCREF(keep);
    self->keep = keep;
    return (PyObject *)self;
}

static PyObject *program_run(Program *self, PyObject *Py_UNUSED(ignored)) {
    run_steps(self->steps, self->count);
    Py_RETURN_NONE;
}

static PyMethodDef program_methods[] = {
    {"run", (PyCFunction)program_run, METH_NOARGS, "Run the steps once (one scan)."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ProgramType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "svae_lab.deploy._rowkernel.Program",
    .tp_basicsize = sizeof(Program),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Program(steps: bytes, keep) -> steps of row_program.STEP_DTYPE, run one row at a time",
    .tp_new = program_new,
    .tp_dealloc = (destructor)program_dealloc,
    .tp_methods = program_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rowkernel", "One row through a bundle's graph (row_program.py).", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__rowkernel(void) {
    if (PyType_Ready(&ProgramType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&ProgramType);
    if (PyModule_AddObject(m, "Program", (PyObject *)&ProgramType) < 0) {
        Py_DECREF(&ProgramType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "STEP_SIZE", (long)sizeof(Step)) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
