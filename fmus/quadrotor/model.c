/* Quadrotor rigid-body plant with first-order actuator lag (the model only; the FMI glue is in
 * fmus/src). Equations and conventions: readme.md.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cosimulation.h"

typedef enum { KIND_NONE, KIND_INPUT, KIND_PARAMETER, KIND_OUTPUT } VariableKind;

static VariableKind kindOf(unsigned int vr) {
    if (vr >= vr_thrust_cmd && vr <= vr_a_ext_z) return KIND_INPUT;
    if (vr >= vr_mass && vr <= vr_thrust0) return KIND_PARAMETER;
    if (vr >= vr_x && vr <= vr_torque_z) return KIND_OUTPUT;
    return KIND_NONE;
}

static const char *const inputNames[N_INPUTS] = {
    "thrust_cmd", "torque_cmd_x", "torque_cmd_y", "torque_cmd_z", "a_ext_x", "a_ext_y", "a_ext_z"};

static const char *const parameterNames[vr_thrust0 - vr_mass + 1] = {
    "mass", "Jxx", "Jyy", "Jzz", "g", "drag_lin", "drag_quad", "tau_act", "thrust_min",
    "thrust_max", "torque_max", "h_max", "x0", "y0", "z0", "vx0", "vy0", "vz0", "qw0", "qx0",
    "qy0", "qz0", "wx0", "wy0", "wz0", "thrust0"};

void setStartValues(ModelData *m) {
    memset(m, 0, sizeof(*m));
    m->p.mass = 2.5;
    m->p.Jxx = 0.1;
    m->p.Jyy = 0.1;
    m->p.Jzz = 0.2;
    m->p.g = 9.81;
    m->p.drag_lin = 0.05;
    m->p.drag_quad = 0.01;
    m->p.tau_act = 0.015;
    m->p.thrust_min = 0.0;
    m->p.thrust_max = 60.0;
    m->p.torque_max = 2.0;
    m->p.h_max = 0.001;
    m->p.start[S_QW] = 1.0;
    memcpy(m->s, m->p.start, sizeof(m->s));
}

static double *parameterSlot(Parameters *p, unsigned int vr) {
    switch (vr) {
        case vr_mass: return &p->mass;
        case vr_Jxx: return &p->Jxx;
        case vr_Jyy: return &p->Jyy;
        case vr_Jzz: return &p->Jzz;
        case vr_g: return &p->g;
        case vr_drag_lin: return &p->drag_lin;
        case vr_drag_quad: return &p->drag_quad;
        case vr_tau_act: return &p->tau_act;
        case vr_thrust_min: return &p->thrust_min;
        case vr_thrust_max: return &p->thrust_max;
        case vr_torque_max: return &p->torque_max;
        case vr_h_max: return &p->h_max;
        case vr_thrust0: return &p->start[S_T];
        default: return &p->start[vr - vr_x0]; /* x0 .. wz0, in state order */
    }
}

/* ---- kinematics ---- */

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* ZYX Euler angles (yaw, pitch, roll) of a unit quaternion. */
static void eulerZYX(const double *q, double *roll, double *pitch, double *yaw) {
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    *roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    *pitch = asin(clamp(2.0 * (w * y - z * x), -1.0, 1.0));
    *yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
}

/* Saturated commands: thrust in [thrust_min, thrust_max], torques in [-torque_max, torque_max]. */
static void saturatedCommands(const ModelData *m, double cmd[4]) {
    const Parameters *p = &m->p;
    cmd[0] = clamp(m->u[U_THRUST], p->thrust_min, p->thrust_max);
    cmd[1] = clamp(m->u[U_TX], -p->torque_max, p->torque_max);
    cmd[2] = clamp(m->u[U_TY], -p->torque_max, p->torque_max);
    cmd[3] = clamp(m->u[U_TZ], -p->torque_max, p->torque_max);
}

/* Applied thrust and torques t seconds into a communication step that started with the applied
 * values act0: the exact solution act(t) = cmd + (act0 - cmd) exp(-t / tau_act) of the lag
 * d act/dt = (cmd - act) / tau_act with the saturated command cmd held over the step. With
 * tau_act = 0 there is no lag: act(t) = cmd. */
static void actuatorAt(const Parameters *p, const double cmd[4], const double act0[4], double t,
                       double act[4]) {
    const double decay = p->tau_act > 0.0 ? exp(-t / p->tau_act) : 0.0;
    int i;
    for (i = 0; i < 4; i++) act[i] = cmd[i] + (act0[i] - cmd[i]) * decay;
}

