/* The collision LSTM's arithmetic: forward, backward and Adam for PyTorch's nn.LSTM(input_size=1) followed by
 * nn.Linear(hidden, 1), over float32 parameters laid out flat in named_parameters() order (weight_ih, weight_hh,
 * bias_ih, bias_hh, head weight, head bias; gates i, f, g, o as PyTorch orders them).
 *
 * Samples are processed in blocks stored feature-major (a row of `stride` samples per feature), so that the
 * loops over samples are innermost and vectorise. collision_learner/core/lstm_kernel.py holds the algorithm around
 * these functions and calls in once per epoch or per evaluation. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Samples in one vector register's worth of work; every stride is a multiple of it. */
#define LANE 8
/* Samples evaluated together when only the logits are wanted. */
#define EVALUATION_BLOCK 256

/* tanh as a rational function (Eigen's float approximation, within a few ulp of tanhf), so that it vectorises. */
static inline float tanh_rational(float x) {
    const float limit = 7.90531110763549805f;
    x = x < -limit ? -limit : x > limit ? limit : x;
    const float x2 = x * x;
    float p = -2.76076847742355e-16f;
    p = p * x2 + 2.00018790482477e-13f;
    p = p * x2 + -8.60467152213735e-11f;
    p = p * x2 + 5.12229709037114e-08f;
    p = p * x2 + 1.48572235717979e-05f;
    p = p * x2 + 6.37261928875436e-04f;
    p = p * x2 + 4.89352455891786e-03f;
    p = p * x;
    float q = 1.19825839466702e-06f;
    q = q * x2 + 1.18534705686654e-04f;
    q = q * x2 + 2.26843463243900e-03f;
    q = q * x2 + 4.89352518554385e-03f;
    return p / q;
}

static inline float sigmoid(float x) { return 0.5f * tanh_rational(0.5f * x) + 0.5f; }

int lstm_parameter_count(int hidden) { return 4 * hidden * (hidden + 3) + hidden + 1; }

typedef struct {
    int hidden, steps, stride, count;
    float *inputs;      /* [steps][stride] */
    float *targets;     /* [stride] */
    float *gates;       /* [steps][4 hidden][stride], after their activations */
    float *cells;       /* [steps + 1][hidden][stride]; step 0 is the zero state */
    float *cell_tanh;   /* [steps][hidden][stride] */
    float *outputs;     /* [steps + 1][hidden][stride]; step 0 is the zero state */
    float *logits;      /* [stride] */
    float *d_logits;    /* [stride] */
    float *d_gates;     /* [4 hidden][stride] */
    float *d_h, *d_c;   /* [hidden][stride] */
} Block;

static void release(Block *block) {
    float *arrays[] = {block->inputs, block->targets, block->gates, block->cells, block->cell_tanh,
                       block->outputs, block->logits, block->d_logits, block->d_gates, block->d_h, block->d_c};
    for (size_t j = 0; j < sizeof arrays / sizeof *arrays; j++) free(arrays[j]);
}

/* Zeroed, so that the lanes computed past a block's count stay finite; returns 0 when out of memory. */
static int allocate(Block *block, int hidden, int steps, int64_t capacity) {
    const size_t stride = (size_t)((capacity + LANE - 1) / LANE * LANE), H = hidden, T = steps;
    memset(block, 0, sizeof *block);
    block->hidden = hidden;
    block->steps = steps;
    block->stride = (int)stride;
    block->inputs = calloc(T * stride, sizeof(float));
    block->targets = calloc(stride, sizeof(float));
    block->gates = calloc(T * 4 * H * stride, sizeof(float));
    block->cells = calloc((T + 1) * H * stride, sizeof(float));
    block->cell_tanh = calloc(T * H * stride, sizeof(float));
    block->outputs = calloc((T + 1) * H * stride, sizeof(float));
    block->logits = calloc(stride, sizeof(float));
    block->d_logits = calloc(stride, sizeof(float));
    block->d_gates = calloc(4 * H * stride, sizeof(float));
    block->d_h = calloc(H * stride, sizeof(float));
    block->d_c = calloc(H * stride, sizeof(float));
    if (block->inputs && block->targets && block->gates && block->cells && block->cell_tanh && block->outputs
        && block->logits && block->d_logits && block->d_gates && block->d_h && block->d_c)
        return 1;
    release(block);
    return 0;
}

