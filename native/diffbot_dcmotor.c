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
 * Configuration attributes (all strings of numbers, SI units):
 *   R, L, K, U0   > 0   winding resistance [ohm], inductance [H],
 *                       torque = back-EMF constant [N m/A], supply voltage [V]
 *   R_z          >= 0   supply internal resistance [ohm] (0: no coupling)
 *   site                name of the site at B (omit, with k_v and k_omega, for
 *                       no drag)
 *   k_v, k_omega >= 0   drag coefficients [kg/s], [N m s/rad]
 *
 * The instance must be referenced by exactly two actuators, each with
 * actdim="1", dyntype "none" (the plugin owns the activation dynamics), one
 * control and one force output on a joint transmission. Anything else fails
 * when the model is compiled or an mjData is made (mju_error with the reason;
 * the Python bindings raise it as an exception).
 *
 * The library refuses to register into a MuJoCo whose version differs from
 * the headers it was compiled against (the mjModel/mjData layout changes);
 * diffbot_dcmotor_status() tells why it did not register.
 */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define DCM_NAME "diffbot.dcmotor"
#define DCM_EXPORT __attribute__((visibility("default")))

enum { A_R, A_L, A_K, A_RZ, A_U0, A_SITE, A_KV, A_KW, A_COUNT };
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
} dcmotor;

/* ------------------------------------------------------------------ config */

static const char* instance_name(const mjModel* m, int instance) {
  const char* name = m->names + m->name_pluginadr[instance];
  return name[0] ? name : "(unnamed)";
}

static int is_blank(const char* s) {
  if (!s) return 1;
  while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r') s++;
  return *s == '\0';
}

/* Parse attribute `a`; required: error if missing. Returns 1 if present. */
static int read_number(const mjModel* m, int instance, int a, int required, int positive,
                       mjtNum* out) {
  const char* key = kAttributes[a];
  const char* text = mj_getPluginConfig(m, instance, key);
  if (is_blank(text)) {
    if (required) {
      mju_error(DCM_NAME " instance '%s': missing config attribute '%s' "
                "(required: R, L, K, R_z, U0)", instance_name(m, instance), key);
    }
    return 0;
  }
  char* end = NULL;
  double v = strtod(text, &end);
  if (end == text || !is_blank(end) || !isfinite(v)) {
    mju_error(DCM_NAME " instance '%s': config attribute %s = '%s' is not a finite number",
              instance_name(m, instance), key, text);
  }
  if (positive ? !(v > 0) : !(v >= 0)) {
    mju_error(DCM_NAME " instance '%s': config attribute %s = %g must be %s",
              instance_name(m, instance), key, v, positive ? "> 0" : ">= 0");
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

/* Validate the model and fill `c`; every failure is an mju_error (no return). */
static void configure(const mjModel* m, int instance, dcmotor* c) {
  const char* iname = instance_name(m, instance);
  read_number(m, instance, A_R, 1, 1, &c->R);
  read_number(m, instance, A_L, 1, 1, &c->L);
  read_number(m, instance, A_K, 1, 1, &c->K);
  read_number(m, instance, A_RZ, 1, 0, &c->Rz);
  read_number(m, instance, A_U0, 1, 1, &c->U0);

  /* drag: site, k_v, k_omega all given or none */
  const char* site = mj_getPluginConfig(m, instance, kAttributes[A_SITE]);
  int has_kv = read_number(m, instance, A_KV, 0, 0, &c->kv);
  int has_kw = read_number(m, instance, A_KW, 0, 0, &c->kw);
  int has_site = !is_blank(site);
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
  for (int i = 0; i < m->nu; i++) {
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
    const char* aname = m->names + m->name_actuatoradr[i];
    if (!aname[0]) aname = "(unnamed)";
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
    c->actadr[k] = m->actuator_actadr[i];
    c->ctrladr[k] = m->actuator_ctrladr[i];
    c->outadr[k] = m->actuator_outadr[i];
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
 * (R_z, U0, ... may differ) is then re-read from that model, once per switch. */
static const dcmotor* config_for(const mjModel* m, mjData* d, int instance) {
  dcmotor* c = (dcmotor*)d->plugin_data[instance];
  if (c->model != m) {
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

/* Registration status, read by diffbot_mj._plugin (the constructor cannot raise,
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

mjPLUGIN_LIB_INIT(diffbot_dcmotor) {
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
