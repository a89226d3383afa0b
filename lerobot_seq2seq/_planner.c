/* Greedy via-point planning for one environment (batch 1), in C: the loop of
 * lerobot_seq2seq/planner.py's GreedyTransformerPlanner, same weights, same arithmetic up to float32
 * summation order. At batch 1 the PyTorch loop is bound by per-op overhead (~28 ops per via-point, a few
 * microseconds each); here a via-point costs its ~270k multiply-adds.
 *
 * Matrices are the planner's re-laid weights, row-major (in, out): y = x W (+ b). Letters as in planner.py:
 * L layers, H width, h heads (e = H / h), F feed-forward width, K components, D via-point size, M steps.
 * Per layer, six float32 arrays (pointers in this order):
 *   w_qkv (H, 3H) with LayerNorm-1's affine and q's 1/sqrt(e) folded in; b_qkv (3H);
 *   w_proj (H + 1, H): projection and, as its last row, its bias;
 *   w1 (H, F) with LayerNorm-2's affine and GELU's 1/sqrt(2) folded in; b1 (F);
 *   w2 (F + 1, H): [W2 / sqrt(2); b2].
 * Loop (as planner.py): x = c_t + p_{t-1} W_pose; per layer: y = LN(x); qkv = y W_qkv + b -> cache[t];
 * attention of q over keys/values 0..t per head; x += [a, 1] W_proj; u = LN(x) W1 + b1;
 * x += [u + u erf(u), 1] W2; then out = LN_f(x) W_head + b_head (K D means, K logits); p_t = the means of
 * the first maximal logit (torch.argmax's tie rule).
 *
 * Exported through a tiny Python extension module so that setuptools builds it with the package; Python
 * calls `s2s_greedy_plan` with ctypes (lerobot_seq2seq/planner.py).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#if defined(_WIN32)
#define S2S_EXPORT __declspec(dllexport)
#else
#define S2S_EXPORT __attribute__((visibility("default")))
#endif

#define S2S_PLANNER_ABI 1

/* The matrix-vector products are most of the work: on x86-64 Linux with GCC, build them for AVX2 as well,
 * chosen at load time by the CPU (function multi-versioning); elsewhere, the baseline build only. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define S2S_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define S2S_CLONES
#endif

/* out[j] = b[j] + sum_i x[i] W[i, j] for W (n_in, n_out) row-major; b may be NULL (then out = out + x W
 * when accumulate, else x W). Written as axpy over rows so the inner loop runs over contiguous memory. */
S2S_CLONES static void matvec(const float *x, const float *W, const float *b, float *out, int n_in, int n_out,
                   int accumulate) {
  if (b != NULL)
    memcpy(out, b, sizeof(float) * (size_t)n_out);
  else if (!accumulate)
    memset(out, 0, sizeof(float) * (size_t)n_out);
  for (int i = 0; i < n_in; ++i) {
    const float xi = x[i];
    const float *row = W + (size_t)i * (size_t)n_out;
    for (int j = 0; j < n_out; ++j) out[j] += xi * row[j];
  }
}

static void layer_norm(const float *x, float *y, int n, float eps) {
  double mean = 0.0, var = 0.0;
  for (int i = 0; i < n; ++i) mean += x[i];
  mean /= n;
  for (int i = 0; i < n; ++i) {
    const double d = x[i] - mean;
    var += d * d;
  }
  var /= n;  /* biased, like torch.layer_norm */
  const float inv = (float)(1.0 / sqrt(var + (double)eps));
  const float m = (float)mean;
  for (int i = 0; i < n; ++i) y[i] = (x[i] - m) * inv;
}