/* Rows order[0..count) of events (N, steps) and their targets into the block, time-major. */
static void gather(Block *block, const float *events, const float *targets, const int64_t *order, int count) {
    const int stride = block->stride, T = block->steps;
    block->count = count;
    for (int t = 0; t < T; t++)
        for (int b = 0; b < count; b++) block->inputs[t * stride + b] = events[order[b] * T + t];
    if (targets)
        for (int b = 0; b < count; b++) block->targets[b] = targets[order[b]];
}

/* One LSTM step over the first n samples: gates from x and the previous state (h == NULL: the zero state, with c
 * zero too), then the new cell c_next, its tanh and the output h_next. Rows are `stride` apart. */
static void cell(const float *parameters, int H, int n, int stride, const float *x, const float *h, const float *c,
                 float *gates, float *c_next, float *tanh_c, float *h_next) {
    const int G = 4 * H;
    const float *w_ih = parameters, *w_hh = w_ih + G, *b_ih = w_hh + G * H, *b_hh = b_ih + G;
    /* A lane of samples at a time, so that each gate's sum stays in a register across the hidden units. */
    for (int lane = 0; lane < n; lane += LANE)
        for (int g = 0; g < G; g++) {
            const float w = w_ih[g], bias = b_ih[g] + b_hh[g];
            float sum[LANE];
#pragma omp simd
            for (int j = 0; j < LANE; j++) sum[j] = x[lane + j] * w + bias;
            if (h)
                for (int k = 0; k < H; k++) {
                    const float u = w_hh[g * H + k];
#pragma omp simd
                    for (int j = 0; j < LANE; j++) sum[j] += u * h[k * stride + lane + j];
                }
            float *row = gates + g * stride + lane;
            if (g >= 2 * H && g < 3 * H)
#pragma omp simd
                for (int j = 0; j < LANE; j++) row[j] = tanh_rational(sum[j]);
            else
#pragma omp simd
                for (int j = 0; j < LANE; j++) row[j] = sigmoid(sum[j]);
        }
    for (int k = 0; k < H; k++) {
        const float *restrict i = gates + k * stride, *restrict f = gates + (H + k) * stride;
        const float *restrict g = gates + (2 * H + k) * stride, *restrict o = gates + (3 * H + k) * stride;
        const float *restrict c_prev = c + k * stride;
        float *restrict c_new = c_next + k * stride, *restrict tanh_new = tanh_c + k * stride;
        float *restrict h_new = h_next + k * stride;
        const float keep = h ? 1.0f : 0.0f;
#pragma GCC ivdep
        for (int b = 0; b < n; b++) {
            const float state = keep * f[b] * c_prev[b] + i[b] * g[b];
            const float squashed = tanh_rational(state);
            c_new[b] = state;
            tanh_new[b] = squashed;
            h_new[b] = o[b] * squashed;
        }
    }
}

/* The head: logits = w_out . h + b_out. */
static void head(const float *parameters, int H, int n, int stride, const float *h, float *logits) {
    const float *w_out = parameters + 4 * H * (H + 3);
    for (int b = 0; b < n; b++) logits[b] = w_out[H];
    for (int k = 0; k < H; k++)
        for (int b = 0; b < n; b++) logits[b] += w_out[k] * h[k * stride + b];
}

