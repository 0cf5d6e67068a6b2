/* The closed loop of qsmc.sim in C: the same flight as the Python loop, bit for bit.
 *
 * qsmc/kernel.py encodes a Setup (controller gains and states, trajectory, faults, disturbance,
 * noise) into flat double arrays and drives this kernel in chunks of steps; every expression
 * here mirrors its Python original operation for operation (named in each comment), so that the
 * IEEE results are identical. Build with -ffp-contract=off and -fno-builtin (no FMA, no folding of
 * libm calls) and never with -ffast-math. Where the Python original raises (pow overflow, math
 * domain errors, round of inf/nan), the failure is reported by kind (ERR_*), first one wins.
 *
 * Every index into the parameter block, the axis laws' parameters and states and the log row, and
 * every exit and error code, is a name from _kernel_layout.h, generated from qsmc's declarations in
 * Python (python -m qsmc.kernel --write-header; see docs/loop.md).
 *
 * mj_step is called through the function pointer of the MuJoCo library the Python bindings loaded;
 * mjData fields are read with the headers of the same MuJoCo version (checked at import).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <setjmp.h>
#include <string.h>
#include <mujoco/mujoco.h>

#include "_kernel_layout.h"

/* ------------------------------------------------------------------ numerical failures (ERR_*) */
static inline void fail(int *err, int code) { if (*err == ERR_NONE) *err = code; }

/* The default: branch of every switch on a code: a code this file does not implement ends the step with
 * ERR_UNIMPLEMENTED, never with a made-up value. kernel.py refuses such a flight before it starts (it asks
 * implemented(), which runs these same switches), so this is the last guard, not the way a flight ends. */
static inline void unimplemented(int *err) { *err = ERR_UNIMPLEMENTED; }

/* base.sig: math.copysign(abs(x) ** a, x); float_pow raises OverflowError on an inf result. */
static inline double sig(double x, double a, int *err) {
  double ax = fabs(x);
  double r = pow(ax, a);
  if (isinf(r) && isfinite(ax) && isfinite(a)) fail(err, ERR_OVERFLOW);
  return copysign(r, x);
}

/* base.sat */
static inline double sat(double x, double width) {
  if (width <= 0.0) return (double)((x > 0.0) - (x < 0.0));
  double y = x / width;
  return y > 1.0 ? 1.0 : y < -1.0 ? -1.0 : y;
}

/* math.sin / math.cos: ValueError for an infinite argument */
static inline double msin(double x, int *err) { if (isinf(x)) fail(err, ERR_DOMAIN); return sin(x); }
static inline double mcos(double x, int *err) { if (isinf(x)) fail(err, ERR_DOMAIN); return cos(x); }

/* command_filter.wrap_near: angle + 2.0 * math.pi * round((near - angle) / (2.0 * math.pi)) */
static inline double wrap_near(double angle, double near, int *err) {
  double q = (near - angle) / (2.0 * M_PI);
  if (!isfinite(q)) { fail(err, ERR_NONFINITE_INT); return angle; }
  double k = nearbyint(q) + 0.0; /* round half to even; Python's int has no -0 */
  return angle + 2.0 * M_PI * k;
}

/* copysign(min(abs(nu), nu_max), nu), with Python's min() */
static inline double clamp_abs(double nu, double nu_max) {
  double a = fabs(nu);
  return copysign(nu_max < a ? nu_max : a, nu);
}

/* ------------------------------------------------------------------ profiles (profiles.Profile) */
/* Prefix program: the term's PROFILE_X (its KERNEL_ID), then its KERNEL_PARAMS (X_P_name; X_SIZE of them): a
 * child term (WINDOW_P_value) is its program's length, then the program; SUM_P_terms is the count of the
 * programs that follow. */

static double profile(const double **pc, double t, int *err) {
  int op = (int)*(*pc)++;
  const double *a = *pc; /* the term's parameters */
  switch (op) {
    case PROFILE_CONSTANT:
      *pc += CONSTANT_SIZE;
      return a[CONSTANT_P_value];
    case PROFILE_SINE:
      *pc += SINE_SIZE;
      return a[SINE_P_amplitude] * msin(a[SINE_P_omega] * t + a[SINE_P_phase], err) + a[SINE_P_offset];
    case PROFILE_WINDOW: {
      double start = a[WINDOW_P_start], end = a[WINDOW_P_end];
      long len = (long)a[WINDOW_P_value];
      *pc += WINDOW_SIZE;
      if (start <= t && t < end) return profile(pc, t, err);
      *pc += len;
      return 0.0;
    }
    case PROFILE_SUM: {
      long n = (long)a[SUM_P_terms];
      *pc += SUM_SIZE;
      double total = 0.0;
      for (long i = 0; i < n; i++) total += profile(pc, t, err);
      return total;
    }
    default:
      unimplemented(err);
      return 0.0;
  }
}

static inline double eval_profile(const double *tab, long off, double t, int *err) {
  const double *pc = tab + off;
  return profile(&pc, t, err);
}

/* ------------------------------------------------------------------ flight parameters */
/* Scalars, by name (QSMC_PARAMS, from kernel.PARAMS): kernel.py fills them in that order. Offsets point into `tab`. */
#define DECLARE(name) double name;
typedef struct { QSMC_PARAMS(DECLARE) } Params;
#define NAME(name) #name,
static const char *param_names[] = {QSMC_PARAMS(NAME)};
#define N_PARAMS (sizeof(param_names) / sizeof(param_names[0]))

/* ------------------------------------------------------------------ control laws (one axis each) */
/* Each law's parameters p[] and states s[] are in the order its class declares (PARAMS, STATE); X_P_name and
 * X_S_name are their indices, and LAW_X its LAW_ID (_kernel_layout.h). */
typedef struct { int law; double p[AXIS_P]; double s[AXIS_S]; } Axis;

/* tsmc.TSMCAxis.step */
static double tsmc_step(Axis *A, double e, double de, double dd_ref, int *err) {
  const double *p = A->p;
  double g = p[TSMC_P_a_over_b], beta = p[TSMC_P_beta];
  double s = e + sig(de, g, err) / beta;
  A->s[TSMC_S_s] = s;
  return dd_ref - beta / g * sig(de, 2.0 - g, err) - p[TSMC_P_k] * s - p[TSMC_P_eta] * sat(s, p[TSMC_P_boundary]);
}

/* statsmc.STATSMCAxis.step */
static double statsmc_step(Axis *A, double e, double de, double dd_ref, double dt, int hold, int *err) {
  const double *p = A->p;
  double *st = A->s;
  double g = p[STATSMC_P_a_over_b], beta = p[STATSMC_P_beta];
  double s = e + sig(de, g, err) / beta;
  st[STATSMC_S_s] = s;
  double u = dd_ref - beta / g * sig(de, 2.0 - g, err) - p[STATSMC_P_K] * sig(s, 0.5, err) - st[STATSMC_S_nu];
  double dnu = p[STATSMC_P_eta] * sat(s, p[STATSMC_P_boundary]) * dt;
  if (!(hold && dnu * st[STATSMC_S_nu] > 0.0))
    st[STATSMC_S_nu] = clamp_abs(st[STATSMC_S_nu] + dnu, p[STATSMC_P_nu_max]);
  return u;
}

/* stabatsmc.STABATSMCAxis.step */
static double stabatsmc_step(Axis *A, double e1, double de1, double dd_ref, double f_gyro, double dt, int hold,
                             int *err) {
  const double *p = A->p;
  double *st = A->s;
  double K1 = p[STABATSMC_P_K1];
  double z2 = de1 + K1 * e1;
  double term = p[STABATSMC_P_inv_beta] * sig(z2, p[STABATSMC_P_a_over_b], err);
  double s = z2 + st[STABATSMC_S_integral];
  st[STABATSMC_S_s] = s;
  double m = p[STABATSMC_P_J] * (-f_gyro + dd_ref - K1 * de1 - term - e1 - p[STABATSMC_P_K] * sig(s, 0.5, err)
                                 - st[STABATSMC_S_nu]);
  st[STABATSMC_S_integral] += term * dt;
  double eta = st[STABATSMC_S_eta];
  double dnu = eta * sat(s, p[STABATSMC_P_boundary]) * dt;
  if (!(hold && dnu * st[STABATSMC_S_nu] > 0.0))
    st[STABATSMC_S_nu] = clamp_abs(st[STABATSMC_S_nu] + dnu, p[STABATSMC_P_nu_max]);
  double abs_s = fabs(s), a = p[STABATSMC_P_a], deta;
  if (eta > p[STABATSMC_P_delta0]) deta = abs_s > p[STABATSMC_P_mu] ? a * abs_s : -a * abs_s;
  else deta = p[STABATSMC_P_beta0];
  eta = eta + deta * dt;
  st[STABATSMC_S_eta] = eta > p[STABATSMC_P_eta_max] ? p[STABATSMC_P_eta_max] : eta;
  return m;
}

/* btsmc.BTSMCAxis.step */
static double btsmc_step(Axis *A, double e, double de, double dd_ref, double dt, int hold, int *err) {
  const double *p = A->p;
  double *st = A->s;
  double K1 = p[BTSMC_P_K1];
  double z2 = de + K1 * e;
  double term = p[BTSMC_P_inv_beta] * sig(z2, p[BTSMC_P_a_over_b], err);
  double s = z2 + st[BTSMC_S_integral];
  st[BTSMC_S_s] = s;
  double u = dd_ref - K1 * de - term - e - p[BTSMC_P_k] * s - p[BTSMC_P_eta] * sat(s, p[BTSMC_P_boundary]);
  double di = term * dt;
  if (!(hold && di * st[BTSMC_S_integral] > 0.0)) st[BTSMC_S_integral] += di;
  return u;
}

