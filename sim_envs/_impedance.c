/*
 * Compiled fast path of sim_envs.robot.ImpedanceController: the substep loop of ImpedanceEnv
 * (mj_step1 -> impedance torque -> ctrl -> mj_step2, n times) in C, so that Python is entered once per
 * control step instead of ~25 times per physics step.
 *
 * The torque law is ImpedanceController.compute() line for line (same operations in the same order, same
 * saturations, the nullspace term through mj_solveM + mju_cholFactor/mju_cholSolve, qfrc_bias added, then
 * the torque clamp); compute() stays the reference and tests/envs/test_native_controller.py checks that both
 * agree. Sums are plain left-to-right loops, where numpy's matmul may use BLAS: the two paths agree to
 * rounding (~1e-15 relative), not bit for bit. Build with -ffp-contract=off (setup.py does) so that the
 * compiler does not fuse multiply-adds.
 *
 * Independence from MuJoCo's ABI: this file includes no MuJoCo header and never reads an mjModel/mjData
 * field. The model and data are opaque pointers (MjModel._address / MjData._address of the Python
 * bindings) and every MuJoCo function is called through a pointer that Python resolved with ctypes in the
 * libmujoco shared library the bindings themselves load. The arrays are raw pointers into the live numpy
 * views of MjData (qpos/qvel/qfrc_bias of the arm, site_xpos/site_xmat of the tcp site, ctrl) and into
 * buffers owned by the Python controller (scratch Jacobians, target, gains, limits). The context struct
 * s2s_ctx is mirrored by sim_envs.native_controller.ImpedanceCtx (a ctypes.Structure, documented field by
 * field); layout() below reports this file's field offsets so that Python refuses a stale build.
 *
 * MuJoCo errors: mju_error inside mj_step1/mj_step2 calls the legacy global hook mju_user_error when no
 * thread-local handler is set (the bindings set one only around their own calls). s2s_substeps installs a
 * handler there for the duration of the loop that longjmps back and returns S2S_ERR_MUJOCO with the message
 * (s2s_last_error), which Python raises as mujoco.FatalError, as the Python loop would; the previous hook is
 * restored. Python calls s2s_substeps with the GIL held (ctypes.PyDLL), so two loops never swap the hook at
 * the same time.
 *
 * The CPython module itself (PyInit__impedance) only carries a docstring, layout() and source_sha256 (the
 * hash of this file at build time, from setup.py); the loop is the plain C function s2s_substeps, called
 * through ctypes.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <setjmp.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define S2S_EXPORT __declspec(dllexport)
#define S2S_TLS __declspec(thread)
#else
#define S2S_EXPORT __attribute__((visibility("default")))
#define S2S_TLS _Thread_local
#endif

#define S2S_ABI_VERSION 1
#ifndef S2S_SOURCE_SHA256 /* sha256 of this file, passed by setup.py: Python refuses a build of an older source */
#define S2S_SOURCE_SHA256 ""
#endif
#define S2S_NARM 7 /* arm joints */

/* return codes of s2s_substeps (>= 0: the loop ran) */
#define S2S_OK 0            /* n steps done */
#define S2S_NONFINITE 1     /* stopped after the step whose torque was not finite (stop_on_nonfinite) */
#define S2S_ERR_MUJOCO (-1) /* mju_error inside MuJoCo: message in s2s_last_error() */
#define S2S_ERR_ARGS (-2)   /* NULL context / function pointer, or n < 0 */
#define S2S_ERR_REENTRANT (-3)

/* MuJoCo function types, mjtNum = double (the Python bindings are built with double precision) */
typedef void (*s2s_step_fn)(const void* m, void* d);                                 /* mj_step1/2 */
typedef void (*s2s_jacsite_fn)(const void* m, const void* d, double* jacp, double* jacr, int site);
typedef void (*s2s_solvem_fn)(const void* m, void* d, double* x, const double* y, int n);
typedef void (*s2s_unary_fn)(double* res, const double* a);                         /* mat2Quat, negQuat */
typedef void (*s2s_mulquat_fn)(double* res, const double* a, const double* b);
typedef void (*s2s_quat2vel_fn)(double* res, const double* quat, double dt);
typedef double (*s2s_norm3_fn)(const double* v);
typedef int (*s2s_cholfactor_fn)(double* mat, int n, double mindiag);
typedef void (*s2s_cholsolve_fn)(double* res, const double* mat, const double* vec, int n);
typedef void (*s2s_error_fn)(const char* msg);