/* Time derivative of the rigid-body part of the state (s[0 .. S_T - 1]) for the applied thrust
 * and torques act at that time. */
static void derivatives(const ModelData *m, const double act[4], const double *s, double *ds) {
    const Parameters *p = &m->p;
    const double qw = s[S_QW], qx = s[S_QX], qy = s[S_QY], qz = s[S_QZ];
    const double wx = s[S_WX], wy = s[S_WY], wz = s[S_WZ];
    const double vx = s[S_VX], vy = s[S_VY], vz = s[S_VZ];
    const double T = act[0];
    const double speed = sqrt(vx * vx + vy * vy + vz * vz);
    const double drag = p->drag_lin + p->drag_quad * speed; /* c1 + c2 |v| */

    ds[S_X] = vx;
    ds[S_Y] = vy;
    ds[S_Z] = vz;

    /* m dv/dt = R(q) [0, 0, T] - m g e_z - (c1 + c2 |v|) v + m a_ext */
    ds[S_VX] = (T * 2.0 * (qx * qz + qw * qy) - drag * vx) / p->mass + m->u[U_AX];
    ds[S_VY] = (T * 2.0 * (qy * qz - qw * qx) - drag * vy) / p->mass + m->u[U_AY];
    ds[S_VZ] = (T * (1.0 - 2.0 * (qx * qx + qy * qy)) - drag * vz) / p->mass - p->g + m->u[U_AZ];

    /* dq/dt = 1/2 q (x) [0, w] */
    ds[S_QW] = -0.5 * (qx * wx + qy * wy + qz * wz);
    ds[S_QX] = 0.5 * (qw * wx + qy * wz - qz * wy);
    ds[S_QY] = 0.5 * (qw * wy + qz * wx - qx * wz);
    ds[S_QZ] = 0.5 * (qw * wz + qx * wy - qy * wx);

    /* J dw/dt = tau - w x J w, J diagonal */
    ds[S_WX] = (act[1] - (p->Jzz - p->Jyy) * wy * wz) / p->Jxx;
    ds[S_WY] = (act[2] - (p->Jxx - p->Jzz) * wz * wx) / p->Jyy;
    ds[S_WZ] = (act[3] - (p->Jyy - p->Jxx) * wx * wy) / p->Jzz;
}

static void normalizeQuaternion(double *q) {
    const double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    int i;
    for (i = 0; i < 4; i++) q[i] /= n;
}

/* One RK4 sub-step of length h of the rigid body, from t0 seconds into the communication step.
 * The stages see the exact applied thrust and torques at their times (s[S_T ..] at t0, the
 * closed form at t0 + h/2 and t0 + h); the actuator states end at their exact value. */
static void rk4Step(const ModelData *m, const double cmd[4], const double act0[4], double *s,
                    double t0, double h) {
    double k1[S_T], k2[S_T], k3[S_T], k4[S_T], tmp[S_T], actMid[4], actEnd[4];
    int i;
    actuatorAt(&m->p, cmd, act0, t0 + 0.5 * h, actMid);
    actuatorAt(&m->p, cmd, act0, t0 + h, actEnd);
    derivatives(m, &s[S_T], s, k1);
    for (i = 0; i < S_T; i++) tmp[i] = s[i] + 0.5 * h * k1[i];
    derivatives(m, actMid, tmp, k2);
    for (i = 0; i < S_T; i++) tmp[i] = s[i] + 0.5 * h * k2[i];
    derivatives(m, actMid, tmp, k3);
    for (i = 0; i < S_T; i++) tmp[i] = s[i] + h * k3[i];
    derivatives(m, actEnd, tmp, k4);
    for (i = 0; i < S_T; i++) s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    for (i = 0; i < 4; i++) s[S_T + i] = actEnd[i];
    normalizeQuaternion(&s[S_QW]);
}

