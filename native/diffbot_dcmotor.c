/* diffbot.dcmotor: a MuJoCo plugin for the pair of DC motors of the
 * differentially steered robot of Dusek, Honc, Sharma (2011), fed from ONE
 * supply of internal resistance R_z (eq. 11a,b), plus the chassis drag of
 * eq. (4), (5).
 *
 * One plugin instance drives BOTH wheel actuators (the shared R_z couples
 * their currents, so neither motor can be computed alone). Per motor x:
 *
 *     L di_x/dt = u_x U0 - K w_x - R i_x - R_z (i_L + i_P)      (11a,b)
 *     actuator force = K i_x                                       (12a,b: motor torque)
 *
 *   i_x  = mjData.act of actuator x (its only activation; MuJoCo integrates it
 *          with the rest of the state, in every stage of RK4),
 *   u_x  = mjData.ctrl of actuator x: the duty in [-1, 1]; the motor's terminal
 *          voltage is u_x * U0 (clamped to the actuator's ctrlrange if it has
 *          one, like MuJoCo clamps the controls of its own actuators),
 *   w_x  = mjData.actuator_velocity of actuator x: the motor-side speed, i.e.
 *          gear * wheel joint velocity, gear = p_G;
 *   the joint torque is gear * K i_x (MuJoCo multiplies the actuator force by
 *   the gear).
 *
 * Chassis drag (optional, capability mjPLUGIN_PASSIVE): with site B given,
 * a force -k_v v_B h at B and a torque -k_omega w_B about the world vertical
 * are added to qfrc_passive, where h is the site's x axis projected on the
 * ground (the heading), v_B the velocity of B along h and w_B the vertical
 * component of the chassis angular velocity.
 *
 * Configuration attributes (all strings of numbers, SI units; the ranges are
 * analytic.Params', and a number is accepted exactly when the command line's
 * --set would accept it for that parameter: see parse_decimal):
 *   R, L, K, U0   > 0   winding resistance [ohm], inductance [H],
 *                       torque = back-EMF constant [N m/A], supply voltage [V]
 *   R_z          >= 0   supply internal resistance [ohm] (0: no coupling)
 *   site                name of the site at B (omit, with k_v and k_omega, for
 *                       no drag)
 *   k_v, k_omega >= 0   drag coefficients [kg/s], [N m s/rad]
 * and L must keep the current loop stable at the model's timestep under its
 * integrator: L > h (R + 2 R_z) / z_max, z_max = 2 (Euler, implicit,
 * implicitfast) or 2.785 (RK4); see check_stability.
 *
 * The instance must be referenced by exactly two actuators, each with
 * actdim="1", dyntype "none" (the plugin owns the activation dynamics), one
 * control and one force output on a joint transmission, gear (= p_G) > 0, a
 * ctrlrange (if any) within the duty's [-1, 1]; their joints must be two
 * different hinges on two different bodies, below the body of the drag site.
 * Anything else fails when the model is compiled or an mjData is made
 * (mju_error with the reason: attribute, value, allowed range; the Python
 * bindings raise it as an exception).
 *
 * The library refuses to register into a MuJoCo whose version differs from
 * the headers it was compiled against (the mjModel/mjData layout changes);
 * diffbot_dcmotor_status() tells why it did not register.
 */

#define _GNU_SOURCE  /* newlocale, strtod_l: numbers parsed in the C locale */
#include <locale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define DCM_NAME "diffbot.dcmotor"
#define DCM_EXPORT __attribute__((visibility("default")))

enum { A_R, A_L, A_K, A_RZ, A_U0, A_SITE, A_KV, A_KW, A_COUNT };
/* bytes of an instance's config attribute text (its values, each NUL-terminated) kept to
 * recognise a model by content: eight values written as decimals take ~150 */
#define DCM_ATTR_MAX 1024
static const char* const kAttributes[A_COUNT] = {
  "R", "L", "K", "R_z", "U0", "site", "k_v", "k_omega"
};

typedef struct {
  mjtNum R, L, K, Rz, U0, kv, kw;
  int act[2];      /* actuator ids, in id order */
  int actadr[2];   /* their activation (current) addresses */
  int ctrladr[2];  /* their control addresses */
  int outadr[2];   /* their force output addresses */
  int site;        /* site at B, -1: no drag */
  int body;        /* the site's body */
  const mjModel* model;  /* the model this configuration was read from */
  mjtNum timestep;       /* and its timestep and integrator, which the stability check used */
  int integrator;
  int nattr;             /* and its config attribute text (see config_for) */
  char attr[DCM_ATTR_MAX];
} dcmotor;