/* Mirrored by sim_envs.native_controller.ImpedanceCtx: keep both in the same order. */
typedef struct s2s_ctx {
  /* MuJoCo functions (ctypes addresses in libmujoco) */
  s2s_step_fn mj_step1;
  s2s_step_fn mj_step2;
  s2s_jacsite_fn mj_jacSite;
  s2s_solvem_fn mj_solveM;
  s2s_unary_fn mju_mat2Quat;
  s2s_unary_fn mju_negQuat;
  s2s_mulquat_fn mju_mulQuat;
  s2s_quat2vel_fn mju_quat2Vel;
  s2s_norm3_fn mju_norm3;
  s2s_cholfactor_fn mju_cholFactor;
  s2s_cholsolve_fn mju_cholSolve;
  s2s_error_fn* mju_user_error; /* address of the global hook, or NULL: errors then end the process */
  /* model and data, opaque */
  const void* m;
  void* d;
  /* live views into MjData */
  const double* q;         /* (7) data.qpos of the arm joints */
  const double* qd;        /* (7) data.qvel of the arm dofs */
  const double* bias;      /* (7) data.qfrc_bias of the arm dofs */
  const double* site_pos;  /* (3) data.site_xpos[tcp] */
  const double* site_mat;  /* (9) data.site_xmat[tcp] */
  double* ctrl;            /* (7) data.ctrl */
  /* controller buffers */
  double* jac;             /* (6, nv) [jacp; jacr] of the tcp site, row-major */
  double* jminv;           /* (6, nv) J M^-1 */
  const double* target_pos;  /* (3) target position */
  const double* target_quat; /* (4) target orientation (quaternion of the target matrix) */
  const double* q_home;    /* (7) nullspace posture */
  const double* kp;        /* (6) Cartesian stiffness, 3 position + 3 rotation */
  const double* kd;        /* (6) Cartesian damping */
  const double* tau_lo;    /* (7) torque limits */
  const double* tau_hi;    /* (7) */
  double* tau;             /* (7) out: the last torque (the controller's `tau`) */
  double* wrench;          /* (6) out: the last commanded wrench (the controller's `wrench`) */
  double emax_pos;         /* m, per-axis position error saturation */
  double emax_rot;         /* rad, rotation error norm saturation */
  double kn;               /* nullspace stiffness */
  double dn;               /* nullspace damping */
  double mindiag;          /* mju_cholFactor's mindiag */
  int nv;
  int site;                /* tcp site id */
  int dof0;                /* first arm dof (the 7 arm dofs are contiguous) */
  int stop_on_nonfinite;   /* in: stop after the first step whose torque is not finite */
  int steps_done;          /* out: physics steps completed by the last call */
  int nonfinite_step;      /* out: index of the first step with a non-finite torque, or -1 */
} s2s_ctx;

/* ---- error hook ------------------------------------------------------------------------------------- */

static S2S_TLS jmp_buf s2s_jmp;
static S2S_TLS int s2s_active = 0;
static S2S_TLS char s2s_msg[1024];
static s2s_error_fn s2s_prev_hook = NULL;

static void s2s_on_error(const char* msg) {
  if (s2s_active) {
    strncpy(s2s_msg, msg ? msg : "", sizeof(s2s_msg) - 1);
    s2s_msg[sizeof(s2s_msg) - 1] = '\0';
    longjmp(s2s_jmp, 1);
  }
  /* an error on a thread that is not inside s2s_substeps: what would have happened without us */
  if (s2s_prev_hook && s2s_prev_hook != s2s_on_error) {
    s2s_prev_hook(msg);
    return;
  }
  fprintf(stderr, "ERROR: %s\n", msg ? msg : "");
  exit(EXIT_FAILURE);
}

S2S_EXPORT const char* s2s_last_error(void) { return s2s_msg; }

/* ---- the torque law: ImpedanceController.compute() -------------------------------------------------- */