/* aibs.AIBSAxis.step */
static double aibs_step(Axis *A, double e, double de, double dd_ref, double dt, int hold) {
  const double *p = A->p;
  double *st = A->s;
  double c1 = p[AIBS_P_c1], lam = p[AIBS_P_lam];
  double z2 = de + c1 * e + lam * st[AIBS_S_chi];
  st[AIBS_S_z2] = z2;
  double d_hat = st[AIBS_S_d_hat];
  double u = dd_ref - c1 * de - lam * e - e - p[AIBS_P_c2] * z2 - d_hat * sat(z2, p[AIBS_P_boundary]);
  double di = e * dt;
  if (!(hold && di * st[AIBS_S_chi] > 0.0)) st[AIBS_S_chi] += di;
  d_hat += p[AIBS_P_gamma] * (fabs(z2) - p[AIBS_P_sigma] * d_hat) * dt;
  st[AIBS_S_d_hat] = d_hat < 0.0 ? 0.0 : d_hat > p[AIBS_P_d_max] ? p[AIBS_P_d_max] : d_hat;
  return u;
}

/* aibs.ABFNITSMAxis.step */
static double abfnitsm_step(Axis *A, double e1, double de1, double dd_ref, double f_gyro, double dt, int hold,
                            int *err) {
  const double *p = A->p;
  double *st = A->s;
  double c1 = p[ABFNITSM_P_c1];
  double z2 = de1 + c1 * e1;
  double fast = p[ABFNITSM_P_k1] * z2 + p[ABFNITSM_P_k2] * sig(z2, p[ABFNITSM_P_gam], err);
  double s = z2 + st[ABFNITSM_S_integral];
  st[ABFNITSM_S_s] = s;
  double rho = st[ABFNITSM_S_rho];
  double m = p[ABFNITSM_P_J] * (-f_gyro + dd_ref - c1 * de1 - e1 - fast - p[ABFNITSM_P_k3] * s
                                - rho * sat(s, p[ABFNITSM_P_boundary]));
  double di = fast * dt;
  if (!(hold && di * st[ABFNITSM_S_integral] > 0.0)) st[ABFNITSM_S_integral] += di;
  rho += p[ABFNITSM_P_gamma_rho] * (fabs(s) - p[ABFNITSM_P_sigma] * rho) * dt;
  st[ABFNITSM_S_rho] = rho < 0.0 ? 0.0 : rho > p[ABFNITSM_P_rho_max] ? p[ABFNITSM_P_rho_max] : rho;
  return m;
}

/* A position-loop law: the commanded acceleration (Cascade.position and its overrides). */
static double position_law(Axis *A, double e, double de, double dd, double dt, int hold, int *err) {
  switch (A->law) {
    case LAW_TSMC: return tsmc_step(A, e, de, dd, err);
    case LAW_STATSMC: return statsmc_step(A, e, de, dd, dt, hold, err);
    case LAW_BTSMC: return btsmc_step(A, e, de, dd, dt, hold, err);
    case LAW_AIBS: return aibs_step(A, e, de, dd, dt, hold);
    default: unimplemented(err); return 0.0;
  }
}

/* An attitude-loop law: the moment (Cascade.attitude; acceleration laws give M = J (u - f)). */
static double attitude_law(Axis *A, double J, double e, double de, double dd, double f, double dt, int hold,
                           int *err) {
  switch (A->law) {
    case LAW_STABATSMC: return stabatsmc_step(A, e, de, dd, f, dt, hold, err);
    case LAW_ABFNITSM: return abfnitsm_step(A, e, de, dd, f, dt, hold, err);
    case LAW_TSMC: return J * (tsmc_step(A, e, de, dd, err) - f);
    case LAW_BTSMC: return J * (btsmc_step(A, e, de, dd, dt, hold, err) - f);
    default: unimplemented(err); return 0.0;
  }
}

/* ------------------------------------------------------------------ the flight */
typedef struct { double x, v, a; } Filter;

typedef struct {
  Params P;
  const double *tab, *noise;
  double *out;
  long width, out_k0; /* row k goes to out + (k - out_k0) * width (set_out: a chunk buffer) */
  const mjModel *m;
  mjData *d;
  void (*mj_step)(const mjModel *, mjData *);
  void (**mju_user_error)(const char *); /* MuJoCo's error hook, set while advance() runs */
  void (**mju_user_warning)(const char *); /* MuJoCo's warning hook: buffered while the GIL is released */
  mjtNum (**mjcb_time)(void); /* MuJoCo's timer hook (the bindings set one): off while the GIL is released */
  Axis axis[6]; /* px py pz ax ay az */
  Filter filt[3]; /* roll pitch yaw */
  int hold_pos, hold_att, airborne, sat;
  double euler_ref[3], cmd[4], omega_cmd[4], ref[11], meas_eul[3], z0;
  double fx, fy, fz, tx, ty, tz, mx, my, mz; /* disturbance: force (world), torque (world; body: m*) */
  long k;
  /* the effects beyond the paper (sim.EFFECTS) */
  double motor[4];                        /* motor.MotorLag.omega */
  double frozen[MAX_FAULTS];              /* rotor_faults.FaultSet.frozen (valid where is_frozen) */
  int is_frozen[MAX_FAULTS];
  double fault_state[4], effectiveness[4]; /* FaultSet.state, .effectiveness as last logged */
  double wind[3];                         /* the wind of this step (0 without wind) */
  int has_meas;                           /* sensors: meas holds the controller's last measurement */
  double meas[12];
  double ring[(MAX_DELAY + 1) * 12];      /* the sensors' delay line (collections.deque(maxlen=delay + 1)) */
  /* a Python controller on the compiled plant (py_ctrl): the loop pauses at each control step with the measured
   * state in pmeas and the reference in ref; Python runs the controller and hands back the command (command() or
   * rotors()), its euler_ref and telemetry (into ptel, tel_n values), and the step resumes where it paused */
  int resume;
  double psat; /* the saturation flag as Python's loop logs it (float(sat)) */
  double pmeas[12];
  double *ptel;
  /* the action controller in C (act_kind: policy.ActionController's update; Python sets the action at a pause,
   * every act_hold control steps): its action and the rate errors' integrals */
  double act[4], act_i[3];
  long ctrl_k; /* control steps begun */
  /* the fault detector (det_on: fdi.RotorFDI): its filters' state (RotorFDI.state), its decision (candidate and
   * rotor -1 for None) and its logged values (RotorFDI.values, fdi.NAMES) */
  int det_primed, det_detected, det_rotor, det_candidate;
  double det_st[DET_STATE], det_t_detect, det_below_since, det_values[DET_NAMES];
} Flight;

/* command_filter.CommandFilter.step */
static inline void filter_step(Flight *F, Filter *f, double target, double dt) {
  f->a = F->P.wn2 * (target - f->x) - F->P.two_zeta_wn * f->v;
  f->v += f->a * dt;
  f->x += f->v * dt;
}

/* trajectories.YawSteps: values[bisect_right(times, t) - 1], values[0] before the first */
static double yaw_steps(const Flight *F, double t) {
  const double *times = F->tab + (long)F->P.yaw_off;
  long n = (long)F->P.yaw_n, i = 0;
  while (i < n && times[i] <= t) i++;
  return i - 1 >= 0 ? times[n + i - 1] : times[n];
}

/* trajectories.Hexagon / Spiral / Waypoints: (x y z vx vy vz ax ay az yaw yaw_rate); the kind's parameters
 * (KERNEL_PARAMS, X_P_name) are at traj_off */
static void trajectory(Flight *F, double t, double *r, int *err) {
  const Params *P = &F->P;
  const double *tp = F->tab + (long)P->traj_off;
  for (int i = 0; i < 11; i++) r[i] = 0.0;
  switch ((int)P->traj_kind) {
  case TRAJ_HEXAGON: {
    double v = tp[HEXAGON_P_speed];
    if (t < 30.0) { r[0] = 0.5 + v * t; r[3] = v; }
    else if (t < 70.0) { r[0] = 2.0 - v * (t - 30.0); r[3] = -v; }
    else { r[0] = v * (t - 70.0); r[3] = v; }
    if (t < 20.0) { r[1] = 0.5; r[4] = 0.0; }
    else if (t < 40.0) { r[1] = 0.5 + v * (t - 20.0); r[4] = v; }
    else if (t < 60.0) { r[1] = 1.5; r[4] = 0.0; }
    else { r[1] = 1.5 - v * (t - 60.0); r[4] = -v; }
    r[2] = tp[HEXAGON_P_altitude];
    r[9] = yaw_steps(F, t);
    break;
  }
  case TRAJ_SPIRAL: {
    double rad = tp[SPIRAL_P_radius], w = tp[SPIRAL_P_omega], climb = tp[SPIRAL_P_climb_rate];
    double s = msin(w * t, err), c = mcos(w * t, err);
    r[0] = rad * s; r[1] = rad * c - rad; r[2] = climb * t;
    r[3] = rad * w * c; r[4] = -rad * w * s; r[5] = climb;
    r[6] = -rad * w * w * s; r[7] = -rad * w * w * c;
    r[9] = yaw_steps(F, t);
    break;
  }
  case TRAJ_WAYPOINTS: {
    const double *pts = tp + WAYPOINTS_P_points + 1; /* its rows of (t, x, y, z, yaw) */
    long n = (long)tp[WAYPOINTS_P_points], i = 0;
    while (i < n && pts[5 * i] <= t) i++;
    i -= 1;
    if (i < 0 || i >= n - 1) {
      const double *q = i < 0 ? pts : pts + 5 * (n - 1);
      r[0] = q[1]; r[1] = q[2]; r[2] = q[3]; r[9] = q[4];
      return;
    }
    const double *a = pts + 5 * i, *b = a + 5;
    double h = b[0] - a[0];
    double vx = (b[1] - a[1]) / h, vy = (b[2] - a[2]) / h, vz = (b[3] - a[3]) / h;
    double dt = t - a[0];
    r[0] = a[1] + vx * dt; r[1] = a[2] + vy * dt; r[2] = a[3] + vz * dt;
    r[3] = vx; r[4] = vy; r[5] = vz; r[9] = a[4];
    break;
  }
  default:
    unimplemented(err);
  }
}