/* ------------------------------------------------------------------ numbers */

/* The numbers accepted are exactly those the command line accepts for the same
 * parameter (analytic.params.parse_value: ASCII only, Python's str.strip(), then
 * a plain decimal, then the range of analytic.Params):
 *   - surrounding ASCII whitespace is ignored (str.strip(): \t \n \v \f \r,
 *     0x1c..0x1f and space);
 *   - a decimal float: [+-] digits [. digits] [e|E [+-] digits], or [+-] . digits
 *     (no underscores: Python's float() takes 1_000, the command line does not);
 *   - no hex, no inf/infinity/nan, nothing that overflows to infinity (1e999);
 *     an underflow is 0 or subnormal, as in Python;
 *   - locale-independent (the decimal point is '.' whatever LC_NUMERIC says);
 *   - the value is the correctly rounded double (glibc strtod, like Python's).
 * Non-ASCII text is refused (as on the command line), so a configuration never
 * depends on a Unicode table. */

typedef enum {
  NUM_OK = 0,
  NUM_NOT_A_NUMBER,  /* not a decimal float */
  NUM_NOT_FINITE,    /* inf, nan, or overflows */
  NUM_NOT_ASCII,     /* a byte >= 0x80 */
  NUM_OUT_OF_RANGE
} num_status;

typedef enum { RANGE_POSITIVE, RANGE_NONNEGATIVE } num_range;

/* one row per numeric attribute: the analytic.Params field it is, its range and unit
 * (the same words as analytic.params._describe; a test compares them) */
typedef struct {
  int attribute;
  const char* param;  /* analytic.Params field */
  num_range range;
  const char* unit;
} num_spec;

static const num_spec kNumbers[] = {
  {A_R, "R", RANGE_POSITIVE, "ohm"},
  {A_L, "L", RANGE_POSITIVE, "H"},
  {A_K, "K", RANGE_POSITIVE, "N*m/A = V*s/rad"},
  {A_RZ, "R_z", RANGE_NONNEGATIVE, "ohm"},
  {A_U0, "U_0", RANGE_POSITIVE, "V"},
  {A_KV, "k_v", RANGE_NONNEGATIVE, "kg/s"},
  {A_KW, "k_omega", RANGE_NONNEGATIVE, "N*m*s/rad"},
};
#define NUM_COUNT ((int)(sizeof(kNumbers) / sizeof(kNumbers[0])))

static const num_spec* number_spec(int a) {
  for (int i = 0; i < NUM_COUNT; i++) {
    if (kNumbers[i].attribute == a) return kNumbers + i;
  }
  return NULL;
}

static int is_strip_space(unsigned char ch) {
  /* Python's str.isspace() for ASCII */
  return ch == ' ' || (ch >= '\t' && ch <= '\r') || (ch >= 0x1c && ch <= 0x1f);
}

static int is_digit(char ch) { return ch >= '0' && ch <= '9'; }

/* one or more digits; returns the end, or NULL if none */
static const char* scan_digitpart(const char* s, const char* end) {
  if (s >= end || !is_digit(*s)) return NULL;
  while (s < end && is_digit(*s)) s++;
  return s;
}

static int equals_nocase(const char* s, const char* end, const char* word) {
  size_t n = strlen(word);
  if ((size_t)(end - s) != n) return 0;
  for (size_t i = 0; i < n; i++) {
    char ch = s[i];
    if (ch >= 'A' && ch <= 'Z') ch = (char)(ch - 'A' + 'a');
    if (ch != word[i]) return 0;
  }
  return 1;
}

static locale_t g_c_locale = (locale_t)0;

