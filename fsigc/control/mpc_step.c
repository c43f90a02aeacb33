/* The IGC-MPC's step around its compiled cost kernel, in one call (see mpc_step.py).
 *
 * From the checked observation vector w = [p, v, pending (flat), d] and the stage buffer's
 * rows it computes what the Python step does with numpy between the observation and the
 * command when the QP's constraints are inactive: the delay prediction x = M w, the initial
 * FS error e0, the feed-forward of the stages less the disturbance, the kernel's inputs, the
 * kernel itself (CasADi-generated, called through its entry point), the unconstrained optimum
 * by LAPACK's dposv (scipy's pointer), its check against every stage's force polytope and the
 * command a_des = aff_0 + R_0 u_0. Anything else is reported by the return code and left to
 * the Python step (DAQP, the numpy path and their named errors).
 *
 * Return codes: 0 feasible optimum (z, a_des written); 1 the optimum violates a force row;
 * 2 H not positive definite or the optimum not finite; 3 the kernel's features leave the
 * box or its outputs are not finite (the NN kernel's numpy path); -1 the kernel failed.
 */
#include <math.h>
#include <time.h>

typedef int (*fsigc_kernel_t)(const double **arg, double **res, long long *iw, double *w,
                              int mem);
typedef void (*fsigc_dposv_t)(char *uplo, int *n, int *nrhs, double *a, int *lda, double *b,
                              int *ldb, int *info);

/* integer configuration, bound once (mpc_step.py writes it in this order) */
enum {
    C_NW,      /* entries of w (6 + 3 n_pending + 3) */
    C_NP,      /* prediction horizon */
    C_NC,      /* control horizon (moves) */
    C_NF,      /* facets of the force polytope */
    C_WIDTH,   /* entries of a stage-buffer row */
    C_COL_R,   /* first column of the frame R (row-major) in a row */
    C_COL_AFF, /* first column of the feed-forward */
    C_COL_V,   /* first column of the reference velocity */
    C_COL_GEO, /* first column of (kappa, tau, speed) */
    C_OFF_R0,  /* kernel input offsets, -1 when the kernel does not take the quantity */
    C_OFF_R1,
    C_OFF_E0,
    C_OFF_AFF0,
    C_OFF_V,
    C_OFF_VREF,
    C_OFF_APREV,
    C_OFF_GEO,
    C_NBOX,   /* features checked against [lo, hi]; 0 for none */
    C_NEXTRA, /* entries of an extra output whose finiteness is checked with f; 0 for none */
    C_RESID,  /* 1: the extra output is the correction's velocity rows (3 x 7 row-major) and
                 the observer's residual acceleration is wanted (out[19:22]) */
    C_N
};

/* pointer table, bound once (the Python side keeps every array alive) */
enum {
    P_W,      /* w (C_NW) */
    P_M,      /* predictor M, 6 x C_NW row-major */
    P_DATA,   /* stage buffer, rows of C_WIDTH */
    P_APREV,  /* previous command (3) */
    P_KIN,    /* kernel input vector */
    P_H,      /* kernel output H (n_u x n_u, symmetric) */
    P_F,      /* kernel output f (n_u) */
    P_FEATS,  /* kernel output: features (C_NBOX) */
    P_LO,     /* box (C_NBOX each) */
    P_HI,
    P_EXTRA,  /* extra kernel output (C_NEXTRA) */
    P_FT,     /* force polytope F, C_NF x 3 row-major */
    P_HG,     /* its bounds less gravity (C_NF) */
    P_STAGE,  /* stage -> move, C_NP doubles holding integers */
    P_WORK,   /* n_u x n_u scratch for the factor */
    P_Z,      /* out: optimum (n_u) */
    P_OUT,    /* out: x (6), e0 (6), aff_0 (3), a_des (3), solve seconds (1), residual (3) */
    P_KARG,   /* the kernel's arg, res, iw, w */
    P_KRES,
    P_KIW,
    P_KW,
    P_PAR,    /* doubles: dt */
    P_N
};