/* Cascade.update with reference.AttitudeReference.step: the wrench command into F->cmd */
static void control(Flight *F, const double *ms, double dt, int *err) {
  const Params *P = &F->P;
  const double *ref = F->ref;
  Axis *ax = F->axis;
  double x = ms[0], y = ms[1], z = ms[2], vx = ms[3], vy = ms[4], vz = ms[5];
  double phi = ms[6], theta = ms[7], psi = ms[8], p = ms[9], q = ms[10], r = ms[11];
  int hold = F->hold_pos;
  double a_x = position_law(&ax[0], x - ref[0], vx - ref[3], ref[6], dt, hold, err);
  double a_y = position_law(&ax[1], y - ref[1], vy - ref[4], ref[7], dt, hold, err);
  double a_z = position_law(&ax[2], z - ref[2], vz - ref[5], ref[8], dt, hold, err);

  double lift = a_z + P->gravity;
  int limited = 0;
  if (lift < P->min_lift) { lift = P->min_lift; limited = 1; }
  double h = sqrt(a_x * a_x + a_y * a_y);
  double h_max = lift * P->tan_tilt;
  if (h > h_max) { a_x = a_x * h_max / h; a_y = a_y * h_max / h; limited = 1; }
  Filter *fr = &F->filt[0], *fp = &F->filt[1], *fy = &F->filt[2];
  double psi_ref = wrap_near(ref[9], fy->x, err);
  double cp = mcos(psi_ref, err), sp = msin(psi_ref, err);
  if (lift == 0.0) fail(err, ERR_ZERO_DIVISION);
  double theta_ref = atan((cp * a_x + sp * a_y) / lift);
  double phi_ref = atan(cos(theta_ref) * (sp * a_x - cp * a_y) / lift);
  double thrust = P->mass * sqrt(a_x * a_x + a_y * a_y + lift * lift);
  filter_step(F, fr, phi_ref, dt);
  filter_step(F, fp, theta_ref, dt);
  filter_step(F, fy, psi_ref, dt);
  F->hold_pos = limited;
  F->euler_ref[0] = fr->x; F->euler_ref[1] = fp->x; F->euler_ref[2] = fy->x;

  hold = F->hold_att;
  double e_yaw = wrap_near(psi, fy->x, err) - fy->x;
  double mx = attitude_law(&ax[3], P->jx, phi - fr->x, p - fr->v, fr->a, P->gx * q * r, dt, hold, err);
  double my = attitude_law(&ax[4], P->jy, theta - fp->x, q - fp->v, fp->a, P->gy * p * r, dt, hold, err);
  double mz = attitude_law(&ax[5], P->jz, e_yaw, r - fy->v, fy->a, P->gz * p * q, dt, hold, err);
  F->cmd[0] = thrust; F->cmd[1] = mx; F->cmd[2] = my; F->cmd[3] = mz;
}

/* model.Allocator._fit */
static double fit(const double *base, const double *dirn, double hi) {
  double a = 1.0;
  for (int i = 0; i < 4; i++) {
    double b = base[i], v = dirn[i], c;
    if (v > 1e-12) c = (hi - b) / v;
    else if (v < -1e-12) c = -b / v;
    else continue;
    if (c < a) a = c;
  }
  return a > 0.0 ? a : 0.0;
}

/* model.Allocator.allocate: rotor ω² into u, returns saturated */
static int allocate(const Flight *F, const double *cmd, double *u) {
  const double *M = F->tab + (long)F->P.minv_off; /* row-major 4x4 */
  double hi = F->P.hi, thrust = cmd[0], mx = cmd[1], my = cmd[2], mz = cmd[3];
  if (!(isfinite(thrust) && isfinite(mx) && isfinite(my) && isfinite(mz))) {
    u[0] = u[1] = u[2] = u[3] = 0.0;
    return 1;
  }
  int sat = 0;
  if (thrust < 0.0) { thrust = 0.0; sat = 1; }
  else if (thrust > F->P.t_max) { thrust = F->P.t_max; sat = 1; }
  double base[4], rp[4], yaw[4];
  for (int i = 0; i < 4; i++) { base[i] = M[4 * i] * thrust; rp[i] = M[4 * i + 1] * mx + M[4 * i + 2] * my; }
  double a = fit(base, rp, hi);
  if (a < 1.0) { sat = 1; for (int i = 0; i < 4; i++) base[i] = base[i] + a * rp[i]; }
  else for (int i = 0; i < 4; i++) base[i] = base[i] + rp[i];
  for (int i = 0; i < 4; i++) yaw[i] = M[4 * i + 3] * mz;
  a = fit(base, yaw, hi);
  if (a < 1.0) { sat = 1; for (int i = 0; i < 4; i++) u[i] = base[i] + a * yaw[i]; }
  else for (int i = 0; i < 4; i++) u[i] = base[i] + yaw[i];
  for (int i = 0; i < 4; i++) u[i] = u[i] < 0.0 ? 0.0 : u[i] > hi ? hi : u[i];
  return sat;
}

static inline void put3(double *o, double a, double b, double c) { o[0] = a; o[1] = b; o[2] = c; }
static inline void put4(double *o, double a, double b, double c, double d) { o[0] = a; o[1] = b; o[2] = c; o[3] = d; }

/* sim._rotate: v rotated by the unit quaternion (w, x, y, z) */
static void rotate(double w, double x, double y, double z, double *v) {
  double vx = v[0], vy = v[1], vz = v[2];
  double tx = 2.0 * (y * vz - z * vy), ty = 2.0 * (z * vx - x * vz), tz = 2.0 * (x * vy - y * vx);
  v[0] = vx + w * tx + y * tz - z * ty;
  v[1] = vy + w * ty + z * tx - x * tz;
  v[2] = vz + w * tz + x * ty - y * tx;
}

/* rotor_effects.RotorEffects.wrench: the body-axis force and torque (out: fx fy fz tx ty tz) of the spinning-flight
 * terms that are on (re_gyro, re_drag, re_hforce), term by term in its operation order. vb: the body-axis air
 * velocity; omega: the rotor speeds applied this step; omega_next: the motors' speeds at the next step (NULL: no
 * motor lag, no acceleration term). Its table block (re_off) holds sigma, the hubs and their second moments. */
static void rotor_wrench(const Flight *F, const double *vb, double p, double q, double r, const double *omega,
                         const double *omega_next, double *out) {
  const Params *P = &F->P;
  const double *T = F->tab + (long)P->re_off;
  double fx = 0.0, fy = 0.0, fz = 0.0, tx = 0.0, ty = 0.0, tz = 0.0;
  double w0 = omega[0], w1 = omega[1], w2 = omega[2], w3 = omega[3];
  if (P->re_gyro != 0.0) {
    const double *s = T + RE_T_SIGMA;
    double h = P->re_ir * (s[0] * w0 + s[1] * w1 + s[2] * w2 + s[3] * w3);
    tx = -q * h;
    ty = p * h;
    if (omega_next != NULL) {
      const double *n = omega_next;
      tz = -P->re_ir * P->re_inv_dt * (s[0] * (n[0] - w0) + s[1] * (n[1] - w1) + s[2] * (n[2] - w2)
                                       + s[3] * (n[3] - w3));
    }
  }
  if (P->re_drag != 0.0) {
    tx -= P->re_kp * p;
    ty -= P->re_kq * q;
    tz -= P->re_kr * r;
  }
  if (P->re_hforce != 0.0) {
    double kd = P->re_kd, kz = P->re_kz, ux = vb[0], uy = vb[1], uz = vb[2];
    double sw = w0 + w1 + w2 + w3;
    const double *h = T + RE_T_ROTORS; /* (x, y, z) per rotor */
    double mx_ = w0 * h[0] + w1 * h[3] + w2 * h[6] + w3 * h[9];
    double my_ = w0 * h[1] + w1 * h[4] + w2 * h[7] + w3 * h[10];
    double mz_ = w0 * h[2] + w1 * h[5] + w2 * h[8] + w3 * h[11];
    fx = -kd * (sw * ux + q * mz_ - r * my_);
    fy = -kd * (sw * uy + r * mx_ - p * mz_);
    fz = -kz * (sw * uz + p * my_ - q * mx_);
    const double *m = T + RE_T_SECOND; /* (xx, yy, zz, xy, xz, yz) per rotor */
    double sxx = w0 * m[0] + w1 * m[6] + w2 * m[12] + w3 * m[18];
    double syy = w0 * m[1] + w1 * m[7] + w2 * m[13] + w3 * m[19];
    double szz = w0 * m[2] + w1 * m[8] + w2 * m[14] + w3 * m[20];
    double sxy = w0 * m[3] + w1 * m[9] + w2 * m[15] + w3 * m[21];
    double sxz = w0 * m[4] + w1 * m[10] + w2 * m[16] + w3 * m[22];
    double syz = w0 * m[5] + w1 * m[11] + w2 * m[17] + w3 * m[23];
    tx -= kz * (uz * my_ + p * syy - q * sxy) - kd * (uy * mz_ + r * sxz - p * szz);
    ty -= kd * (ux * mz_ + q * szz - r * syz) - kz * (uz * mx_ + p * sxy - q * sxx);
    tz -= kd * (uy * mx_ + r * sxx - p * sxz) - kd * (ux * my_ + q * syz - r * syy);
  }
  out[0] = fx; out[1] = fy; out[2] = fz; out[3] = tx; out[4] = ty; out[5] = tz;
}