/* Parse text (see above) into *out. */
static num_status parse_decimal(const char* text, double* out) {
  for (const char* p = text; *p; p++) {
    if ((unsigned char)*p >= 0x80) return NUM_NOT_ASCII;
  }
  const char* s = text;
  const char* end = text + strlen(text);
  while (s < end && is_strip_space((unsigned char)*s)) s++;
  while (end > s && is_strip_space((unsigned char)end[-1])) end--;

  const char* body = s;
  if (s < end && (*s == '+' || *s == '-')) s++;
  if (equals_nocase(s, end, "inf") || equals_nocase(s, end, "infinity") || equals_nocase(s, end, "nan")) {
    return NUM_NOT_FINITE;
  }
  const char* q = scan_digitpart(s, end);
  if (q) {
    if (q < end && *q == '.') {
      q++;
      const char* f = scan_digitpart(q, end);
      if (f) q = f;
    }
  } else {
    if (s >= end || *s != '.') return NUM_NOT_A_NUMBER;
    q = scan_digitpart(s + 1, end);
    if (!q) return NUM_NOT_A_NUMBER;
  }
  if (q < end && (*q == 'e' || *q == 'E')) {
    const char* e = q + 1;
    if (e < end && (*e == '+' || *e == '-')) e++;
    e = scan_digitpart(e, end);
    if (!e) return NUM_NOT_A_NUMBER;
    q = e;
  }
  if (q != end) return NUM_NOT_A_NUMBER;

  /* the number alone (without the surrounding blanks), for strtod in the C locale */
  size_t n = (size_t)(end - body);
  char local[64];
  char* buf = n < sizeof(local) ? local : (char*)malloc(n + 1);
  if (!buf) return NUM_NOT_A_NUMBER;
  size_t k = 0;
  for (const char* p = body; p < end; p++) buf[k++] = *p;
  buf[k] = '\0';
  char* stop = NULL;
  double v = g_c_locale ? strtod_l(buf, &stop, g_c_locale) : strtod(buf, &stop);
  int whole = stop == buf + k;
  if (buf != local) free(buf);
  if (!whole) return NUM_NOT_A_NUMBER;  /* cannot happen after the scan above */
  if (!isfinite(v)) return NUM_NOT_FINITE;
  *out = v;
  return NUM_OK;
}

static const char* range_text(num_range r) { return r == RANGE_POSITIVE ? "> 0" : ">= 0"; }

/* Parse one numeric attribute; on failure write the reason (attribute, value,
 * allowed range) into msg and return the status. */
static num_status parse_attribute(int a, const char* text, double* out, char* msg, size_t msglen) {
  const num_spec* sp = number_spec(a);
  const char* key = kAttributes[a];
  double v = 0;
  num_status st = parse_decimal(text, &v);
  if (st == NUM_OK && !(sp->range == RANGE_POSITIVE ? v > 0 : v >= 0)) st = NUM_OUT_OF_RANGE;
  if (st != NUM_OK && msg && msglen) {
    static const char* const why[] = {
      "", "is not a number", "is not finite", "is not ASCII", "is outside its range"};
    snprintf(msg, msglen,
             "config attribute %s = '%s' %s (allowed: %s %s, a decimal number written as for the "
             "command line's --set %s=...)", key, text, why[st], range_text(sp->range), sp->unit, sp->param);
  }
  if (st == NUM_OK) *out = v;
  return st;
}

/* ------------------------------------------------------------------ stability */

/* The current loop, eq. (11a,b) with the speeds held, is di/dt = A i + b with
 *   A = -(1/L) [[R + R_z, R_z], [R_z, R + R_z]],
 * eigenvalues -(R + 2 R_z)/L (common mode, the fastest) and -R/L (difference).
 * MuJoCo integrates the activations explicitly: Euler, implicit, implicitfast
 * (and discrete) advance act by h act_dot (mj_advance), RK4 takes them
 * through its four stages. With z = h (R + 2 R_z)/L > 0 the common mode is
 * multiplied per step by
 *   Euler family: 1 - z                                 stable iff z < 2
 *   RK4:          1 - z + z^2/2 - z^3/6 + z^4/24        stable iff z < z_rk4,
 * z_rk4 the real root of z^3 - 4 z^2 + 12 z - 24 = 0, where the RK4 factor
 * climbs back to +1 (it is > 0 for every z: no sign flip as in Euler). The back-EMF couples in the mechanics, whose poles
 * are orders of magnitude slower; the electrical pole moves by K^2/(J L) ~ that
 * ratio, which the bound ignores. */

/* real root of z^3 - 4 z^2 + 12 z - 24 (the polynomial is increasing: its
 * derivative 3 z^2 - 8 z + 12 has no real root), by bisection on [2, 3] */