static void forward(const float *parameters, Block *block) {
    const int H = block->hidden, G = 4 * H, T = block->steps, n = block->count, stride = block->stride;
    const size_t state = (size_t)H * stride;
    for (int t = 0; t < T; t++)
        cell(parameters, H, n, stride, block->inputs + t * stride, t ? block->outputs + t * state : NULL,
             block->cells + t * state, block->gates + (size_t)t * G * stride, block->cells + (t + 1) * state,
             block->cell_tanh + t * state, block->outputs + (t + 1) * state);
    head(parameters, H, n, stride, block->outputs + T * state, block->logits);
}

/* Gradients of the mean class-weighted binary cross-entropy over the block (PyTorch's BCEWithLogitsLoss with
 * pos_weight) into gradients, flat like the parameters and overwritten. */
static void backward(const float *parameters, Block *block, float pos_weight, float *gradients) {
    const int H = block->hidden, G = 4 * H, T = block->steps, n = block->count, stride = block->stride;
    const size_t state = (size_t)H * stride;
    const float *w_hh = parameters + G, *w_out = parameters + 4 * H * (H + 3);
    float *g_ih = gradients, *g_hh = g_ih + G, *gb_ih = g_hh + G * H, *gb_hh = gb_ih + G, *g_out = gb_hh + G;
    float *d_logits = block->d_logits, *d_gates = block->d_gates, *d_h = block->d_h, *d_c = block->d_c;
    memset(gradients, 0, sizeof(float) * lstm_parameter_count(H));
    float total = 0.0f;
    for (int b = 0; b < n; b++) {
        const float y = block->targets[b], p = sigmoid(block->logits[b]);
        d_logits[b] = ((pos_weight * y + 1.0f - y) * p - pos_weight * y) / (float)n;
        total += d_logits[b];
    }
    g_out[H] = total;
    const float *h_last = block->outputs + T * state;
    for (int k = 0; k < H; k++) {
        float sum = 0.0f;
        for (int b = 0; b < n; b++) {
            sum += d_logits[b] * h_last[k * stride + b];
            d_h[k * stride + b] = d_logits[b] * w_out[k];
            d_c[k * stride + b] = 0.0f;
        }
        g_out[k] = sum;
    }
    for (int t = T - 1; t >= 0; t--) {
        const float *gates = block->gates + (size_t)t * G * stride;
        const float *c_prev = block->cells + t * state, *tanh_c = block->cell_tanh + t * state;
        for (int k = 0; k < H; k++) {
            const float *restrict i = gates + k * stride, *restrict f = gates + (H + k) * stride;
            const float *restrict g = gates + (2 * H + k) * stride, *restrict o = gates + (3 * H + k) * stride;
            const float *restrict tc = tanh_c + k * stride, *restrict c = c_prev + k * stride;
            const float *restrict dh = d_h + k * stride;
            float *restrict dc = d_c + k * stride;
            float *restrict di = d_gates + k * stride, *restrict df = d_gates + (H + k) * stride;
            float *restrict dg = d_gates + (2 * H + k) * stride, *restrict d_o = d_gates + (3 * H + k) * stride;
#pragma GCC ivdep
            for (int b = 0; b < n; b++) {
                const float d_cell = dc[b] + dh[b] * o[b] * (1.0f - tc[b] * tc[b]);
                d_o[b] = dh[b] * tc[b] * o[b] * (1.0f - o[b]);
                di[b] = d_cell * g[b] * i[b] * (1.0f - i[b]);
                df[b] = d_cell * c[b] * f[b] * (1.0f - f[b]);
                dg[b] = d_cell * i[b] * (1.0f - g[b] * g[b]);
                dc[b] = d_cell * f[b];
            }
        }
        const float *x = block->inputs + t * stride;
        for (int gate = 0; gate < G; gate++) {
            const float *dz = d_gates + gate * stride;
            float by_input = 0.0f, sum = 0.0f;
            for (int b = 0; b < n; b++) {
                by_input += dz[b] * x[b];
                sum += dz[b];
            }
            g_ih[gate] += by_input;
            gb_ih[gate] += sum;
        }
        if (t == 0) break;
        const float *h_prev = block->outputs + t * state;
        for (int gate = 0; gate < G; gate++) {
            const float *dz = d_gates + gate * stride;
            for (int k = 0; k < H; k++) {
                const float *hk = h_prev + k * stride;
                float sum = 0.0f;
                for (int b = 0; b < n; b++) sum += dz[b] * hk[b];
                g_hh[gate * H + k] += sum;
            }
        }
        for (int lane = 0; lane < n; lane += LANE)
            for (int k = 0; k < H; k++) {
                float sum[LANE] = {0.0f};
                for (int gate = 0; gate < G; gate++) {
                    const float u = w_hh[gate * H + k];
#pragma omp simd
                    for (int j = 0; j < LANE; j++) sum[j] += u * d_gates[gate * stride + lane + j];
                }
#pragma omp simd
                for (int j = 0; j < LANE; j++) d_h[k * stride + lane + j] = sum[j];
            }
    }
    memcpy(gb_hh, gb_ih, sizeof(float) * G);
}