/* The step of rotor_faults' composition (its docstring, 2.-5.) in which a fault kind acts: 0 with
 * ERR_UNIMPLEMENTED for a kind this file does not implement (implemented() reports the kinds listed here). */
enum { ACTS_OFFSET = 2, ACTS_STUCK, ACTS_LOSS, ACTS_EFFECTIVENESS };
static int fault_step(int kind, int *err) {
  switch (kind) {
    case FAULT_SPEED_OFFSET: return ACTS_OFFSET;
    case FAULT_STUCK: return ACTS_STUCK;
    case FAULT_TOTAL_LOSS: return ACTS_LOSS;
    case FAULT_LOSS_OF_EFFECTIVENESS: return ACTS_EFFECTIVENESS;
    default: unimplemented(err); return 0;
  }
}

/* A fault record: RotorFault.KERNEL_PARAMS (ROTORFAULT_P_*), its program (Δω or k) after its length. */
#define NEXT_FAULT(rec) ((rec) + ROTORFAULT_SIZE + (long)(rec)[ROTORFAULT_P_value])
#define FAULT_ON(rec, i, kind, t) \
  ((int)(rec)[ROTORFAULT_P_rotor] == (i) && (int)(rec)[ROTORFAULT_P_kind] == (kind) && \
   (rec)[ROTORFAULT_P_start] < (t) && (t) < (rec)[ROTORFAULT_P_end])

/* rotor_faults.FaultSet.apply over the fault records at fs_off. The logged state has bit 1 << FAULT_X per active
 * kind (rotor_faults.FaultKind.bit). Also motor.MotorLag.set for a stuck or lost rotor, as sim._python_loop does
 * after apply. Returns 1 on an error. */
static int fault_set_apply(Flight *F, double t, const double *omega_m, double *omega, double *u, int *err) {
  const Params *P = &F->P;
  const double *first = F->tab + (long)P->fs_off;
  long n = (long)P->fs_n;
  double hi = P->omega_max;
  for (int i = 0; i < 4; i++) {
    double w = omega_m[i];
    int any = 0;
    const double *rec = first;
    for (long j = 0; j < n; j++, rec = NEXT_FAULT(rec)) {
      if (!fault_step((int)rec[ROTORFAULT_P_kind], err)) return 1;
      any |= (int)rec[ROTORFAULT_P_rotor] == i;
    }
    if (!any) {
      w = w < 0.0 ? 0.0 : w > hi ? hi : w;
      omega[i] = w; u[i] = w * w;
      F->fault_state[i] = 0.0; F->effectiveness[i] = 1.0;
      continue;
    }
    int bits = 0, offset = 0, over = 0;
    rec = first;
    for (long j = 0; j < n; j++, rec = NEXT_FAULT(rec)) /* 2. speed offsets */
      if (FAULT_ON(rec, i, FAULT_SPEED_OFFSET, t)) {
        const double *pc = rec + ROTORFAULT_SIZE;
        w = w + profile(&pc, t, err);
        offset = 1;
        bits |= 1 << FAULT_SPEED_OFFSET;
      }
    if (offset || w > hi || w < 0.0) w = w < 0.0 ? 0.0 : w > hi ? hi : w;
    rec = first;
    for (long j = 0; j < n; j++, rec = NEXT_FAULT(rec)) { /* 3. stuck */
      if ((int)rec[ROTORFAULT_P_rotor] != i || (int)rec[ROTORFAULT_P_kind] != FAULT_STUCK) continue;
      if (rec[ROTORFAULT_P_start] < t && t < rec[ROTORFAULT_P_end]) {
        if (!F->is_frozen[j]) { F->frozen[j] = w; F->is_frozen[j] = 1; }
        if (!over) { w = F->frozen[j]; over = 1; }
        bits |= 1 << FAULT_STUCK;
      } else {
        F->is_frozen[j] = 0;
      }
    }
    rec = first;
    for (long j = 0; j < n; j++, rec = NEXT_FAULT(rec)) /* 4. total loss */
      if (FAULT_ON(rec, i, FAULT_TOTAL_LOSS, t)) {
        w = 0.0; over = 1; bits |= 1 << FAULT_TOTAL_LOSS;
      }
    double e = 1.0;
    rec = first;
    for (long j = 0; j < n; j++, rec = NEXT_FAULT(rec)) /* 5. loss of effectiveness */
      if (FAULT_ON(rec, i, FAULT_LOSS_OF_EFFECTIVENESS, t)) {
        const double *pc = rec + ROTORFAULT_SIZE;
        e = e * (1.0 - profile(&pc, t, err));
        bits |= 1 << FAULT_LOSS_OF_EFFECTIVENESS;
      }
    omega[i] = w;
    u[i] = e == 1.0 ? w * w : e * (w * w);
    F->fault_state[i] = (double)bits; F->effectiveness[i] = e;
    if (over && P->motor_on != 0.0) F->motor[i] = w;
  }
  return *err != 0;
}

/* plant.Allocator.wrench: M_c @ u, row by row, left to right */
static void wrench_of(const Flight *F, const double *u, double *w) {
  const double *mc = F->tab + (long)F->P.mc_off;
  for (int r = 0; r < 4; r++) w[r] = mc[4 * r] * u[0] + mc[4 * r + 1] * u[1] + mc[4 * r + 2] * u[2] + mc[4 * r + 3] * u[3];
}

/* policy._windup */
static inline double windup(double i, double lim) { return i > lim ? lim : i < -lim ? -lim : i; }

/* policy.ActionController.update (its action clipped by policy.clip_action; telemetry, euler_ref), then what sim's
 * loop does with the command: the allocator for a wrench (action "rates"), base's per-rotor speeds ("rotors"). */
static void action_control(Flight *F, const double *ms, int *err) {
  const Params *P = &F->P;
  double a[4], u[4];
  for (int i = 0; i < 4; i++) {
    double v = F->act[i];
    a[i] = v != v ? 0.0 : v > 1.0 ? 1.0 : v < -1.0 ? -1.0 : v;
    F->ptel[i] = a[i];
  }
  F->euler_ref[0] = 0.0; F->euler_ref[1] = 0.0; F->euler_ref[2] = F->ref[9];
  if (P->act_kind == ACTION_ROTORS) { /* sim._per_rotor(ROTOR_SPEEDS) of h (a + 1); the log holds their wrench */
    double h = P->act_half_omega, hi = P->act_w_hi;
    int sat = 0;
    for (int i = 0; i < 4; i++) {
      double c = h * (a[i] + 1.0);
      double w = c < 0.0 ? 0.0 : c > hi ? hi : c;
      if (w != w) w = 0.0;
      if (w != c) sat = 1;
      u[i] = w * w;
    }
    wrench_of(F, u, F->cmd);
    F->psat = (double)sat;
  } else if (P->act_kind == ACTION_RATES) { /* the PI rate loop with gyroscopic feed-forward */
    double dt = P->dt_ctrl, lim = P->act_i_lim, kp = P->act_kp, ki = P->act_ki, rm = P->act_rate_max;
    double p = ms[9], q = ms[10], r = ms[11];
    double ex = rm * a[1] - p, ey = rm * a[2] - q, ez = rm * a[3] - r;
    double ix = windup(F->act_i[0] + ex * dt, lim), iy = windup(F->act_i[1] + ey * dt, lim),
           iz = windup(F->act_i[2] + ez * dt, lim);
    F->act_i[0] = ix; F->act_i[1] = iy; F->act_i[2] = iz;
    double jx = P->jx, jy = P->jy, jz = P->jz;
    double c[4] = {P->act_t_hover * (1.0 + a[0]), jx * (kp * ex + ki * ix) + (jz - jy) * q * r,
                   jy * (kp * ey + ki * iy) + (jx - jz) * p * r, jz * (kp * ez + ki * iz) + (jy - jx) * p * q};
    F->sat = allocate(F, c, u);
    F->psat = (double)F->sat;
    for (int i = 0; i < 4; i++) F->cmd[i] = c[i];
  } else {
    unimplemented(err);
    return;
  }
  for (int i = 0; i < 4; i++) F->omega_cmd[i] = sqrt(u[i]);
}

/* ------------------------------------------------------------------ the fault detector (fdi.RotorFDI) */
/* fdi.RotorFDI.update, term by term in its operation order: the filters' state in det_st (RotorFDI.state), the
 * residual in thrust and the roll/pitch moments, the single-fault fits of the "+" rows or of any layout, the
 * decision (candidate, below_since, detected, rotor, t_detect) and the logged values (RotorFDI.values, fdi.NAMES).
 * Its constants are the table block at det_off (DET_T_*: kernel_layout.DETECTOR_TABLE). `ms` the measured state,
 * `c` the rotor speeds commanded at the previous control step, dt the control period. */
