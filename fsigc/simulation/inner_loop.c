/* The co-simulation master's inner loop: the attitude sub-steps and the FMU steps of one control
 * period (fsigc.simulation.inner_loop).
 *
 * Per sub-step j = 0 .. nsub-1, the same operations in the same order as the Python path of
 * fsigc.simulation.master.Simulation.run:
 *   AttitudeController.substep(sp, q, omega) on the plant's current outputs (q, omega),
 *   u[0..3] = (thrust, tau_x, tau_y, tau_z),
 *   PlantFMU.advance(h): set the inputs, doStep at the current time, t += h, get the outputs,
 *   fail on a status above warning or a non-finite output.
 * The FMI functions are the plant library's own (the pointers PlantFMU._bind_fast_path binds),
 * with the value-reference and value buffers of that binding. Compiled with -ffp-contract=off and
 * without -ffast-math, so every double operation rounds as Python's float does.
 *
 * Return 0 = the period is done; otherwise the loop stopped at sub-step out[0]:
 * 1/2/3 = set/doStep/get returned out[1] > 1, 4 = a non-finite output, 5 = a non-finite
 * attitude command (the caller raises the Python path's error). d[0] is then the plant time
 * the Python path would report (before the step for set/doStep, after it for get/outputs).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>

typedef int (*fmi2_rw)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi2_step)(void *, double, double, int);
typedef int (*fmi3_rw)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*fmi3_step)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* d: [0] plant time (in/out), [1..4] the first sub-step's command (out), [5..31] the setpoint
 * tuple of AttitudeController.setpoint (27 values, in its order) */
enum { D_TIME = 0, D_CMD = 1, D_SP = 5, D_LEN = 32 };

typedef struct {
    void *component;
    void *set, *get, *step;
    const unsigned int *vr_in, *vr_out;
    double *u, *y, *d;
    long *out; /* [0] the sub-step it stopped at, [1] the FMI status */
    long n_in, n_out, fmi_version, nsub, iq, iw;
    double h;
} fsigc_inner_ctx;

/* for the caller's check of its copy of the layout */
long fsigc_inner_ctx_size(void) { return (long)sizeof(fsigc_inner_ctx); }
long fsigc_inner_d_len(void) { return D_LEN; }

/* AttitudeController.substep; 0 when the command is not finite */
static int substep(const double *sp, const double *q, const double *om, double *cmd)
{
    const double fx = sp[0], fy = sp[1], fz = sp[2];
    const double b1x = sp[3], b1y = sp[4], b1z = sp[5];
    const double b2x = sp[6], b2y = sp[7], b2z = sp[8];
    const double b3x = sp[9], b3y = sp[10], b3z = sp[11];
    /* sp[12..14]: a_des, for the Python path's error message */
    const double kr0 = sp[15], kr1 = sp[16], kr2 = sp[17];
    const double kw0 = sp[18], kw1 = sp[19], kw2 = sp[20];
    const double jx = sp[21], jy = sp[22], jz = sp[23];
    const double tmx = sp[24], tmax = sp[25], tmin = sp[26];
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    const double r00 = 1.0 - 2.0 * (y * y + z * z), r01 = 2.0 * (x * y + w * z);
    const double r02 = 2.0 * (x * z - w * y);
    const double r10 = 2.0 * (x * y - w * z), r11 = 1.0 - 2.0 * (x * x + z * z);
    const double r12 = 2.0 * (y * z + w * x);
    const double r20 = 2.0 * (x * z + w * y), r21 = 2.0 * (y * z - w * x);
    const double r22 = 1.0 - 2.0 * (x * x + y * y);
    const double m21 = b3x * r10 + b3y * r11 + b3z * r12;
    const double m12 = b2x * r20 + b2y * r21 + b2z * r22;
    const double m02 = b1x * r20 + b1y * r21 + b1z * r22;
    const double m20 = b3x * r00 + b3y * r01 + b3z * r02;
    const double m10 = b2x * r00 + b2y * r01 + b2z * r02;
    const double m01 = b1x * r10 + b1y * r11 + b1z * r12;
    const double ex = 0.5 * (m21 - m12), ey = 0.5 * (m02 - m20), ez = 0.5 * (m10 - m01);
    const double wx = om[0], wy = om[1], wz = om[2];
    /* Python's -kr0 * ex is (-kr0) * ex, as C's */
    double tx = -kr0 * ex - kw0 * wx + (wy * jz * wz - wz * jy * wy);
    double ty = -kr1 * ey - kw1 * wy + (wz * jx * wx - wx * jz * wz);
    double tz = -kr2 * ez - kw2 * wz + (wx * jy * wy - wy * jx * wx);
    double thrust;
    tx = tx > tmx ? tmx : (tx < -tmx ? -tmx : tx);
    ty = ty > tmx ? tmx : (ty < -tmx ? -tmx : ty);
    tz = tz > tmx ? tmx : (tz < -tmx ? -tmx : tz);
    thrust = fx * r20 + fy * r21 + fz * r22;
    thrust = thrust > tmax ? tmax : (thrust < tmin ? tmin : thrust);
    if (!isfinite(thrust + tx + ty + tz)) return 0;
    cmd[0] = thrust;
    cmd[1] = tx;
    cmd[2] = ty;
    cmd[3] = tz;
    return 1;
}

static int stop(const fsigc_inner_ctx *c, int code, long j, int status, double t)
{
    c->out[0] = j;
    c->out[1] = status;
    c->d[D_TIME] = t;
    return code;
}

int fsigc_inner_loop(const fsigc_inner_ctx *c)
{
    double *u = c->u, *y = c->y, *d = c->d;
    const double *sp = d + D_SP;
    const double h = c->h;
    const size_t n_in = (size_t)c->n_in, n_out = (size_t)c->n_out;
    const int v3 = c->fmi_version == 3;
    double t = d[D_TIME];
    bool event = false, terminate = false, early = false;
    double last = 0.0;
    long j;
    size_t i;
    int st;

    for (j = 0; j < c->nsub; j++) {
        double cmd[4];
        if (!substep(sp, y + c->iq, y + c->iw, cmd)) return stop(c, 5, j, 0, t);
        if (j == 0)
            for (i = 0; i < 4; i++) d[D_CMD + i] = cmd[i];
        for (i = 0; i < 4; i++) u[i] = cmd[i];
        st = v3 ? ((fmi3_rw)c->set)(c->component, c->vr_in, n_in, u, n_in)
                : ((fmi2_rw)c->set)(c->component, c->vr_in, n_in, u);
        if (st > 1) return stop(c, 1, j, st, t);
        /* noSetFMUStatePriorToCurrentPoint = true; FMI 3's flags are ignored, as in Python */
        st = v3 ? ((fmi3_step)c->step)(c->component, t, h, true, &event, &terminate, &early,
                                        &last)
                : ((fmi2_step)c->step)(c->component, t, h, 1);
        if (st > 1) return stop(c, 2, j, st, t);
        t += h;
        st = v3 ? ((fmi3_rw)c->get)(c->component, c->vr_out, n_out, y, n_out)
                : ((fmi2_rw)c->get)(c->component, c->vr_out, n_out, y);
        if (st > 1) return stop(c, 3, j, st, t);
        for (i = 0; i < n_out; i++)
            if (!isfinite(y[i])) return stop(c, 4, j, 0, t);
    }
    d[D_TIME] = t;
    return 0;
}
