/* The square-root Sage-Husa filter's all-groups step (fsigc.estimation.srkf_compiled).
 *
 * The same arithmetic as fsigc.estimation.srkf._full_step_function, in loops: predict,
 * joint update by the QR (LAPACK dgeqrf, passed in by the caller) of the pre-array
 * [[Sr, H A S, H S_Q], [0, A S, S_Q]], per-group d2, Sage-Husa adaptation by the QR of
 * [c Sr, eps, H_g S, S_F]. The pre-arrays are stored row-major, i.e. as their transposes in
 * Fortran order, which is what dgeqrf factors (as the numpy step does).
 *
 * Nothing of the filter is written unless the whole step succeeded and is finite:
 * return 0 = done (filter updated), 1 = a group failed the chi2 test, 2 = leave the step to
 * the numpy path (singular or non-finite factor, LAPACK error).
 */
#include <math.h>
#include <string.h>

typedef void (*fsigc_dgeqrf)(int *m, int *n, double *a, int *lda, double *tau, double *work,
                             int *lwork, int *info);

/* dims: n, p, nq, m, ng, first, adaptive, robust, bounds[0..ng] */
enum { D_N, D_P, D_NQ, D_M, D_NG, D_FIRST, D_ADAPTIVE, D_ROBUST, D_BOUNDS };

long fsigc_srkf_work_size(const long *dims)
{
    long n = dims[D_N], nq = dims[D_NQ], m = dims[D_M], ng = dims[D_NG];
    long big = m + n, wa = 2 * m + ng + ng * n;
    return big * (m + n + nq) + m * wa + big + 3 * big + 2 * n + 2 * n * n + m + m * m;
}

/* ptr: xu, S, sr_all, z, [A B], S_Q, floor, thresholds, forget, nis, work, dgeqrf;
 * forget = [b, b^k of each group before this step] (k: the group's adaptations so far) */
int fsigc_srkf_step(const long *dims, void *const *ptr)
{
    const int n = (int)dims[D_N], p = (int)dims[D_P], nq = (int)dims[D_NQ];
    const int m = (int)dims[D_M], ng = (int)dims[D_NG], first = (int)dims[D_FIRST];
    const int adaptive = (int)dims[D_ADAPTIVE], robust = (int)dims[D_ROBUST];
    const long *bounds = dims + D_BOUNDS;
    double *xu = ptr[0], *S = ptr[1], *sr = ptr[2];
    const double *z = ptr[3], *ab = ptr[4], *sq = ptr[5], *flr = ptr[6];
    const double *thr = ptr[7], *forget = ptr[8];
    double *nis = ptr[9], *w = ptr[10];
    fsigc_dgeqrf geqrf = (fsigc_dgeqrf)ptr[11];
    int big = m + n, width = m + n + nq, wa = 2 * m + ng + ng * n, np = n + p;
    int lwork = 3 * big, lwork_a = 3 * m, info = 0;
    int i, j, k;
    double *pre = w, *pa = pre + big * width, *tau = pa + m * wa, *work = tau + big;
    double *xm = work + 3 * big, *as = xm + n, *e = as + n * n, *xn = e + m;
    double *sn = xn + n, *srn = sn + n * n;

    for (i = 0; i < n; i++) { /* x- = [A B] [x; u] */
        double s = 0.0;
        for (k = 0; k < np; k++) s += ab[i * np + k] * xu[k];
        xm[i] = s;
    }
    for (i = 0; i < n; i++) /* A S (S lower triangular) */
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (k = j; k < n; k++) s += ab[i * np + k] * S[k * n + j];
            as[i * n + j] = s;
        }
    for (i = 0; i < m; i++) { /* [Sr, H A S, H S_Q] */
        double *row = pre + i * width;
        memcpy(row, sr + i * m, sizeof(double) * m);
        memcpy(row + m, as + (first + i) * n, sizeof(double) * n);
        memcpy(row + m + n, sq + (first + i) * nq, sizeof(double) * nq);
    }
    for (i = 0; i < n; i++) { /* [0, A S, S_Q] */
        double *row = pre + (m + i) * width;
        memset(row, 0, sizeof(double) * m);
        memcpy(row + m, as + i * n, sizeof(double) * n);
        memcpy(row + m + n, sq + i * nq, sizeof(double) * nq);
    }
    geqrf(&width, &big, pre, &width, tau, work, &lwork, &info);
    if (info) return 2;
    /* raw = R^T: raw[r][c] = pre[r * width + c] for c <= r */
    for (i = 0; i < m; i++) { /* S_e e = z - H x- */
        double s = z[i] - xm[first + i], d = pre[i * width + i];
        for (k = 0; k < i; k++) s -= pre[i * width + k] * e[k];
        if (d == 0.0) return 2;
        e[i] = s / d;
    }
    for (j = 0; j < ng; j++) {
        double s = 0.0;
        for (k = (int)bounds[j]; k < (int)bounds[j + 1]; k++) s += e[k] * e[k];
        if (!isfinite(s)) return 2;
        nis[j] = s;
    }
    if (robust)
        for (j = 0; j < ng; j++)
            if (nis[j] > thr[j]) return 1;
    for (i = 0; i < n; i++) { /* x+ = x- + K e; S+ */
        const double *row = pre + (m + i) * width;
        double s = 0.0;
        for (k = 0; k < m; k++) s += row[k] * e[k];
        xn[i] = xm[i] + s;
        if (!isfinite(xn[i])) return 2;
        for (j = 0; j < n; j++) sn[i * n + j] = j <= i ? row[m + j] : 0.0;
    }
    if (!isfinite(sn[n * n - 1])) return 2;
    if (adaptive) { /* [c Sr, eps, H_g S (block-diagonal), S_F], then sqrt(d) tria(.) */
        double b = forget[0];
        memset(pa, 0, sizeof(double) * m * wa);
        for (j = 0; j < ng; j++) {
            double d = (1.0 - b) / (1.0 - forget[1 + j] * b), c = sqrt((1.0 - d) / d);
            for (i = (int)bounds[j]; i < (int)bounds[j + 1]; i++) {
                double *row = pa + i * wa;
                for (k = 0; k < m; k++) row[k] = c * sr[i * m + k];
                row[m + j] = z[i] - xn[first + i];
                memcpy(row + m + ng + j * n, sn + (first + i) * n, sizeof(double) * n);
                memcpy(row + m + ng + ng * n, flr + i * m, sizeof(double) * m);
            }
        }
        geqrf(&wa, &m, pa, &wa, tau, work, &lwork_a, &info);
        if (info) return 2;
        for (j = 0; j < ng; j++) {
            double sd = sqrt((1.0 - b) / (1.0 - forget[1 + j] * b));
            for (i = (int)bounds[j]; i < (int)bounds[j + 1]; i++)
                for (k = 0; k < m; k++) {
                    double v = k <= i ? pa[i * wa + k] * sd : 0.0;
                    if (!isfinite(v)) return 2;
                    srn[i * m + k] = v;
                }
        }
        memcpy(sr, srn, sizeof(double) * m * m);
    }
    memcpy(xu, xn, sizeof(double) * n);
    memcpy(S, sn, sizeof(double) * n * n);
    return 0;
}