static void detector_update(Flight *F, double t, const double *ms, const double *c, double dt, int *err) {
  const double *K = F->tab + (long)F->P.det_off;
  double *st = F->det_st;
  double vx = ms[3], vy = ms[4], vz = ms[5], roll = ms[6], pitch = ms[7], yaw = ms[8], p = ms[9], q = ms[10],
         r = ms[11];
  double c0 = c[0], c1 = c[1], c2 = c[2], c3 = c[3];
  double v0x = st[0], v0y = st[1], v0z = st[2], w0x = st[3], w0y = st[4], w0z = st[5];
  double f0 = st[6], f1 = st[7], f2 = st[8], f3 = st[9], h0 = st[10], h1 = st[11], h2 = st[12], h3 = st[13];
  double m0 = st[14], m1 = st[15], m2 = st[16], m3 = st[17];
  double a = K[DET_T_A_F], am = K[DET_T_A_M], g = K[DET_T_G], mass = K[DET_T_MASS], jx = K[DET_T_JX],
         jy = K[DET_T_JY], jz = K[DET_T_JZ], i_r = K[DET_T_I_R];
  const double *sg = K + DET_T_SIGMA;
  double s0 = sg[0], s1 = sg[1], s2 = sg[2], s3 = sg[3];
  double n0, n1, n2, n3;
  if (K[DET_T_LAG] != 0.0) { /* the speed each rotor had over the last step (motor.MotorLag: applied, then lag) */
    n0 = m0 + am * (c0 - m0); n1 = m1 + am * (c1 - m1); n2 = m2 + am * (c2 - m2); n3 = m3 + am * (c3 - m3);
  } else { /* the ideal rotor: the command itself */
    m0 = n0 = c0; m1 = n1 = c1; m2 = n2 = c2; m3 = n3 = c3;
  }
  if (!F->det_primed) { /* the filters start at the first measurement: no derivative kick */
    F->det_primed = 1;
    double init[DET_STATE] = {vx, vy, vz, p, q, r, m0 * m0, m1 * m1, m2 * m2, m3 * m3, m0, m1, m2, m3,
                              n0, n1, n2, n3};
    memcpy(st, init, sizeof init);
    return;
  }
  double v1x = v0x + a * (vx - v0x), v1y = v0y + a * (vy - v0y), v1z = v0z + a * (vz - v0z);
  double pf = w0x + a * (p - w0x), qf = w0y + a * (q - w0y), rf = w0z + a * (r - w0z);
  f0 += a * (m0 * m0 - f0);
  f1 += a * (m1 * m1 - f1);
  f2 += a * (m2 * m2 - f2);
  f3 += a * (m3 * m3 - f3);
  double inv = 1.0 / dt;
  double ax = (v1x - v0x) * inv, ay = (v1y - v0y) * inv, az = (v1z - v0z) * inv + g;
  /* body z axis in the world (third column of R of the measured ZYX attitude) */
  double cr = mcos(roll, err), sr = msin(roll, err), cp = mcos(pitch, err), sp = msin(pitch, err),
         cy = mcos(yaw, err), sy = msin(yaw, err);
  if (*err) return;
  double thrust = mass * ((cy * sp * cr + sy * sr) * ax + (sy * sp * cr - cy * sr) * ay + cp * cr * az);
  double mx = jx * (pf - w0x) * inv + (jz - jy) * qf * rf;
  double my = jy * (qf - w0y) * inv + (jx - jz) * pf * rf;
  if (i_r != 0.0) { /* the rotors' momentum h = I_r sum sigma_i omega_i e_z: + Omega x h */
    h0 += a * (m0 - h0);
    h1 += a * (m1 - h1);
    h2 += a * (m2 - h2);
    h3 += a * (m3 - h3);
    double h = i_r * (s0 * h0 + s1 * h1 + s2 * h2 + s3 * h3);
    mx += qf * h;
    my -= pf * h;
  }
  if (K[DET_T_HAS_DRAG] != 0.0) {
    mx += K[DET_T_KP] * pf;
    my += K[DET_T_KQ] * qf;
  }
  double next[DET_STATE] = {v1x, v1y, v1z, pf, qf, rf, f0, f1, f2, f3, h0, h1, h2, h3, n0, n1, n2, n3};
  memcpy(st, next, sizeof next);
  /* the single-fault fits d_i (omega^2 each rotor did not deliver) of the residual in T, M_x, M_y; k the best */
  double d[4];
  int k = 0;
  if (K[DET_T_PLUS_ON] != 0.0) { /* the "+" layout: three products, four sums */
    const double *pl = K + DET_T_PLUS; /* ct, cl, kt, km, ca, co */
    double pp = pl[2] * (pl[0] * (f0 + f1 + f2 + f3) - thrust);
    double xx = pl[3] * (pl[1] * (f1 - f3) - mx);
    double yy = pl[3] * (pl[1] * (f2 - f0) - my);
    d[0] = pp - yy; d[1] = pp + xx; d[2] = pp + yy; d[3] = pp - xx;
    double dk = d[0]; /* the best fit: the largest delta (equal norms) */
    for (int i = 1; i < 4; i++)
      if (d[i] > dk) { k = i; dk = d[i]; }
    double adj = pl[4] * dk, opp = pl[5] * dk;
    for (int j = 0; j < 4; j++) /* the others keep their fit of what it leaves unexplained */
      if (j != k) d[j] -= ((j - k) & 1) ? adj : opp;
  } else { /* any layout: the fits from the weights w_i, the best by delta_i |b_i|, the rest by cross */
    const double *M = K + DET_T_MC3, *w = K + DET_T_W, *nrm = K + DET_T_NORM;
    double rt = M[0] * f0 + M[1] * f1 + M[2] * f2 + M[3] * f3 - thrust;
    double rx = M[4] * f0 + M[5] * f1 + M[6] * f2 + M[7] * f3 - mx;
    double ry = M[8] * f0 + M[9] * f1 + M[10] * f2 + M[11] * f3 - my;
    for (int i = 0; i < 4; i++) d[i] = w[3 * i] * rt + w[3 * i + 1] * rx + w[3 * i + 2] * ry;
    double best = d[0] * nrm[0]; /* max(range(4), key=...): the first of the largest */
    for (int i = 1; i < 4; i++) {
      double v = d[i] * nrm[i];
      if (v > best) { k = i; best = v; }
    }
    double dk = d[k];
    const double *row = K + DET_T_CROSS + 4 * k;
    for (int j = 0; j < 4; j++)
      if (j != k) d[j] = d[j] - dk * row[j];
  }
  /* effectiveness: the missing omega^2 relative to the command, or to hover for a rotor commanded below hover */
  double uh = K[DET_T_U_HOVER], f[4] = {f0, f1, f2, f3}, e[4];
  for (int i = 0; i < 4; i++) e[i] = 1.0 - d[i] / (f[i] > uh ? f[i] : uh);
  if (!F->det_detected && t > K[DET_T_START]) {
    double el = e[k];
    if (el < K[DET_T_THRESHOLD]) {
      if (F->det_candidate != k) { F->det_candidate = k; F->det_below_since = t; }
      else if (t - F->det_below_since >= K[DET_T_PERSISTENCE]) {
        F->det_detected = 1; F->det_rotor = k; F->det_t_detect = t;
      }
    } else if (F->det_candidate >= 0) {
      F->det_candidate = -1;
    }
  }
  for (int i = 0; i < 4; i++) {
    double v = e[i];
    F->det_values[i] = v < 0.0 ? 0.0 : v > 1.5 ? 1.5 : v;
  }
  F->det_values[4] = F->det_detected ? F->det_rotor + 1.0 : 0.0;
  F->det_values[5] = F->det_detected ? 1.0 : 0.0;
}