static double rk4_stability_limit(void) {
  double lo = 2.0, hi = 3.0;
  for (int it = 0; it < 200 && hi - lo > 0; it++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    double f = ((mid - 4.0) * mid + 12.0) * mid - 24.0;
    if (f < 0) lo = mid; else hi = mid;
  }
  return lo;
}

static const char* integrator_name(int integrator) {
  switch (integrator) {
    case mjINT_EULER:        return "Euler";
    case mjINT_RK4:          return "RK4";
    case mjINT_IMPLICIT:     return "implicit";
    case mjINT_IMPLICITFAST: return "implicitfast";
    case mjINT_DISCRETE:     return "discrete";
    default:                 return "unknown";
  }
}

/* z below which the integrator keeps the current loop stable */
static double stability_limit(int integrator) {
  return integrator == mjINT_RK4 ? rk4_stability_limit() : 2.0;
}

/* 0 if the current loop is stable at timestep h under integrator; else a message */
static int check_stability(double R, double L, double Rz, double h, int integrator, char* msg, size_t msglen) {
  double zmax = stability_limit(integrator);
  double rate = (R + 2 * Rz) / L;  /* |eigenvalue| [1/s] */
  double z = h * rate;
  if (z < zmax) return 0;
  double Lmin = h * (R + 2 * Rz) / zmax;
  snprintf(msg, msglen,
           "config attribute L = %.6g H makes the current loop unstable at the model's timestep "
           "%.17g s under the %s integrator: its fastest eigenvalue -(R + 2 R_z)/L = %.6g 1/s gives "
           "h*lambda = %.6g, outside the stable interval (-%.10g, 0) of %s on the real axis; "
           "stable range: L > h (R + 2 R_z) / %.10g = %.6g H (or a smaller timestep: h < %.6g s)",
           L, h, integrator_name(integrator), -rate, -z, zmax, integrator_name(integrator), zmax, Lmin,
           zmax / rate);
  return 1;
}

/* ------------------------------------------------------------------ config */

static const char* instance_name(const mjModel* m, int instance) {
  const char* name = m->names + m->name_pluginadr[instance];
  return name[0] ? name : "(unnamed)";
}

static const char* actuator_name(const mjModel* m, int i) {
  const char* name = m->names + m->name_actuatoradr[i];
  return name[0] ? name : "(unnamed)";
}

static const char* joint_name(const mjModel* m, int j) {
  const char* name = m->names + m->name_jntadr[j];
  return name[0] ? name : "(unnamed)";
}

static const char* joint_type_name(int type) {
  switch (type) {
    case mjJNT_FREE:  return "free";
    case mjJNT_BALL:  return "ball";
    case mjJNT_SLIDE: return "slide";
    case mjJNT_HINGE: return "hinge";
    default:          return "unknown";
  }
}

#define DCM_MSG 1024

/* Read numeric attribute a. MuJoCo stores an attribute that is not given as
 * "": that is "missing" (an error if required, else returns 0). */
static int read_number(const mjModel* m, int instance, int a, int required, mjtNum* out) {
  const char* key = kAttributes[a];
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) {
    if (required) {
      mju_error(DCM_NAME " instance '%s': missing config attribute '%s' "
                "(required: R, L, K, R_z, U0)", instance_name(m, instance), key);
    }
    return 0;
  }
  char msg[DCM_MSG];
  double v = 0;
  if (parse_attribute(a, text, &v, msg, sizeof(msg)) != NUM_OK) {
    mju_error(DCM_NAME " instance '%s': %s", instance_name(m, instance), msg);
  }
  *out = (mjtNum)v;
  return 1;
}

static const char* dyntype_name(int dyntype) {
  switch (dyntype) {
    case mjDYN_NONE:        return "none";
    case mjDYN_INTEGRATOR:  return "integrator";
    case mjDYN_FILTER:      return "filter";
    case mjDYN_FILTEREXACT: return "filterexact";
    case mjDYN_MUSCLE:      return "muscle";
    case mjDYN_DCMOTOR:     return "dcmotor";
    case mjDYN_PID:         return "pid";
    case mjDYN_USER:        return "user";
    default:                return "unknown";
  }
}

/* is body `b` the body `anc` or below it? */
static int body_is_under(const mjModel* m, int b, int anc) {
  while (b > 0 && b != anc) b = m->body_parentid[b];
  return b == anc;
}