/* Logits of events (count, steps) into logits (count); returns 0, or -1 when out of memory. */
int lstm_logits(const float *parameters, int hidden, const float *events, int64_t count, int steps, float *logits) {
    Block block;
    int64_t order[EVALUATION_BLOCK];
    if (count == 0) return 0;
    if (!allocate(&block, hidden, steps, count < EVALUATION_BLOCK ? count : EVALUATION_BLOCK)) return -1;
    for (int64_t start = 0; start < count; start += EVALUATION_BLOCK) {
        const int n = count - start < EVALUATION_BLOCK ? (int)(count - start) : EVALUATION_BLOCK;
        for (int b = 0; b < n; b++) order[b] = start + b;
        gather(&block, events, NULL, order, n);
        forward(parameters, &block);
        memcpy(logits + start, block.logits, sizeof(float) * n);
    }
    release(&block);
    return 0;
}

/* Logits of every event whose n readings are each one of readings[0..R) and whose speed is one of speeds[0..S),
 * in itertools.product's order (windows first, speed last). Events that share their first readings share the
 * LSTM's state after them, so each distinct prefix is computed once: R + R^2 + ... + R^n S cells in all, not
 * (n + 1) R^n S. Returns 0, or -1 when out of memory. */
int lstm_logits_of_all_events(const float *parameters, int hidden, const float *readings, int R, int window,
                              const float *speeds, int S, float *logits) {
    const int H = hidden;
    int64_t parents = 1;
    for (int level = 0; level < window; level++) parents *= R;
    float *h_level = calloc((size_t)parents * H, sizeof(float)), *c_level = calloc((size_t)parents * H, sizeof(float));
    float *h_next = calloc((size_t)parents * H, sizeof(float)), *c_next = calloc((size_t)parents * H, sizeof(float));
    Block block;
    int ok = h_level && c_level && h_next && c_next && allocate(&block, hidden, 1, EVALUATION_BLOCK);
    const int stride = ok ? block.stride : 0;
    int64_t states = 1;
    for (int level = 0; ok && level <= window; level++) {
        const int choices = level < window ? R : S;
        const float *values = level < window ? readings : speeds;
        const int64_t children = states * choices;
        for (int64_t start = 0; start < children; start += EVALUATION_BLOCK) {
            const int n = children - start < EVALUATION_BLOCK ? (int)(children - start) : EVALUATION_BLOCK;
            for (int b = 0; b < n; b++) {
                const int64_t child = start + b, parent = child / choices;
                block.inputs[b] = values[child % choices];
                for (int k = 0; k < H; k++) {
                    block.outputs[k * stride + b] = h_level[parent * H + k];
                    block.cells[k * stride + b] = c_level[parent * H + k];
                }
            }
            float *h_out = block.outputs + (size_t)H * stride, *c_out = block.cells + (size_t)H * stride;
            cell(parameters, H, n, stride, block.inputs, level ? block.outputs : NULL, block.cells, block.gates,
                 c_out, block.cell_tanh, h_out);
            if (level == window) {
                head(parameters, H, n, stride, h_out, logits + start);
                continue;
            }
            for (int b = 0; b < n; b++)
                for (int k = 0; k < H; k++) {
                    h_next[(start + b) * H + k] = h_out[k * stride + b];
                    c_next[(start + b) * H + k] = c_out[k * stride + b];
                }
        }
        float *swap = h_level;
        h_level = h_next;
        h_next = swap;
        swap = c_level;
        c_level = c_next;
        c_next = swap;
        states = children;
    }
    if (ok) release(&block);
    free(h_level);
    free(c_level);
    free(h_next);
    free(c_next);
    return ok ? 0 : -1;
}