/* One step of sim.simulate's loop. Returns an exit code (EXIT_*); *err says which failure for EXIT_NUMERIC. */
static int one_step(Flight *F, int *err) {
  const Params *P = &F->P;
  mjData *d = F->d;
  const double *tab = F->tab;
  long k = F->k, every = (long)P->every;
  double t = d->time;
  const mjtNum *qp = d->qpos, *qv = d->qvel;
  double x = qp[0], y = qp[1], z = qp[2], qw = qp[3], qx = qp[4], qy = qp[5], qz = qp[6];
  double vx = qv[0], vy = qv[1], vz = qv[2], p = qv[3], q = qv[4], r = qv[5];
  if (!isfinite(x + y + z + qw + qx + qy + qz + vx + vy + vz + p + q + r)) return EXIT_NONFINITE;
  if (!F->airborne && z > F->z0 + P->takeoff) F->airborne = 1;

  /* sim.quat_to_euler */
  double roll = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy));
  double s = 2.0 * (qw * qy - qz * qx);
  double pitch = asin(s > 1.0 ? 1.0 : s < -1.0 ? -1.0 : s);
  double yaw = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));

  if (k % every == 0 && F->resume) {
    F->resume = 0; /* the command of this control step came from Python (command(), rotors()) */
    if (P->act_kind != 0.0) action_control(F, F->pmeas, err); /* or the action Python set (set_action()) */
    if (*err) return EXIT_NUMERIC;
    F->ctrl_k++;
  } else if (k % every == 0) {
    trajectory(F, t, F->ref, err);
    if (P->noisy != 0.0) {
      double n0 = 0.0, n1 = 0.0, n2 = 0.0;
      if (!(t < P->noise_start)) { /* plant.AttitudeNoise.__call__ */
        const double *g = F->noise + 3 * (k / every);
        n0 = g[0] + eval_profile(tab, (long)P->noise0, t, err);
        n1 = g[1] + eval_profile(tab, (long)P->noise1, t, err);
        n2 = g[2] + eval_profile(tab, (long)P->noise2, t, err);
      }
      F->meas_eul[0] = roll + n0; F->meas_eul[1] = pitch + n1; F->meas_eul[2] = yaw + n2;
    } else {
      F->meas_eul[0] = roll; F->meas_eul[1] = pitch; F->meas_eul[2] = yaw;
    }
    if (*err) return EXIT_NUMERIC;
    double ms[12] = {x, y, z, vx, vy, vz, F->meas_eul[0], F->meas_eul[1], F->meas_eul[2], p, q, r};
    if (P->sens_on != 0.0) { /* sensors.Sensors: truth + the noise row of this control step, then the delay */
      long j = k / every, dl = (long)P->sens_delay;
      const double *e = tab + (long)P->sens_off + 12 * j;
      for (int i = 0; i < 12; i++) ms[i] = ms[i] + e[i];
      if (dl > 0) {
        memcpy(F->ring + 12 * (j % (dl + 1)), ms, sizeof ms);
        long oldest = j - dl > 0 ? j - dl : 0;
        memcpy(ms, F->ring + 12 * (oldest % (dl + 1)), sizeof ms);
      }
      memcpy(F->meas, ms, sizeof ms);
      F->has_meas = 1;
      F->meas_eul[0] = ms[6]; F->meas_eul[1] = ms[7]; F->meas_eul[2] = ms[8];
    }
    if (P->det_on != 0.0) { /* the fault estimate from the measured state and the last command (fdi.RotorFDI) */
      detector_update(F, t, ms, F->omega_cmd, P->dt_ctrl, err);
      if (*err) return EXIT_NUMERIC;
    }
    if (P->py_ctrl != 0.0) { /* the controller is Python's: pause here, before its update */
      if (*err) return EXIT_NUMERIC;
      if (P->act_kind != 0.0 && F->ctrl_k % (long)P->act_hold != 0) { /* the action held: its controller in C */
        action_control(F, ms, err);
        if (*err) return EXIT_NUMERIC;
        F->ctrl_k++;
      } else {
        memcpy(F->pmeas, ms, sizeof ms);
        F->resume = 1;
        return KERNEL_PAUSE;
      }
    } else {
      control(F, ms, P->dt_ctrl, err);
      if (*err) return EXIT_NUMERIC;
      double u[4];
      F->sat = allocate(F, F->cmd, u);
      F->hold_att = F->sat; /* Cascade.applied */
      for (int i = 0; i < 4; i++) F->omega_cmd[i] = sqrt(u[i]);
    }
  }

  /* motor.MotorLag.step: the speeds now, then the state one step on */
  double omega_m[4];
  if (P->motor_on != 0.0) {
    double a = P->motor_decay, lim = P->motor_max_step;
    for (int i = 0; i < 4; i++) {
      double w = F->motor[i], c = F->omega_cmd[i];
      double v = c + (w - c) * a;
      if (!isinf(lim)) {
        double dv = v - w;
        if (dv > lim) v = w + lim;
        else if (dv < -lim) v = w - lim;
      }
      omega_m[i] = w;
      F->motor[i] = v;
    }
  } else {
    for (int i = 0; i < 4; i++) omega_m[i] = F->omega_cmd[i];
  }

  double omega[4], u_act[4], hi = P->omega_max;
  if (P->fs_on != 0.0) {
    if (fault_set_apply(F, t, omega_m, omega, u_act, err)) return EXIT_NUMERIC;
  } else {
    /* plant.RotorFaults.apply */
    if (t <= P->onset) {
      for (int i = 0; i < 4; i++) omega[i] = omega_m[i] > hi ? hi : omega_m[i];
    } else {
      const double offs[4] = {P->fault0, P->fault1, P->fault2, P->fault3};
      for (int i = 0; i < 4; i++) {
        double w = omega_m[i] + eval_profile(tab, (long)offs[i], t, err);
        omega[i] = w < 0.0 ? 0.0 : w > hi ? hi : w;
      }
    }
    if (*err) return EXIT_NUMERIC;
    for (int i = 0; i < 4; i++) u_act[i] = omega[i] * omega[i];
  }
  for (int i = 0; i < 4; i++) d->ctrl[i] = u_act[i];
  if (P->has_force != 0.0) { /* plant.Disturbance.__call__ */
    F->fx = eval_profile(tab, (long)P->force0, t, err);
    F->fy = eval_profile(tab, (long)P->force1, t, err);
    F->fz = eval_profile(tab, (long)P->force2, t, err);
    double m[3] = {eval_profile(tab, (long)P->torque0, t, err), eval_profile(tab, (long)P->torque1, t, err),
                   eval_profile(tab, (long)P->torque2, t, err)};
    if (*err) return EXIT_NUMERIC;
    F->mx = m[0]; F->my = m[1]; F->mz = m[2];
    if (P->has_torque != 0.0) rotate(qw, qx, qy, qz, m); /* body to world */
    F->tx = m[0]; F->ty = m[1]; F->tz = m[2];
  }
  double drag[3];
  if (P->wind_on != 0.0) { /* eq. 7 on the air-relative velocity; wind.Wind.__call__(k) */
    const double *w = tab + (long)P->wind_off + 3 * k;
    F->wind[0] = w[0]; F->wind[1] = w[1]; F->wind[2] = w[2];
    drag[0] = -P->c_f * (vx - w[0]); drag[1] = -P->c_f * (vy - w[1]); drag[2] = -P->c_f * (vz - w[2]);
  } else {
    drag[0] = -P->c_f * vx; drag[1] = -P->c_f * vy; drag[2] = -P->c_f * vz; /* eq. 7 */
  }
  mjtNum *xf = d->xfrc_applied + 6 * (long)P->body;
  if (P->re_on == 0.0) {
    xf[0] = F->fx + drag[0]; xf[1] = F->fy + drag[1]; xf[2] = F->fz + drag[2];
    xf[3] = F->tx; xf[4] = F->ty; xf[5] = F->tz;
  } else { /* rotor inertia, rotational drag, rotor drag (rotor_effects.py): body axes, turned to the world's */
    double vb[3] = {vx - F->wind[0], vy - F->wind[1], vz - F->wind[2]}, b[6];
    rotate(qw, -qx, -qy, -qz, vb);
    rotor_wrench(F, vb, p, q, r, omega, P->motor_on != 0.0 ? F->motor : NULL, b);
    rotate(qw, qx, qy, qz, b);
    rotate(qw, qx, qy, qz, b + 3);
    xf[0] = F->fx + drag[0] + b[0]; xf[1] = F->fy + drag[1] + b[1]; xf[2] = F->fz + drag[2] + b[2];
    xf[3] = F->tx + b[3]; xf[4] = F->ty + b[4]; xf[5] = F->tz + b[5];
  }

  /* the log row (flightlog.ROW_LAYOUT, COL_* in _kernel_layout.h), then the telemetry */
  double *o = F->out + (k - F->out_k0) * F->width;
  o[COL_T] = t;
  put3(o + COL_POS, x, y, z);
  put3(o + COL_VEL, vx, vy, vz);
  put4(o + COL_QUAT, qw, qx, qy, qz);
  put3(o + COL_EULER, roll, pitch, yaw);
  put3(o + COL_EULER_MEAS, F->meas_eul[0], F->meas_eul[1], F->meas_eul[2]);
  put3(o + COL_POS_REF, F->ref[0], F->ref[1], F->ref[2]);
  put3(o + COL_EULER_REF, F->euler_ref[0], F->euler_ref[1], F->euler_ref[2]);
  put4(o + COL_OMEGA_CMD, F->omega_cmd[0], F->omega_cmd[1], F->omega_cmd[2], F->omega_cmd[3]);
  put4(o + COL_OMEGA_ACT, omega[0], omega[1], omega[2], omega[3]);
  put4(o + COL_WRENCH_CMD, F->cmd[0], F->cmd[1], F->cmd[2], F->cmd[3]);
  o[COL_SATURATED] = P->py_ctrl != 0.0 ? F->psat : (double)F->sat;
  put3(o + COL_DIST_FORCE, F->fx, F->fy, F->fz);
  put3(o + COL_DIST_TORQUE, F->mx, F->my, F->mz);
  put3(o + COL_DRAG_FORCE, drag[0], drag[1], drag[2]);
  if (P->py_ctrl != 0.0) { /* the Python controller's telemetry, as it left it after its last update */
    for (long i = 0; i < (long)P->tel_n; i++) o[COL_TELEMETRY + i] = F->ptel[i];
  } else {
    const double *tel = tab + (long)P->tel_off; /* (slot, state index) pairs */
    for (long i = 0; i < (long)P->tel_n; i++)
      o[COL_TELEMETRY + i] = F->axis[(int)tel[2 * i]].s[(int)tel[2 * i + 1]];
  }
  long tel_end = COL_TELEMETRY + (long)P->tel_n;
  if (P->det_on != 0.0) { /* the detector's estimate beside the controller's telemetry (fdi.NAMES) */
    for (int i = 0; i < DET_NAMES; i++) o[tel_end + i] = F->det_values[i];
    tel_end += DET_NAMES;
  }
  if (P->extra != 0.0) { /* flightlog.EXTRA_LAYOUT, after the telemetry */
    double *e = o + tel_end;
    put3(e + XCOL_WIND, F->wind[0], F->wind[1], F->wind[2]);
    put3(e + XCOL_RATES, p, q, r);
    if (F->has_meas) {
      const double *m = F->meas;
      put3(e + XCOL_POS_MEAS, m[0], m[1], m[2]);
      put3(e + XCOL_VEL_MEAS, m[3], m[4], m[5]);
      put3(e + XCOL_RATES_MEAS, m[9], m[10], m[11]);
    } else {
      put3(e + XCOL_POS_MEAS, x, y, z);
      put3(e + XCOL_VEL_MEAS, vx, vy, vz);
      put3(e + XCOL_RATES_MEAS, p, q, r);
    }
    for (int i = 0; i < 4; i++) {
      e[XCOL_ROTOR_FAULT + i] = F->fault_state[i];
      e[XCOL_ROTOR_EFFECTIVENESS + i] = F->effectiveness[i];
    }
  }

  F->mj_step(F->m, d);

  if (d->warning[mjWARN_BADQACC].number || d->warning[mjWARN_BADQVEL].number ||
      d->warning[mjWARN_BADQPOS].number)
    return EXIT_MUJOCO;
  if (F->airborne && d->ncon > 0) return EXIT_FLOOR;
  if (1.0 - 2.0 * (qx * qx + qy * qy) < P->cos_crash) return EXIT_TILT;
  return EXIT_COMPLETE;
}