/* The instance's config attribute text in m (MuJoCo stores the values of all
 * instances back to back, one NUL-terminated string per attribute). */
static const char* attr_text(const mjModel* m, int instance, int* len) {
  int adr = m->plugin_attradr[instance];
  int end = instance + 1 < m->nplugin ? m->plugin_attradr[instance + 1] : m->npluginattr;
  *len = end - adr;
  return m->plugin_attr + adr;
}

/* Validate the model and fill `c`; every failure is an mju_error (no return). */
static void configure(const mjModel* m, int instance, dcmotor* c) {
  const char* iname = instance_name(m, instance);
  char msg[DCM_MSG];
  int nattr;
  const char* attr = attr_text(m, instance, &nattr);
  if (nattr > DCM_ATTR_MAX) {
    mju_error(DCM_NAME " instance '%s': its config attributes take %d bytes of text (allowed: at most %d)",
              iname, nattr, DCM_ATTR_MAX);
  }
  c->nattr = nattr;
  memcpy(c->attr, attr, (size_t)nattr);
  read_number(m, instance, A_R, 1, &c->R);
  read_number(m, instance, A_L, 1, &c->L);
  read_number(m, instance, A_K, 1, &c->K);
  read_number(m, instance, A_RZ, 1, &c->Rz);
  read_number(m, instance, A_U0, 1, &c->U0);

  /* an inductance too small for the timestep: the current diverges from the first step */
  if (check_stability(c->R, c->L, c->Rz, m->opt.timestep, m->opt.integrator, msg, sizeof(msg))) {
    mju_error(DCM_NAME " instance '%s': %s", iname, msg);
  }
  c->timestep = m->opt.timestep;
  c->integrator = m->opt.integrator;

  /* drag: site, k_v, k_omega all given or none */
  const char* site = mj_getPluginConfig(m, instance, kAttributes[A_SITE]);
  int has_kv = read_number(m, instance, A_KV, 0, &c->kv);
  int has_kw = read_number(m, instance, A_KW, 0, &c->kw);
  int has_site = site && site[0];
  if (has_site != has_kv || has_site != has_kw) {
    mju_error(DCM_NAME " instance '%s': chassis drag needs all of 'site', 'k_v' and 'k_omega' "
              "(or none of them for no drag)", iname);
  }
  c->site = -1;
  c->body = -1;
  if (has_site) {
    c->site = mj_name2id(m, mjOBJ_SITE, site);
    if (c->site < 0) {
      mju_error(DCM_NAME " instance '%s': config attribute site = '%s' names no site",
                iname, site);
    }
    c->body = m->site_bodyid[c->site];
    if (c->body <= 0) {
      mju_error(DCM_NAME " instance '%s': site '%s' is on the world body, not on the chassis",
                iname, site);
    }
  } else {
    c->kv = 0;
    c->kw = 0;
  }

  /* actuators */
  int n = 0;
  for (int i = 0; i < m->nactuator; i++) {
    if (m->actuator_plugin[i] != instance) continue;
    if (n < 2) c->act[n] = i;
    n++;
  }
  if (n != 2) {
    mju_error(DCM_NAME " instance '%s' drives %d actuator(s); it must drive exactly 2 "
              "(the left and the right motor, which share the supply resistance R_z)", iname, n);
  }
  for (int k = 0; k < 2; k++) {
    int i = c->act[k];
    const char* aname = actuator_name(m, i);
    if (m->actuator_dyntype[i] != mjDYN_NONE) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' has dyntype \"%s\"; it must be "
                "\"none\" (the plugin computes the current's dynamics)", iname, i, aname,
                dyntype_name(m->actuator_dyntype[i]));
    }
    if (m->actuator_actnum[i] != 1 || m->actuator_actadr[i] < 0) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' has %d activation(s); it needs "
                "exactly 1 (the motor current): add actdim=\"1\"", iname, i, aname,
                m->actuator_actnum[i]);
    }
    if (m->actuator_ctrlnum[i] != 1 || m->actuator_outnum[i] != 1) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' has %d control(s) and %d output(s); "
                "it needs 1 and 1", iname, i, aname, m->actuator_ctrlnum[i],
                m->actuator_outnum[i]);
    }
    if (m->actuator_trntype[i] != mjTRN_JOINT) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' must act on a joint (the wheel hinge)",
                iname, i, aname);
    }
    int j = m->actuator_trnid[2 * i];
    if (m->jnt_type[j] != mjJNT_HINGE) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' drives joint '%s' of type %s; a motor "
                "turns a wheel: the joint must be a hinge", iname, i, aname, joint_name(m, j),
                joint_type_name(m->jnt_type[j]));
    }
    /* the gear is the gearbox ratio p_G (analytic.Params: > 0, finite) */
    mjtNum gear = m->actuator_gear[6 * m->actuator_outadr[i]];
    if (!(isfinite(gear) && gear > 0)) {
      mju_error(DCM_NAME " instance '%s': actuator %d '%s' has gear %.17g; it is the gearbox "
                "ratio p_G (allowed: > 0, finite)", iname, i, aname, (double)gear);
    }
    /* the control is the duty u: the motor gets u U0, and no more than the supply's U0 */
    int cadr = m->actuator_ctrladr[i];
    if (m->actuator_ctrllimited[cadr]) {
      const mjtNum* r = m->actuator_ctrlrange + 2 * cadr;
      if (!(r[0] >= -1 && r[1] <= 1)) {
        mju_error(DCM_NAME " instance '%s': actuator %d '%s' has ctrlrange [%.17g, %.17g]; the "
                  "control is the duty u, the motor gets u U0 from a supply of U0 volts "
                  "(allowed: within [-1, 1])", iname, i, aname, (double)r[0], (double)r[1]);
      }
    }
    c->actadr[k] = m->actuator_actadr[i];
    c->ctrladr[k] = cadr;
    c->outadr[k] = m->actuator_outadr[i];
  }
  int j0 = m->actuator_trnid[2 * c->act[0]], j1 = m->actuator_trnid[2 * c->act[1]];
  if (j0 == j1) {
    mju_error(DCM_NAME " instance '%s': actuators %d '%s' and %d '%s' both drive joint '%s'; "
              "the two motors drive the two wheels (two different hinge joints)", iname, c->act[0],
              actuator_name(m, c->act[0]), c->act[1], actuator_name(m, c->act[1]), joint_name(m, j0));
  }
  int b0 = m->jnt_bodyid[j0], b1 = m->jnt_bodyid[j1];
  if (b0 == b1) {
    mju_error(DCM_NAME " instance '%s': joints '%s' and '%s' are on the same body; each motor "
              "turns its own wheel (a body of its own)", iname, joint_name(m, j0), joint_name(m, j1));
  }
  if (c->site >= 0) {
    /* the drag acts on the chassis, which carries both wheels */
    for (int k = 0; k < 2; k++) {
      int jb = k ? b1 : b0;
      if (!body_is_under(m, jb, c->body) || jb == c->body) {
        mju_error(DCM_NAME " instance '%s': the wheel joint '%s' is not on a body below the "
                  "chassis body of site '%s' (the drag site must be on the body carrying both "
                  "wheels)", iname, joint_name(m, k ? j1 : j0), site);
      }
    }
  }
}