/* Writes ctx->tau; returns 1 if it is finite. */
static int s2s_torque(s2s_ctx* c) {
  const int nv = c->nv, o = c->dof0;
  double* jac = c->jac;
  double* jminv = c->jminv;
  double v[6], tmp6[6], y6[6], z6[6], tau0[S2S_NARM], tmp7[S2S_NARM];
  double quat[4], quat_err[4], lam[36];
  double* w = c->wrench;
  double* e_pos = w;
  double* e_rot = w + 3;
  double* tau = c->tau;
  int i, j, k, finite = 1;

  c->mj_jacSite(c->m, c->d, jac, jac + 3 * nv, c->site);
  for (i = 0; i < 6; i++) { /* v = J qd */
    double s = 0.0;
    for (j = 0; j < S2S_NARM; j++) s += jac[i * nv + o + j] * c->qd[j];
    v[i] = s;
  }
  /* position error, saturated per axis (np.minimum then np.maximum; NaN propagates as in numpy) */
  for (i = 0; i < 3; i++) {
    double e = c->target_pos[i] - c->site_pos[i];
    e = (e > c->emax_pos) ? c->emax_pos : e;
    e = (e < -c->emax_pos) ? -c->emax_pos : e;
    e_pos[i] = e;
  }
  /* orientation error log(R_target R^T), saturated on its norm */
  c->mju_mat2Quat(quat, c->site_mat);
  c->mju_negQuat(quat, quat);
  c->mju_mulQuat(quat_err, c->target_quat, quat);
  c->mju_quat2Vel(e_rot, quat_err, 1.0);
  {
    double n_rot = c->mju_norm3(e_rot);
    if (n_rot > c->emax_rot) {
      double s = c->emax_rot / n_rot;
      for (i = 0; i < 3; i++) e_rot[i] *= s;
    }
  }
  for (i = 0; i < 6; i++) w[i] = w[i] * c->kp[i];
  for (i = 0; i < 6; i++) tmp6[i] = v[i] * c->kd[i];
  for (i = 0; i < 6; i++) w[i] = w[i] - tmp6[i]; /* F = K e - D v */
  /* nullspace posture torque tau0, projected: N tau0 = tau0 - J^T Lambda J M^-1 tau0, folded into F */
  for (j = 0; j < S2S_NARM; j++) tau0[j] = c->q_home[j] - c->q[j];
  for (j = 0; j < S2S_NARM; j++) tau0[j] *= c->kn;
  for (j = 0; j < S2S_NARM; j++) tmp7[j] = c->qd[j] * c->dn;
  for (j = 0; j < S2S_NARM; j++) tau0[j] -= tmp7[j];
  c->mj_solveM(c->m, c->d, jminv, jac, 6);
  for (i = 0; i < 6; i++) { /* lam_inv = JMinv J^T */
    for (k = 0; k < 6; k++) {
      double s = 0.0;
      for (j = 0; j < S2S_NARM; j++) s += jminv[i * nv + o + j] * jac[k * nv + o + j];
      lam[i * 6 + k] = s;
    }
  }
  for (i = 0; i < 6; i++) { /* y6 = JMinv tau0 */
    double s = 0.0;
    for (j = 0; j < S2S_NARM; j++) s += jminv[i * nv + o + j] * tau0[j];
    y6[i] = s;
  }
  c->mju_cholFactor(lam, 6, c->mindiag);
  c->mju_cholSolve(z6, lam, y6, 6);
  for (i = 0; i < 6; i++) w[i] -= z6[i];
  for (j = 0; j < S2S_NARM; j++) { /* tau = J^T w + tau0 + qfrc_bias, clamped */
    double s = 0.0;
    for (i = 0; i < 6; i++) s += jac[i * nv + o + j] * w[i];
    tau[j] = s;
  }
  for (j = 0; j < S2S_NARM; j++) tau[j] += tau0[j];
  for (j = 0; j < S2S_NARM; j++) tau[j] += c->bias[j];
  for (j = 0; j < S2S_NARM; j++) {
    double t = tau[j];
    t = (t > c->tau_hi[j]) ? c->tau_hi[j] : t;
    t = (t < c->tau_lo[j]) ? c->tau_lo[j] : t;
    tau[j] = t;
    if (!isfinite(t)) finite = 0;
  }
  return finite;
}

/* ---- the substep loop --------------------------------------------------------------------------------- */

static int s2s_check(const s2s_ctx* c) {
  return c->mj_step1 && c->mj_step2 && c->mj_jacSite && c->mj_solveM && c->mju_mat2Quat && c->mju_negQuat &&
         c->mju_mulQuat && c->mju_quat2Vel && c->mju_norm3 && c->mju_cholFactor && c->mju_cholSolve && c->m &&
         c->d && c->q && c->qd && c->bias && c->site_pos && c->site_mat && c->ctrl && c->jac && c->jminv &&
         c->target_pos && c->target_quat && c->q_home && c->kp && c->kd && c->tau_lo && c->tau_hi && c->tau &&
         c->wrench && c->nv >= c->dof0 + S2S_NARM && c->dof0 >= 0;
}