static double fsigc_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int fsigc_mpc_step(void *const *ptr, const int *cfg, long first_row, int has_d,
                   fsigc_kernel_t kernel, fsigc_dposv_t dposv)
{
    const int nw = cfg[C_NW], np = cfg[C_NP], nc = cfg[C_NC], nf = cfg[C_NF];
    const int width = cfg[C_WIDTH], cr = cfg[C_COL_R], ca = cfg[C_COL_AFF];
    const double *w = (const double *)ptr[P_W];
    const double *M = (const double *)ptr[P_M];
    const double *row0 = (const double *)ptr[P_DATA] + first_row * (long)width;
    const double *row1 = row0 + width;
    const double *a_prev = (const double *)ptr[P_APREV];
    double *kin = (double *)ptr[P_KIN];
    double *out = (double *)ptr[P_OUT];
    double *x = out, *e0 = out + 6, *aff0 = out + 12, *a_des = out + 15;
    const double *d = w + nw - 3;
    int i, j, k, a;

    /* x = M w (the predictor over the pending commands; d sits in w's last three) */
    for (i = 0; i < 6; ++i) {
        double s = 0.0;
        for (j = 0; j < nw; ++j) s += M[i * nw + j] * w[j];
        x[i] = s;
    }
    /* e0 = [R0' (p - p_ref); R0' (v - v_ref)] */
    for (a = 0; a < 2; ++a)
        for (j = 0; j < 3; ++j) {
            double s = 0.0;
            for (i = 0; i < 3; ++i) s += (x[3 * a + i] - row0[3 * a + i]) * row0[cr + 3 * i + j];
            e0[3 * a + j] = s;
        }
    for (i = 0; i < 3; ++i) aff0[i] = row0[ca + i] - (has_d ? d[i] : 0.0);

    if (cfg[C_OFF_R0] >= 0)
        for (i = 0; i < 9; ++i) kin[cfg[C_OFF_R0] + i] = row0[cr + i];
    if (cfg[C_OFF_R1] >= 0)
        for (i = 0; i < 9; ++i) kin[cfg[C_OFF_R1] + i] = row1[cr + i];
    if (cfg[C_OFF_E0] >= 0)
        for (i = 0; i < 6; ++i) kin[cfg[C_OFF_E0] + i] = e0[i];
    if (cfg[C_OFF_AFF0] >= 0)
        for (i = 0; i < 3; ++i) kin[cfg[C_OFF_AFF0] + i] = aff0[i];
    if (cfg[C_OFF_V] >= 0)
        for (i = 0; i < 3; ++i) kin[cfg[C_OFF_V] + i] = x[3 + i];
    if (cfg[C_OFF_VREF] >= 0)
        for (i = 0; i < 3; ++i) kin[cfg[C_OFF_VREF] + i] = row0[cfg[C_COL_V] + i];
    if (cfg[C_OFF_APREV] >= 0) {
        /* before the first command the previous one reads zero: the first stage's
           feed-forward stands in (the Python kernel's rule) */
        const int none = a_prev[0] == 0.0 && a_prev[1] == 0.0 && a_prev[2] == 0.0;
        for (i = 0; i < 3; ++i) kin[cfg[C_OFF_APREV] + i] = none ? aff0[i] : a_prev[i];
    }
    if (cfg[C_OFF_GEO] >= 0)
        for (i = 0; i < 3; ++i) kin[cfg[C_OFF_GEO] + i] = row0[cfg[C_COL_GEO] + i];

    if (kernel((const double **)ptr[P_KARG], (double **)ptr[P_KRES], (long long *)ptr[P_KIW],
               (double *)ptr[P_KW], 0))
        return -1;

    const int nu = 3 * nc;
    const double *H = (const double *)ptr[P_H];
    const double *f = (const double *)ptr[P_F];
    if (cfg[C_NBOX] > 0) {
        const double *feats = (const double *)ptr[P_FEATS];
        const double *lo = (const double *)ptr[P_LO], *hi = (const double *)ptr[P_HI];
        for (i = 0; i < cfg[C_NBOX]; ++i)
            if (!(feats[i] >= lo[i] && feats[i] <= hi[i])) return 3;
        double s = 0.0;
        const double *extra = (const double *)ptr[P_EXTRA];
        for (i = 0; i < nu; ++i) s += f[i];
        for (i = 0; i < cfg[C_NEXTRA]; ++i) s += extra[i];
        if (!isfinite(s)) return 3;
    }

    const double t0 = fsigc_now();
    double *work = (double *)ptr[P_WORK];
    double *z = (double *)ptr[P_Z];
    for (i = 0; i < nu * nu; ++i) work[i] = H[i];
    for (i = 0; i < nu; ++i) z[i] = f[i];
    char uplo = 'L';
    int n = nu, nrhs = 1, info = 0;
    dposv(&uplo, &n, &nrhs, work, &n, z, &n, &info);
    if (info != 0) return 2;
    double zz = 0.0;
    for (i = 0; i < nu; ++i) {
        z[i] = -z[i];
        zz += z[i] * z[i];
    }
    if (!isfinite(zz)) return 2;

    /* every stage: F (aff_i + R_i u_i) <= h - g F e_z, no tolerance (as DAQP would see it) */
    const double *F = (const double *)ptr[P_FT];
    const double *hg = (const double *)ptr[P_HG];
    const double *stage = (const double *)ptr[P_STAGE];
    for (i = 0; i < np; ++i) {
        const double *row = row0 + (long)i * width;
        const double *u = z + 3 * (int)stage[i];
        double force[3];
        for (a = 0; a < 3; ++a) {
            const double *R = row + cr + 3 * a;
            force[a] = (R[0] * u[0] + R[1] * u[1] + R[2] * u[2]) + (row[ca + a] - (has_d ? d[a] : 0.0));
        }
        for (k = 0; k < nf; ++k) {
            const double *Fk = F + 3 * k;
            if (!(Fk[0] * force[0] + Fk[1] * force[1] + Fk[2] * force[2] <= hg[k])) return 1;
        }
    }
    for (a = 0; a < 3; ++a) {
        const double *R = row0 + cr + 3 * a;
        a_des[a] = aff0[a] + (R[0] * z[0] + R[1] * z[1] + R[2] * z[2]);
    }
    out[18] = fsigc_now() - t0;

    if (cfg[C_RESID]) {
        /* the correction's extra acceleration over the coming period at the measured
           velocity and the command applied now: R_1 rows [R0'(v - v_ref); R0'(a - aff0); 1] / dt
           (IGCMPCController._correction_acceleration) */
        const double *rows = (const double *)ptr[P_EXTRA];
        const double dt = ((const double *)ptr[P_PAR])[0];
        const double *vm = w + 3, *applied = w + 6;
        double zv[7], r[3];
        for (j = 0; j < 3; ++j) {
            double s1 = 0.0, s2 = 0.0;
            for (i = 0; i < 3; ++i) {
                const double Rij = row0[cr + 3 * i + j];
                s1 += (vm[i] - row0[cfg[C_COL_V] + i]) * Rij;
                s2 += (applied[i] - aff0[i]) * Rij;
            }
            zv[j] = s1;
            zv[3 + j] = s2;
        }
        zv[6] = 1.0;
        for (a = 0; a < 3; ++a) {
            double s = 0.0;
            for (j = 0; j < 7; ++j) s += rows[7 * a + j] * zv[j];
            r[a] = s;
        }
        for (a = 0; a < 3; ++a) {
            const double *R1 = row1 + cr + 3 * a;
            out[19 + a] = (R1[0] * r[0] + R1[1] * r[1] + R1[2] * r[2]) / dt;
        }
    }
    return 0;
}