/* ------------------------------------------------------------------ physics */

static int actuator_disabled(const mjModel* m, int i) {
  int group = m->actuator_group[i];
  return group >= 0 && group <= 30 && (m->opt.disableactuator & (1 << group));
}

static mjtNum duty(const mjModel* m, const mjData* d, const dcmotor* c, int k) {
  int adr = c->ctrladr[k];
  mjtNum u = d->ctrl[adr];
  if (m->actuator_ctrllimited[adr] && !(m->opt.disableflags & mjDSBL_CLAMPCTRL)) {
    const mjtNum* range = m->actuator_ctrlrange + 2 * adr;
    u = u < range[0] ? range[0] : (u > range[1] ? range[1] : u);
  }
  return u;
}

/* The instance's configuration for model m. An mjData may be stepped with
 * another model of the same structure (mujoco.rollout with one model per
 * rollout shares its per-thread mjData across them): the configuration
 * (R_z, U0, ... may differ) is then re-read from that model, once per switch.
 * So it is when the model's timestep or integrator was changed after the
 * mjData was made: the stability of the current loop depends on them.
 * The pointer alone does not name a model: a model compiled after another was
 * freed may get its address (a fit that recompiles a model per parameter set
 * does exactly that), so the attribute text is compared too (memcmp of ~150
 * bytes per call; a step calls this 2-8 times). */