/* ------------------------------------------------------------------ Python interface */
static PyObject *py_init(PyObject *self, PyObject *args) {
  unsigned long long flight, params, tab, noise, out, m, d, step, user_error;
  Py_ssize_t n_params, width;
  if (!PyArg_ParseTuple(args, "KKnKKKnKKKK", &flight, &params, &n_params, &tab, &noise, &out, &width, &m, &d, &step,
                        &user_error))
    return NULL;
  if ((size_t)n_params != N_PARAMS) return PyErr_Format(PyExc_ValueError, "expected %d parameters", (int)N_PARAMS);
  Flight *F = (Flight *)(uintptr_t)flight;
  memset(F, 0, sizeof *F);
  memcpy(&F->P, (const void *)(uintptr_t)params, sizeof F->P);
  F->tab = (const double *)(uintptr_t)tab;
  F->noise = (const double *)(uintptr_t)noise;
  F->out = (double *)(uintptr_t)out;
  F->width = (long)width;
  F->m = (const mjModel *)(uintptr_t)m;
  F->d = (mjData *)(uintptr_t)d;
  F->mj_step = (void (*)(const mjModel *, mjData *))(uintptr_t)step;
  F->mju_user_error = (void (**)(const char *))(uintptr_t)user_error;
  const double *axes = F->tab + (long)F->P.axes_off; /* per slot: law, AXIS_P params, AXIS_S states */
  for (int i = 0; i < 6; i++) {
    const double *a = axes + i * (1 + AXIS_P + AXIS_S);
    F->axis[i].law = (int)a[0];
    memcpy(F->axis[i].p, a + 1, sizeof F->axis[i].p);
    memcpy(F->axis[i].s, a + 1 + AXIS_P, sizeof F->axis[i].s);
  }
  F->filt[2].x = F->P.yaw0;
  F->euler_ref[2] = F->P.yaw0;
  F->z0 = F->d->qpos[2];
  if (F->P.motor_on != 0.0) memcpy(F->motor, F->tab + (long)F->P.motor_off, sizeof F->motor);
  for (int i = 0; i < 4; i++) F->effectiveness[i] = 1.0;
  F->det_rotor = F->det_candidate = -1; /* RotorFDI.reset: its estimate and values before the first decision */
  for (int i = 0; i < 4; i++) F->det_values[i] = 1.0;
  if (F->P.act_kind != 0.0) { /* the action controller's action and integrals as constructed */
    const double *a = F->tab + (long)F->P.act_off;
    memcpy(F->act, a, sizeof F->act);
    memcpy(F->act_i, a + 4, sizeof F->act_i);
  }
  Py_RETURN_NONE;
}

/* mju_error must not return: it jumps back into advance(), which reports KERNEL_FATAL with the message. */
static _Thread_local jmp_buf *fatal_jump;
static _Thread_local char fatal_message[1024];

static void on_fatal(const char *msg) {
  snprintf(fatal_message, sizeof fatal_message, "%s", msg);
  longjmp(*fatal_jump, 1);
}

/* MuJoCo's warnings while advance() runs without the GIL: kept here, then given to the hook that was set (the
   Python bindings' one calls Python, which needs the GIL). */
#define N_WARNINGS 8
static char warnings[N_WARNINGS][1024];
static int n_warnings;

static void on_warning(const char *msg) {
  if (n_warnings < N_WARNINGS) snprintf(warnings[n_warnings++], sizeof warnings[0], "%s", msg);
}

static int gil_released; /* one advance() at a time runs without the GIL (MuJoCo's hooks are global) */

/* Rows from step k0 on go to out (a buffer of rows of `width` doubles): set_out(flight, out, k0). */
static PyObject *py_set_out(PyObject *self, PyObject *args) {
  unsigned long long flight, out;
  long k0;
  if (!PyArg_ParseTuple(args, "KKl", &flight, &out, &k0)) return NULL;
  Flight *F = (Flight *)(uintptr_t)flight;
  F->out = (double *)(uintptr_t)out;
  F->out_k0 = k0;
  Py_RETURN_NONE;
}

/* The addresses of mju_user_warning and mjcb_time: advance() then runs with the GIL released, MuJoCo's warnings
   buffered and its timer hook off (set_hooks(flight, &mju_user_warning, &mjcb_time)). The timer hook only feeds
   mjData.timer (a profiler's numbers: no physics reads it); the Python bindings install one that reads the clock
   about 16 times per mj_step, a tenth of this loop's time. */
static PyObject *py_set_hooks(PyObject *self, PyObject *args) {
  unsigned long long flight, warning, timer;
  if (!PyArg_ParseTuple(args, "KKK", &flight, &warning, &timer)) return NULL;
  Flight *F = (Flight *)(uintptr_t)flight;
  F->mju_user_warning = (void (**)(const char *))(uintptr_t)warning;
  F->mjcb_time = (mjtNum(**)(void))(uintptr_t)timer;
  Py_RETURN_NONE;
}

/* Steps until k_end, a crash or a pause (KERNEL_PAUSE): returns the code, *t_out the time of the step it ended in.
 * A mju_error inside mj_step jumps back here: KERNEL_FATAL, with fatal_message. */
static int run_steps(Flight *F, long k_end, int *err, double *t_out) {
  volatile int code = EXIT_COMPLETE;
  volatile double t = 0.0;
  void (*previous)(const char *) = *F->mju_user_error;
  jmp_buf jump;
  fatal_message[0] = '\0';
  if (setjmp(jump) == 0) {
    fatal_jump = &jump;
    *F->mju_user_error = on_fatal;
    while (F->k < k_end) {
      t = F->d->time;
      code = one_step(F, err);
      if (code != EXIT_COMPLETE) break;
      F->k++;
    }
  } else {
    code = KERNEL_FATAL;
  }
  *F->mju_user_error = previous;
  fatal_jump = NULL;
  *t_out = t;
  return code;
}

/* Fly steps until k_end or a crash: returns (k, crash code, error code, t of the crash, fatal message). */
static PyObject *py_advance(PyObject *self, PyObject *args) {
  unsigned long long flight;
  long k_end;
  if (!PyArg_ParseTuple(args, "Kl", &flight, &k_end)) return NULL;
  Flight *F = (Flight *)(uintptr_t)flight;
  int err = ERR_NONE;
  double t = 0.0;
  void (*previous_warning)(const char *) = NULL;
  mjtNum (*previous_timer)(void) = NULL;
  int release = F->mju_user_warning != NULL && !gil_released;
  PyThreadState *state = NULL;
  if (release) {
    gil_released = 1;
    n_warnings = 0;
    previous_warning = *F->mju_user_warning;
    *F->mju_user_warning = on_warning;
    if (F->mjcb_time != NULL) {
      previous_timer = *F->mjcb_time;
      *F->mjcb_time = NULL;
    }
    state = PyEval_SaveThread();
  }
  int code = run_steps(F, k_end, &err, &t);
  if (release) {
    PyEval_RestoreThread(state);
    *F->mju_user_warning = previous_warning;
    if (F->mjcb_time != NULL) *F->mjcb_time = previous_timer;
    gil_released = 0;
    for (int i = 0; i < n_warnings && previous_warning != NULL; i++) previous_warning(warnings[i]);
  }
  return Py_BuildValue("liids", F->k, code, err, t, fatal_message);
}

/* ------------------------------------------------------------------ a Python controller on the compiled plant */
/* qsmc/plantloop.py drives these, holding the GIL (the controller is Python): step() flies to the next control step
 * and pauses there (KERNEL_PAUSE) with the controller's inputs; command() or rotors() take its command back; the
 * next step() takes its euler_ref and telemetry for the log rows and resumes the paused step. */

static int copy_values(PyObject *seq, double *dst, long n, const char *what) {
  PyObject *fast = PySequence_Fast(seq, what);
  if (!fast) return -1;
  if (PySequence_Fast_GET_SIZE(fast) != n) {
    PyErr_Format(PyExc_ValueError, "%s: %ld values expected, not %zd", what, n, PySequence_Fast_GET_SIZE(fast));
    Py_DECREF(fast);
    return -1;
  }
  PyObject **items = PySequence_Fast_ITEMS(fast);
  for (long i = 0; i < n; i++) {
    double v = PyFloat_AsDouble(items[i]);
    if (v == -1.0 && PyErr_Occurred()) { Py_DECREF(fast); return -1; }
    dst[i] = v;
  }
  Py_DECREF(fast);
  return 0;
}

static PyObject *tuple_of(const double *v, int n) {
  PyObject *out = PyTuple_New(n);
  if (!out) return NULL;
  for (int i = 0; i < n; i++) {
    PyObject *x = PyFloat_FromDouble(v[i]);
    if (!x) { Py_DECREF(out); return NULL; }
    PyTuple_SET_ITEM(out, i, x);
  }
  return out;
}

/* step(flight, k_end, euler_ref, telemetry): the controller's euler_ref (3) and telemetry (tel_n) after its last
 * update (None: unchanged), then steps until k_end, a crash or the next control step. Returns (k, code, error code,
 * t, fatal message, meas, ref, fault): meas (12) and ref (11) tuples at a pause (code KERNEL_PAUSE, mjData at time t),
 * else None; fault: with a detector, at a pause, the fields of its fdi.FaultEstimate, else None. MuJoCo's timer hook is off meanwhile; its warnings go to the hook that is set (the GIL is held). */