/* n times: mj_step1; torque; ctrl = torque; mj_step2. Returns an S2S_* code; ctx->steps_done is set. */
S2S_EXPORT int s2s_substeps(s2s_ctx* ctx, int n) {
  s2s_error_fn* hook;
  volatile int done = 0;
  int rc = S2S_OK;
  if (!ctx) return S2S_ERR_ARGS;
  ctx->steps_done = 0;
  ctx->nonfinite_step = -1;
  if (n < 0 || !s2s_check(ctx)) return S2S_ERR_ARGS;
  if (s2s_active) return S2S_ERR_REENTRANT;
  hook = ctx->mju_user_error;
  s2s_msg[0] = '\0';
  if (hook) {
    s2s_prev_hook = *hook;
    *hook = s2s_on_error;
  }
  s2s_active = 1;
  if (setjmp(s2s_jmp) == 0) {
    int k;
    for (k = 0; k < n; k++) {
      int finite;
      ctx->mj_step1(ctx->m, ctx->d);
      finite = s2s_torque(ctx);
      memcpy(ctx->ctrl, ctx->tau, S2S_NARM * sizeof(double));
      ctx->mj_step2(ctx->m, ctx->d);
      done = k + 1;
      if (!finite && ctx->nonfinite_step < 0) {
        ctx->nonfinite_step = k;
        if (ctx->stop_on_nonfinite) {
          rc = S2S_NONFINITE;
          break;
        }
      }
    }
  } else {
    rc = S2S_ERR_MUJOCO;
  }
  s2s_active = 0;
  if (hook) {
    *hook = s2s_prev_hook;
    s2s_prev_hook = NULL;
  }
  ctx->steps_done = done;
  return rc;
}

/* ---- CPython module: docstring + layout() ----------------------------------------------------------- */

#define S2S_FIELD(name) {#name, offsetof(s2s_ctx, name)}
static const struct {
  const char* name;
  size_t offset;
} s2s_fields[] = {
    S2S_FIELD(mj_step1),     S2S_FIELD(mj_step2),      S2S_FIELD(mj_jacSite),     S2S_FIELD(mj_solveM),
    S2S_FIELD(mju_mat2Quat), S2S_FIELD(mju_negQuat),   S2S_FIELD(mju_mulQuat),    S2S_FIELD(mju_quat2Vel),
    S2S_FIELD(mju_norm3),    S2S_FIELD(mju_cholFactor), S2S_FIELD(mju_cholSolve), S2S_FIELD(mju_user_error),
    S2S_FIELD(m),            S2S_FIELD(d),             S2S_FIELD(q),              S2S_FIELD(qd),
    S2S_FIELD(bias),         S2S_FIELD(site_pos),      S2S_FIELD(site_mat),       S2S_FIELD(ctrl),
    S2S_FIELD(jac),          S2S_FIELD(jminv),         S2S_FIELD(target_pos),     S2S_FIELD(target_quat),
    S2S_FIELD(q_home),       S2S_FIELD(kp),            S2S_FIELD(kd),             S2S_FIELD(tau_lo),
    S2S_FIELD(tau_hi),       S2S_FIELD(tau),           S2S_FIELD(wrench),         S2S_FIELD(emax_pos),
    S2S_FIELD(emax_rot),     S2S_FIELD(kn),            S2S_FIELD(dn),             S2S_FIELD(mindiag),
    S2S_FIELD(nv),           S2S_FIELD(site),          S2S_FIELD(dof0),           S2S_FIELD(stop_on_nonfinite),
    S2S_FIELD(steps_done),   S2S_FIELD(nonfinite_step),
};

static PyObject* s2s_layout(PyObject* self, PyObject* args) {
  const Py_ssize_t n = (Py_ssize_t)(sizeof(s2s_fields) / sizeof(s2s_fields[0]));
  PyObject* fields = PyTuple_New(n);
  Py_ssize_t i;
  (void)self;
  (void)args;
  if (!fields) return NULL;
  for (i = 0; i < n; i++) {
    PyObject* item = Py_BuildValue("(sn)", s2s_fields[i].name, (Py_ssize_t)s2s_fields[i].offset);
    if (!item) {
      Py_DECREF(fields);
      return NULL;
    }
    PyTuple_SET_ITEM(fields, i, item);
  }
  return Py_BuildValue("(inN)", S2S_ABI_VERSION, (Py_ssize_t)sizeof(s2s_ctx), fields);
}

static PyMethodDef s2s_methods[] = {
    {"layout", s2s_layout, METH_NOARGS,
     "layout() -> (abi_version, sizeof(s2s_ctx), ((field, offset), ...)) of this build."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef s2s_module = {
    PyModuleDef_HEAD_INIT,
    "sim_envs._impedance",
    "Compiled substep loop of sim_envs.robot.ImpedanceController (see sim_envs/_impedance.c).\n\n"
    "The loop is the exported C function s2s_substeps(s2s_ctx*, int), called through ctypes by\n"
    "sim_envs.native_controller; this module only gives the shared library a path and reports the\n"
    "context layout.",
    0,
    s2s_methods,
    NULL,
    NULL,
    NULL,
    NULL,
};

PyMODINIT_FUNC PyInit__impedance(void) {
  PyObject* mod = PyModule_Create(&s2s_module);
  if (mod && PyModule_AddStringConstant(mod, "source_sha256", S2S_SOURCE_SHA256) < 0) {
    Py_DECREF(mod);
    return NULL;
  }
  return mod;
}