static const dcmotor* config_for(const mjModel* m, mjData* d, int instance) {
  dcmotor* c = (dcmotor*)d->plugin_data[instance];
  int nattr;
  const char* attr = attr_text(m, instance, &nattr);
  if (c->model != m || c->timestep != m->opt.timestep || c->integrator != m->opt.integrator ||
      c->nattr != nattr || memcmp(c->attr, attr, (size_t)nattr) != 0) {
    configure(m, instance, c);
    c->model = m;
  }
  return c;
}

/* act_dot of both currents, eq. (11a,b) */
static void dcm_act_dot(const mjModel* m, mjData* d, int instance) {
  const dcmotor* c = config_for(m, d, instance);
  mjtNum iL = d->act[c->actadr[0]];
  mjtNum iP = d->act[c->actadr[1]];
  mjtNum isum = iL + iP;
  for (int k = 0; k < 2; k++) {
    mjtNum i = d->act[c->actadr[k]];
    mjtNum w = d->actuator_velocity[c->outadr[k]];
    mjtNum u = duty(m, d, c, k);
    d->act_dot[c->actadr[k]] = (u * c->U0 - c->K * w - c->R * i - c->Rz * isum) / c->L;
  }
}

/* motor torques K i (actuator space) */
static void compute_actuator(const mjModel* m, mjData* d, const dcmotor* c) {
  for (int k = 0; k < 2; k++) {
    int a = c->act[k];
    int adr = c->actadr[k];
    mjtNum i = d->act[adr];
    if (m->actuator_actearly[a]) {
      /* same next-activation rule as MuJoCo's Euler step for dyntype none */
      i = i + d->act_dot[adr] * m->opt.timestep;
      if (m->actuator_actlimited[a]) {
        const mjtNum* range = m->actuator_actrange + 2 * a;
        i = i < range[0] ? range[0] : (i > range[1] ? range[1] : i);
      }
    }
    d->actuator_force[c->outadr[k]] = actuator_disabled(m, a) ? 0 : c->K * i;
  }
}

/* chassis drag, eq. (4), (5), into qfrc_passive.
 * With J_p, J_r the translational / rotational Jacobians of site B (world frame):
 *   v_B = h . (J_p qvel),  w_B = e_z . (J_r qvel),
 *   qfrc_passive += J_p^T (-k_v v_B h) + J_r^T (-k_omega w_B e_z)
 * (what mj_objectVelocity + mj_applyFT compute, in one Jacobian evaluation). */
#define DCM_LOCAL_NV 64
static void compute_passive(const mjModel* m, mjData* d, const dcmotor* c) {
  if (c->site < 0) return;
  const mjtNum* R = d->site_xmat + 9 * c->site;
  mjtNum hx = R[0], hy = R[3];
  mjtNum nh = mju_sqrt(hx * hx + hy * hy);
  if (nh < mjMINVAL) return;  /* chassis standing on its nose: no heading */
  hx = hx / nh;
  hy = hy / nh;

  int nv = m->nv;
  mjtNum local[6 * DCM_LOCAL_NV];
  mjtNum* jac = local;
  if (nv > DCM_LOCAL_NV) {
    mj_markStack(d);
    jac = mj_stackAllocNum(d, 6 * (size_t)nv);
  }
  mjtNum* jacp = jac;           /* 3 x nv */
  mjtNum* jacr = jac + 3 * nv;  /* 3 x nv */
  mj_jacSite(m, d, jacp, jacr, c->site);

  const mjtNum* qvel = d->qvel;
  const mjtNum* jrz = jacr + 2 * nv;
  mjtNum vB = 0, wB = 0;
  for (int j = 0; j < nv; j++) {
    mjtNum jh = hx * jacp[j] + hy * jacp[nv + j];  /* row h^T J_p */
    jacp[j] = jh;                                   /* keep it for the force */
    vB += jh * qvel[j];
    wB += jrz[j] * qvel[j];
  }
  mjtNum fv = -c->kv * vB, tw = -c->kw * wB;
  mjtNum* qfrc = d->qfrc_passive;
  for (int j = 0; j < nv; j++) {
    qfrc[j] += fv * jacp[j] + tw * jrz[j];
  }
  if (nv > DCM_LOCAL_NV) mj_freeStack(d);
}