/* Returns 0, or -1 on bad sizes. work must hold L*M*3H + 3H + 2H + (H+1) + (F+1) + (KD+K) + M floats. */
S2S_EXPORT int s2s_greedy_plan(int L, int H, int n_heads, int F, int K, int D, int M,
                               const float *const *layer_weights, const float *eps, const float *w_head,
                               const float *b_head, const float *w_pose, const float *c, const float *prev0,
                               float *work, float *plan) {
  if (L < 1 || H < 1 || n_heads < 1 || H % n_heads != 0 || F < 1 || K < 1 || D < 1 || M < 1) return -1;
  const int e = H / n_heads, H3 = 3 * H, KD = K * D;
  float *cache = work;                              /* (L, M, 3H) */
  float *x = cache + (size_t)L * M * H3;            /* (H) */
  float *y = x + H;                                 /* (H) */
  float *attn = y + H;                              /* (H + 1), last = 1 */
  float *hidden = attn + H + 1;                     /* (F + 1), last = 1 */
  float *out = hidden + F + 1;                      /* (K D + K) */
  float *scores = out + KD + K;                     /* (M) */
  attn[H] = 1.0f;
  hidden[F] = 1.0f;
  const float *prev = prev0;
  for (int t = 0; t < M; ++t) {
    memcpy(x, c + (size_t)t * H, sizeof(float) * (size_t)H);
    matvec(prev, w_pose, NULL, x, D, H, 1); /* pose token */
    for (int l = 0; l < L; ++l) {
      const float *const *w = layer_weights + 6 * l;
      float *qkv = cache + ((size_t)l * M + t) * H3;
      layer_norm(x, y, H, eps[2 * l]);
      matvec(y, w[0], w[1], qkv, H, H3, 0);
      for (int hd = 0; hd < n_heads; ++hd) { /* attention of head hd over steps 0..t */
        const float *q = qkv + hd * e;
        float smax = -INFINITY;
        for (int s = 0; s <= t; ++s) {
          const float *k = cache + ((size_t)l * M + s) * H3 + H + hd * e;
          float dot = 0.0f;
          for (int i = 0; i < e; ++i) dot += q[i] * k[i];
          scores[s] = dot;
          if (dot > smax) smax = dot;
        }
        float total = 0.0f;
        for (int s = 0; s <= t; ++s) {
          scores[s] = expf(scores[s] - smax);
          total += scores[s];
        }
        float *a = attn + hd * e;
        memset(a, 0, sizeof(float) * (size_t)e);
        for (int s = 0; s <= t; ++s) {
          const float *v = cache + ((size_t)l * M + s) * H3 + 2 * H + hd * e;
          const float ws = scores[s] / total;
          for (int i = 0; i < e; ++i) a[i] += ws * v[i];
        }
      }
      matvec(attn, w[2], NULL, x, H + 1, H, 1); /* x += [a, 1] W_proj */
      layer_norm(x, y, H, eps[2 * l + 1]);
      matvec(y, w[3], w[4], hidden, H, F, 0);
      for (int j = 0; j < F; ++j) hidden[j] += hidden[j] * erff(hidden[j]); /* sqrt(2) gelu(u sqrt(2)) */
      matvec(hidden, w[5], NULL, x, F + 1, H, 1); /* x += [g, 1] W2 */
    }
    layer_norm(x, y, H, eps[2 * L]);
    matvec(y, w_head, b_head, out, H, KD + K, 0);
    int best = 0;
    for (int k = 1; k < K; ++k)
      if (out[KD + k] > out[KD + best]) best = k;
    float *p = plan + (size_t)t * D;
    memcpy(p, out + (size_t)best * D, sizeof(float) * (size_t)D);
    prev = p;
  }
  return 0;
}

S2S_EXPORT int s2s_planner_abi(void) { return S2S_PLANNER_ABI; }

static struct PyModuleDef planner_module = {
    PyModuleDef_HEAD_INIT, "_planner",
    "Compiled batch-1 greedy planner; called through ctypes by lerobot_seq2seq/planner.py.", -1, NULL,
};

PyMODINIT_FUNC PyInit__planner(void) { return PyModule_Create(&planner_module); }