Status stepModel(ModelInstance *comp, const char *function, double h) {
    ModelData *m = &comp->data;
    const double tau = m->p.tau_act;
    double cmd[4], act0[4], s[N_STATES], hu, hs, t = 0.0, rest = h;
    /* ceil(h / h_max), ignoring a relative excess of 1e-9 (so 0.01 / 0.001 gives 10) */
    double steps = ceil(h / m->p.h_max * (1.0 - 1e-9));
    bool transient = false;
    long n, k;
    int i;

    if (!(steps <= (double)MAX_SUBSTEPS_PER_STEP)) {
        logError(comp, "%s: communicationStepSize %g s needs %.0f RK4 sub-steps of h_max = %g s, "
                       "more than the limit of %ld sub-steps per step (MAX_SUBSTEPS_PER_STEP): "
                       "make steps of at most %g s", function, h, ceil(h / m->p.h_max), m->p.h_max,
                 MAX_SUBSTEPS_PER_STEP, (double)MAX_SUBSTEPS_PER_STEP * m->p.h_max);
        return Error;
    }
    n = steps < 1.0 ? 1 : (long)steps;
    hu = h / (double)n; /* the uniform sub-step */
    saturatedCommands(m, cmd);
    memcpy(s, m->s, sizeof(s));
    if (tau == 0.0) {
        for (i = 0; i < 4; i++) s[S_T + i] = cmd[i]; /* no lag: applied = saturated command */
    }
    memcpy(act0, &s[S_T], sizeof(act0));
    for (i = 0; i < 4; i++) transient = transient || act0[i] != cmd[i];
    if (transient && 0.25 * tau < hu) {
        /* a lag faster than the sub-step: resolve its transient with sub-steps of
         * tau/4 exp(t / (5 tau)), which keep RK4's local error on the decaying exponential
         * (~ (hs/tau)^5 exp(-t/tau)) at its value for tau/4, until they reach the uniform
         * sub-step, or until the transient is below rounding (exp(-40) < 1e-17); the rest
         * of the step is split into equal sub-steps of at most hu. The floor 1e-9 hu bounds
         * the number of sub-steps for a vanishing (even subnormal) tau. */
        const double hmin = 1e-9 * hu;
        hs = fmax(hmin, 0.25 * tau);
        while (hs < hu && t + hs < h && t < 40.0 * tau) {
            rk4Step(m, cmd, act0, s, t, hs);
            t += hs;
            hs = fmax(hmin, 0.25 * tau * exp(t / (5.0 * tau)));
        }
        rest = h - t;
        steps = ceil(rest / hu * (1.0 - 1e-9));
        n = steps < 1.0 ? 1 : (long)steps;
    }
    hs = rest / (double)n;
    for (k = 0; k < n; k++) rk4Step(m, cmd, act0, s, t + (double)k * hs, hs);
    for (i = 0; i < N_STATES; i++) {
        if (!isfinite(s[i])) {
            logError(comp, "%s: the state became non-finite during the step from t = %g s "
                           "(h = %g s)", function, comp->time, h);
            return Error;
        }
    }
    memcpy(m->s, s, sizeof(s));
    return OK;
}

/* ---- initialisation and variable access ---- */

/* Checks of the parameters together (a parameter may be inconsistent while being set, so these
 * run at the end of initialisation): context prefixes the message. */
static Status checkConsistency(ModelInstance *comp, const Parameters *p, const char *context) {
    const double *q = &p->start[S_QW];
    const double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (p->thrust_min > p->thrust_max) {
        logError(comp, "%sthrust_min (%g) must not exceed thrust_max (%g)", context,
                 p->thrust_min, p->thrust_max);
        return Error;
    }
    if (!(qn > 1e-9)) {
        logError(comp, "%sthe initial quaternion (qw0, qx0, qy0, qz0) must not be zero", context);
        return Error;
    }
    return OK;
}

Status initializeState(ModelInstance *comp) {
    ModelData *m = &comp->data;
    if (checkConsistency(comp, &m->p, "") != OK) return Error;
    memcpy(m->s, m->p.start, sizeof(m->s));
    normalizeQuaternion(&m->s[S_QW]);
    return OK;
}