/* ------------------------------------------------------------------ plugin callbacks */

static int dcm_nstate(const mjModel* m, int instance) {
  (void)m; (void)instance;
  return 0;  /* the currents are mjData.act: keyframes, mj_getState, rollout carry them */
}

static int dcm_init(const mjModel* m, mjData* d, int instance) {
  dcmotor c;
  memset(&c, 0, sizeof(c));
  configure(m, instance, &c);  /* mju_error on bad configuration, before any allocation */
  c.model = m;
  dcmotor* p = (dcmotor*)malloc(sizeof(dcmotor));
  if (!p) return -1;
  *p = c;
  d->plugin_data[instance] = (uintptr_t)p;
  return 0;
}

static void dcm_destroy(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void dcm_copy(mjData* dest, const mjModel* m, const mjData* src, int instance) {
  (void)m;
  dcmotor* to = (dcmotor*)dest->plugin_data[instance];
  const dcmotor* from = (const dcmotor*)src->plugin_data[instance];
  if (to && from && to != from) *to = *from;
}

static void dcm_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
  (void)m; (void)plugin_state; (void)plugin_data; (void)instance;  /* stateless */
}

static void dcm_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  const dcmotor* c = config_for(m, d, instance);
  if (capability_bit & mjPLUGIN_ACTUATOR) compute_actuator(m, d, c);
  if (capability_bit & mjPLUGIN_PASSIVE) compute_passive(m, d, c);
}

/* ------------------------------------------------------------------ registration */

/* Registration status, read by diffbot_mj.native (the constructor cannot raise,
 * and mju_warning would write MUJOCO_LOG.TXT into the working directory):
 *   0  registered
 *   1  not registered: the running MuJoCo is not the one of the headers
 *   2  not registered: another copy of this library registered the plugin first
 *      (a second, non-identical registration would be a fatal mju_error)
 *  -1  constructor did not run */
static int g_status = -1;

DCM_EXPORT int diffbot_dcmotor_version_header(void) { return mjVERSION_HEADER; }
DCM_EXPORT int diffbot_dcmotor_registered(void) { return g_status == 0; }
DCM_EXPORT int diffbot_dcmotor_status(void) { return g_status; }

/* The configuration checks as they run inside configure(), for tests (the
 * parser is fuzzed against the command line's): 0 accepted (value in *out),
 * else a num_status / 1 with the message configure() would report in msg. */
DCM_EXPORT int diffbot_dcmotor_parse_attribute(const char* key, const char* text, double* out, char* msg,
                                               size_t msglen) {
  for (int a = 0; a < A_COUNT; a++) {
    if (strcmp(key, kAttributes[a]) == 0 && number_spec(a)) {
      return (int)parse_attribute(a, text, out, msg, msglen);
    }
  }
  if (msg && msglen) snprintf(msg, msglen, "'%s' is not a numeric attribute", key);
  return -1;
}

DCM_EXPORT int diffbot_dcmotor_check_stability(double R, double L, double Rz, double timestep, int integrator,
                                               char* msg, size_t msglen) {
  return check_stability(R, L, Rz, timestep, integrator, msg, msglen);
}

DCM_EXPORT double diffbot_dcmotor_stability_limit(int integrator) { return stability_limit(integrator); }

mjPLUGIN_LIB_INIT(diffbot_dcmotor) {
  /* never freed: the library is not unloaded while MuJoCo may call it */
  if (!g_c_locale) g_c_locale = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
  if (mj_version() != mjVERSION_HEADER) {
    g_status = 1;
    return;
  }
  if (mjp_getPlugin(DCM_NAME, NULL)) {
    g_status = 2;
    return;
  }
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = DCM_NAME;
  plugin.capabilityflags = mjPLUGIN_ACTUATOR | mjPLUGIN_PASSIVE;
  plugin.nattribute = A_COUNT;
  plugin.attributes = kAttributes;
  plugin.nstate = dcm_nstate;
  plugin.init = dcm_init;
  plugin.destroy = dcm_destroy;
  plugin.copy = dcm_copy;
  plugin.reset = dcm_reset;
  plugin.compute = dcm_compute;
  plugin.actuator_act_dot = dcm_act_dot;
  mjp_registerPlugin(&plugin);
  g_status = 0;
}