static PyObject *py_step(PyObject *self, PyObject *args) {
  unsigned long long flight;
  long k_end;
  PyObject *eref, *tel;
  if (!PyArg_ParseTuple(args, "KlOO", &flight, &k_end, &eref, &tel)) return NULL;
  Flight *F = (Flight *)(uintptr_t)flight;
  if (eref != Py_None && copy_values(eref, F->euler_ref, 3, "the controller's euler_ref") < 0) return NULL;
  if (tel != Py_None && copy_values(tel, F->ptel, (long)F->P.tel_n, "the controller's telemetry") < 0) return NULL;
  int err = ERR_NONE;
  double t = 0.0;
  mjtNum (*previous_timer)(void) = NULL;
  if (F->mjcb_time != NULL) {
    previous_timer = *F->mjcb_time;
    *F->mjcb_time = NULL;
  }
  int code = run_steps(F, k_end, &err, &t);
  if (F->mjcb_time != NULL) *F->mjcb_time = previous_timer;
  if (code != KERNEL_PAUSE)
    return Py_BuildValue("liidsOOO", F->k, code, err, t, fatal_message, Py_None, Py_None, Py_None);
  PyObject *meas = tuple_of(F->pmeas, 12), *ref = meas ? tuple_of(F->ref, 11) : NULL;
  if (!ref) { Py_XDECREF(meas); return NULL; }
  if (F->P.det_on == 0.0) return Py_BuildValue("liidsNNO", F->k, code, err, t, "", meas, ref, Py_None);
  /* fdi.FaultEstimate's fields: (effectiveness, rotor or None, detected, t_detect or None) */
  PyObject *est = F->det_detected
      ? Py_BuildValue("NiOd", tuple_of(F->det_values, 4), F->det_rotor, Py_True, F->det_t_detect)
      : Py_BuildValue("NOOO", tuple_of(F->det_values, 4), Py_None, Py_False, Py_None);
  if (!est) { Py_DECREF(meas); Py_DECREF(ref); return NULL; }
  return Py_BuildValue("liidsNNN", F->k, code, err, t, "", meas, ref, est);
}

/* command(flight, cmd): the wrench (T, Mx, My, Mz) of a Python controller through the compiled allocator
 * (plant.Allocator.allocate), as sim's loop does after update; returns (Allocator.wrench(u), saturated) for the
 * controller's applied(), or None when cmd is not a tuple or list of 4 floats (Python allocates it, then rotors()). */
static PyObject *py_command(PyObject *self, PyObject *args) {
  unsigned long long flight;
  PyObject *cmd;
  if (!PyArg_ParseTuple(args, "KO", &flight, &cmd)) return NULL;
  if (!(PyTuple_CheckExact(cmd) || PyList_CheckExact(cmd)) || PySequence_Fast_GET_SIZE(cmd) != 4) Py_RETURN_NONE;
  PyObject **items = PySequence_Fast_ITEMS(cmd);
  double c[4], u[4], w[4];
  for (int i = 0; i < 4; i++) {
    if (!PyFloat_CheckExact(items[i])) Py_RETURN_NONE;
    c[i] = PyFloat_AS_DOUBLE(items[i]);
  }
  Flight *F = (Flight *)(uintptr_t)flight;
  F->sat = allocate(F, c, u);
  F->psat = (double)F->sat;
  for (int i = 0; i < 4; i++) { F->cmd[i] = c[i]; F->omega_cmd[i] = sqrt(u[i]); }
  wrench_of(F, u, w);
  return Py_BuildValue("(dddd)O", w[0], w[1], w[2], w[3], F->sat ? Py_True : Py_False);
}

/* rotors(flight, omega_cmd, cmd, saturated): a command Python allocated itself (per-rotor outputs, the controller's
 * own allocator): the rotor speeds, the logged wrench command and the saturation flag (as float(saturated)). */
static PyObject *py_rotors(PyObject *self, PyObject *args) {
  unsigned long long flight;
  PyObject *omega, *cmd;
  double sat;
  if (!PyArg_ParseTuple(args, "KOOd", &flight, &omega, &cmd, &sat)) return NULL;
  Flight *F = (Flight *)(uintptr_t)flight;
  if (copy_values(omega, F->omega_cmd, 4, "rotor speeds") < 0 || copy_values(cmd, F->cmd, 4, "the command") < 0)
    return NULL;
  F->psat = sat;
  Py_RETURN_NONE;
}

/* set_action(flight, action): the action controller's action from this control step on (4 values) */
static PyObject *py_set_action(PyObject *self, PyObject *args) {
  unsigned long long flight;
  PyObject *action;
  if (!PyArg_ParseTuple(args, "KO", &flight, &action)) return NULL;
  if (copy_values(action, ((Flight *)(uintptr_t)flight)->act, 4, "the action") < 0) return NULL;
  Py_RETURN_NONE;
}

/* set_python(flight, telemetry buffer): this flight's controller is Python's (py_ctrl); its telemetry goes there */
static PyObject *py_set_python(PyObject *self, PyObject *args) {
  unsigned long long flight, tel;
  if (!PyArg_ParseTuple(args, "KK", &flight, &tel)) return NULL;
  ((Flight *)(uintptr_t)flight)->ptel = (double *)(uintptr_t)tel;
  Py_RETURN_NONE;
}

/* ------------------------------------------------------------------ what the switches implement */
/* implemented() runs each switch on a code (MAX_CODE of them) with zeroed inputs and reports the codes that do not
 * reach its default: branch. kernel.py refuses every other code, so a kind declared in Python but not written
 * here flies in the Python loop and says why. */
static Flight probe_flight; /* zeroed; only under the GIL */
static double probe_table[64];

static int probe_position(int code) {
  Axis A; memset(&A, 0, sizeof A); A.law = code;
  int err = ERR_NONE;
  position_law(&A, 0.0, 0.0, 0.0, 0.0, 0, &err);
  return err != ERR_UNIMPLEMENTED;
}
static int probe_attitude(int code) {
  Axis A; memset(&A, 0, sizeof A); A.law = code;
  int err = ERR_NONE;
  attitude_law(&A, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, &err);
  return err != ERR_UNIMPLEMENTED;
}
static int probe_profile(int code) {
  memset(probe_table, 0, sizeof probe_table);
  probe_table[0] = code;
  const double *pc = probe_table;
  int err = ERR_NONE;
  profile(&pc, 0.0, &err);
  return err != ERR_UNIMPLEMENTED;
}
static int probe_trajectory(int code) {
  double r[11];
  memset(&probe_flight, 0, sizeof probe_flight);
  memset(probe_table, 0, sizeof probe_table);
  probe_flight.tab = probe_table;
  probe_flight.P.traj_kind = code;
  int err = ERR_NONE;
  trajectory(&probe_flight, 0.0, r, &err);
  return err != ERR_UNIMPLEMENTED;
}
static int probe_fault(int code) {
  int err = ERR_NONE;
  fault_step(code, &err);
  return err != ERR_UNIMPLEMENTED;
}

static PyObject *probe_codes(int (*probe)(int)) {
  PyObject *out = PyList_New(0);
  for (int c = 0; out && c < MAX_CODE; c++)
    if (probe(c)) {
      PyObject *v = PyLong_FromLong(c);
      if (!v || PyList_Append(out, v) < 0) { Py_XDECREF(v); Py_DECREF(out); return NULL; }
      Py_DECREF(v);
    }
  return out;
}

static PyObject *py_implemented(PyObject *self, PyObject *noargs) {
  const char *names[] = {"position_law", "attitude_law", "profile", "trajectory", "fault"};
  int (*probes[])(int) = {probe_position, probe_attitude, probe_profile, probe_trajectory, probe_fault};
  PyObject *out = PyDict_New();
  for (int i = 0; out && i < 5; i++) {
    PyObject *codes = probe_codes(probes[i]);
    if (!codes || PyDict_SetItemString(out, names[i], codes) < 0) { Py_XDECREF(codes); Py_DECREF(out); return NULL; }
    Py_DECREF(codes);
  }
  return out;
}

static PyMethodDef methods[] = {
    {"implemented", py_implemented, METH_NOARGS,
     "implemented() -> {switch: [codes]}: the codes each switch implements (position_law, attitude_law, profile, "
     "trajectory, fault)"},
    {"init", py_init, METH_VARARGS,
     "init(flight, params, n_params, tab, noise, out, width, model, data, mj_step, &mju_user_error)"},
    {"advance", py_advance, METH_VARARGS, "advance(flight, k_end) -> (k, crash, error, t, fatal message)"},
    {"step", py_step, METH_VARARGS,
     "step(flight, k_end, euler_ref, telemetry) -> (k, code, error, t, fatal message, meas, ref, fault): a Python "
     "controller's flight, to its next control step (KERNEL_PAUSE); fault: the detector's estimate's fields"},
    {"command", py_command, METH_VARARGS, "command(flight, cmd) -> (wrench, saturated) or None"},
    {"rotors", py_rotors, METH_VARARGS, "rotors(flight, omega_cmd, cmd, saturated)"},
    {"set_python", py_set_python, METH_VARARGS, "set_python(flight, telemetry buffer)"},
    {"set_action", py_set_action, METH_VARARGS, "set_action(flight, action): the action controller's action"},
    {"set_out", py_set_out, METH_VARARGS, "set_out(flight, out, k0): rows from step k0 on go to out"},
    {"set_hooks", py_set_hooks, METH_VARARGS,
     "set_hooks(flight, &mju_user_warning, &mjcb_time): advance() releases the GIL, buffering MuJoCo's warnings, "
     "its timer hook off"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel",
                                    "The closed loop of qsmc.sim in C (see qsmc/kernel.py).", -1, methods};

PyMODINIT_FUNC PyInit__kernel(void) {
  PyObject *mod = PyModule_Create(&module);
  if (!mod) return NULL;
  PyObject *names = PyTuple_New(N_PARAMS);
  for (size_t i = 0; i < N_PARAMS; i++) PyTuple_SET_ITEM(names, i, PyUnicode_FromString(param_names[i]));
  PyModule_AddObject(mod, "PARAM_NAMES", names);
  PyModule_AddIntConstant(mod, "FLIGHT_SIZE", (long)sizeof(Flight));
  PyModule_AddIntConstant(mod, "AXIS_P", AXIS_P);
  PyModule_AddIntConstant(mod, "AXIS_S", AXIS_S);
  PyModule_AddIntConstant(mod, "PAUSE", KERNEL_PAUSE);
  PyModule_AddIntConstant(mod, "MJ_VERSION_HEADER", mjVERSION_HEADER);
  PyModule_AddStringConstant(mod, "LAYOUT", QSMC_LAYOUT);
  return mod;
}