/* The gradient of one batch (the rows order[0..count) of events), for the tests against autograd. */
int lstm_gradients(const float *parameters, int hidden, const float *events, const float *targets, int steps,
                   const int64_t *order, int count, float pos_weight, float *gradients) {
    Block block;
    if (!allocate(&block, hidden, steps, count)) return -1;
    gather(&block, events, targets, order, count);
    forward(parameters, &block);
    backward(parameters, &block, pos_weight, gradients);
    release(&block);
    return 0;
}

/* One epoch of mini-batch Adam over the batches of order (count rows of events, batch_size at a time): torch.optim's
 * Adam, after a decoupled weight decay of learning_rate x weight_decay. Returns Adam's step count after it, or -1
 * when out of memory. */
int64_t lstm_train_epoch(float *parameters, float *first_moments, float *second_moments, int hidden,
                         const float *events, const float *targets, int steps, const int64_t *order, int64_t count,
                         int batch_size, float pos_weight, double learning_rate, double weight_decay, double beta1,
                         double beta2, double eps, int64_t adam_steps) {
    const int P = lstm_parameter_count(hidden);
    if (count == 0) return adam_steps;
    float *gradients = malloc(sizeof(float) * P);
    Block block;
    if (!gradients || !allocate(&block, hidden, steps, count < batch_size ? count : batch_size)) {
        free(gradients);
        return -1;
    }
    const float decay = (float)(1.0 - learning_rate * weight_decay);
    const float keep1 = (float)(1.0 - beta1), b2 = (float)beta2, keep2 = (float)(1.0 - beta2), e = (float)eps;
    for (int64_t start = 0; start < count; start += batch_size) {
        const int n = count - start < batch_size ? (int)(count - start) : batch_size;
        gather(&block, events, targets, order + start, n);
        forward(parameters, &block);
        backward(parameters, &block, pos_weight, gradients);
        adam_steps++;
        const float correction2 = (float)sqrt(1.0 - pow(beta2, (double)adam_steps));
        const float step = (float)(-learning_rate / (1.0 - pow(beta1, (double)adam_steps)));
        for (int j = 0; j < P; j++) {
            const float g = gradients[j];
            if (weight_decay != 0.0) parameters[j] *= decay;
            first_moments[j] += keep1 * (g - first_moments[j]);
            second_moments[j] = second_moments[j] * b2 + keep2 * g * g;
            parameters[j] += step * first_moments[j] / (sqrtf(second_moments[j]) / correction2 + e);
        }
    }
    release(&block);
    free(gradients);
    return adam_steps;
}

/* An importable module of its own, so that Python finds this library as it finds any extension; its functions are
 * called through ctypes. */
static struct PyModuleDef lstm_kernel_module = {PyModuleDef_HEAD_INIT, "_lstm_kernel",
                                                "The collision LSTM's arithmetic; see lstm_kernel.py.", -1, NULL};

PyMODINIT_FUNC PyInit__lstm_kernel(void) { return PyModule_Create(&lstm_kernel_module); }