Status getReal(ModelInstance *comp, unsigned int vr, double *value) {
    const ModelData *m = &comp->data;
    double initial[N_STATES], roll, pitch, yaw;
    const double *s = m->s;

    switch (kindOf(vr)) {
        case KIND_INPUT:
            *value = m->u[vr - vr_thrust_cmd];
            return OK;
        case KIND_PARAMETER:
            *value = *parameterSlot((Parameters *)&m->p, vr);
            return OK;
        case KIND_OUTPUT:
            break;
        default:
            logError(comp, "unknown value reference %u", vr);
            return Error;
    }
    if (comp->state == InitializationMode) {
        /* outputs follow the initial-state parameters until initialisation ends */
        const double *q = &m->p.start[S_QW];
        memcpy(initial, m->p.start, sizeof(initial));
        if (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] > 1e-18) {
            normalizeQuaternion(&initial[S_QW]);
        }
        s = initial;
    }
    switch (vr) {
        case vr_roll:
        case vr_pitch:
        case vr_yaw:
            eulerZYX(&s[S_QW], &roll, &pitch, &yaw);
            *value = vr == vr_roll ? roll : (vr == vr_pitch ? pitch : yaw);
            return OK;
        default:
            break;
    }
    if (vr <= vr_qz) *value = s[vr - vr_x];   /* x .. qz, in state order */
    else *value = s[S_WX + (vr - vr_wx)];     /* wx .. torque_z, in state order */
    return OK;
}

/* Range checks on a single parameter; NULL if value is acceptable, else what it must be. */
static const char *parameterRangeError(unsigned int vr, double value) {
    switch (vr) {
        case vr_mass:
        case vr_Jxx:
        case vr_Jyy:
        case vr_Jzz:
        case vr_h_max:
            return value > 0.0 ? NULL : "must be positive";
        case vr_g:
        case vr_drag_lin:
        case vr_drag_quad:
        case vr_tau_act:
        case vr_torque_max:
            return value >= 0.0 ? NULL : "must not be negative";
        default:
            return NULL;
    }
}

Status setReal(ModelInstance *comp, unsigned int vr, double value) {
    ModelData *m = &comp->data;
    const char *rangeError;

    switch (kindOf(vr)) {
        case KIND_INPUT:
            if (!isfinite(value)) {
                logError(comp, "input %s must be finite, got %g", inputNames[vr - vr_thrust_cmd],
                         value);
                return Error;
            }
            m->u[vr - vr_thrust_cmd] = value;
            return OK;
        case KIND_PARAMETER:
            if (!(comp->state & (Instantiated | InitializationMode))) {
                logError(comp, "parameter %s is fixed and cannot be set in state %s",
                         parameterNames[vr - vr_mass], stateName(comp->state));
                return Error;
            }
            if (!isfinite(value)) {
                logError(comp, "parameter %s must be finite, got %g", parameterNames[vr - vr_mass],
                         value);
                return Error;
            }
            rangeError = parameterRangeError(vr, value);
            if (rangeError) {
                logError(comp, "parameter %s %s, got %g", parameterNames[vr - vr_mass], rangeError,
                         value);
                return Error;
            }
            *parameterSlot(&m->p, vr) = value;
            return OK;
        case KIND_OUTPUT:
            logError(comp, "variable with value reference %u is an output and cannot be set", vr);
            return Error;
        default:
            logError(comp, "unknown value reference %u", vr);
            return Error;
    }
}

static const char *const stateNames[N_STATES] = {
    "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz", "thrust",
    "torque_x", "torque_y", "torque_z"};

Status checkRestoredData(ModelInstance *comp, const ModelData *m, bool initialized,
                         const char *function) {
    char context[64];
    const double *q = &m->s[S_QW];
    unsigned int vr;
    int i;

    for (vr = vr_mass; vr <= vr_thrust0; vr++) {
        const double value = *parameterSlot((Parameters *)&m->p, vr);
        const char *rangeError =
            isfinite(value) ? parameterRangeError(vr, value) : "must be finite";
        if (rangeError) {
            logError(comp, "%s: restored parameter %s %s, got %g", function,
                     parameterNames[vr - vr_mass], rangeError, value);
            return Error;
        }
    }
    for (i = 0; i < N_INPUTS; i++) {
        if (!isfinite(m->u[i])) {
            logError(comp, "%s: restored input %s must be finite, got %g", function,
                     inputNames[i], m->u[i]);
            return Error;
        }
    }
    if (!initialized) return OK; /* parameters may still be inconsistent while being set */
    snprintf(context, sizeof(context), "%s: restored ", function);
    if (checkConsistency(comp, &m->p, context) != OK) return Error;
    for (i = 0; i < N_STATES; i++) {
        if (!isfinite(m->s[i])) {
            logError(comp, "%s: restored state %s must be finite, got %g", function,
                     stateNames[i], m->s[i]);
            return Error;
        }
    }
    if (!(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] > 1e-18)) {
        logError(comp, "%s: restored quaternion (qw, qx, qy, qz) must not be zero", function);
        return Error;
    }
    return OK;
}
