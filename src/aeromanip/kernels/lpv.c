/* The controllers' per-step LPV model evaluations (loaded by aeromanip/modelling/lpv_kernel.py, whose
   NumPy path through aeromanip.modelling.lpv is the reference). Equation numbers are those of the paper
   the controllers implement: the attitude LPV form (24)-(25) along the horizon and the arm's (41).
   Row-major doubles. */
#include <math.h>
#include <string.h>

#define MAXN 16

/* inv = a^-1 (n x n) by Gauss-Jordan elimination with partial pivoting; -1 if a is singular. */
static int invert(int n, const double *a, double *inv)
{
    double w[MAXN * MAXN];
    memcpy(w, a, sizeof(double) * n * n);
    for (int i = 0; i < n * n; i++) inv[i] = 0.0;
    for (int i = 0; i < n; i++) inv[i * n + i] = 1.0;
    for (int c = 0; c < n; c++) {
        int p = c;
        double best = fabs(w[c * n + c]);
        for (int r = c + 1; r < n; r++)
            if (fabs(w[r * n + c]) > best) { best = fabs(w[r * n + c]); p = r; }
        if (!(best > 0.0) || !isfinite(best)) return -1;
        if (p != c)
            for (int k = 0; k < n; k++) {
                double t = w[c * n + k]; w[c * n + k] = w[p * n + k]; w[p * n + k] = t;
                t = inv[c * n + k]; inv[c * n + k] = inv[p * n + k]; inv[p * n + k] = t;
            }
        const double d = 1.0 / w[c * n + c];
        for (int k = 0; k < n; k++) { w[c * n + k] *= d; inv[c * n + k] *= d; }
        for (int r = 0; r < n; r++) {
            if (r == c) continue;
            const double f = w[r * n + c];
            if (f == 0.0) continue;
            for (int k = 0; k < n; k++) {
                w[r * n + k] -= f * w[c * n + k];
                inv[r * n + k] -= f * inv[c * n + k];
            }
        }
    }
    return 0;
}

static void matmul3(const double *a, const double *b, double *out)
{
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += a[r * 3 + k] * b[k * 3 + c];
            out[r * 3 + c] = s;
        }
}

/* Eqs. (24)-(25) along a horizon. terms: M_d, M_c, M_s, M_l (4 x 9) of the reaction; uav: the UAV's own
   M_c, M_s (2 x 9); inertia (3); omegas (N, 3) = w~(i) -> the first 3 rows of A (N, nx, nx) and
   B (N, nx, 3): A[:3, :3] = I + dt P1(w~(i)), B[:3] = (1 - c) dt P2 and, for nx = 6 (the rotor-lag
   state), A[:3, 3:] = c dt P2; the other rows are left alone. theta (18) = [P1(w~(0)), P2].
   P1(w) = Pc diag(q, r, p) + Ps diag(p, q, r) + Pl with P2 = (I_t - M_d)^-1, Pc = P2 (uav M_c + M_c),
   Ps = P2 (uav M_s + M_s), Pl = P2 M_l. */
int attitude_horizon(int N, int nx, double dt, double c_lag, const double *terms, const double *uav,
                     const double *inertia, const double *omegas, double *A, double *B, double *theta)
{
    double m[9], P2[9], Cc[9], Cs[9], Pc[9], Ps[9], Pl[9];
    for (int i = 0; i < 9; i++) m[i] = -terms[i];
    for (int i = 0; i < 3; i++) m[i * 3 + i] += inertia[i];
    if (invert(3, m, P2)) return -1;
    for (int i = 0; i < 9; i++) { Cc[i] = uav[i] + terms[9 + i]; Cs[i] = uav[9 + i] + terms[18 + i]; }
    matmul3(P2, Cc, Pc);
    matmul3(P2, Cs, Ps);
    matmul3(P2, terms + 27, Pl);
    for (int i = 0; i < N; i++) {
        const double *w = omegas + 3 * i;
        const double qrp[3] = {w[1], w[2], w[0]};
        double *Ai = A + nx * nx * i, *Bi = B + nx * 3 * i;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                const int k = r * 3 + c;
                const double p1 = Pc[k] * qrp[c] + Ps[k] * w[c] + Pl[k], b = dt * P2[k];
                Ai[r * nx + c] = (r == c ? 1.0 : 0.0) + dt * p1;
                if (nx == 6) {
                    Ai[r * nx + 3 + c] = c_lag * b;
                    Bi[k] = (1.0 - c_lag) * b;
                } else {
                    Bi[k] = b;
                }
                if (i == 0) theta[k] = p1;
            }
    }
    for (int k = 0; k < 9; k++) theta[9 + k] = P2[k];
    return 0;
}

/* Eq. (41) with the row scales s_q (q rows: dt^2 symplectic, 0 explicit Euler) and dt (q-dot rows).
   M, C, Q (n, n) -> A (2n, 2n) = [[I, dt I], [0, I]] + [s_q; dt] x [P2 | P1], B (2n, n) = [s_q; dt] x P3,
   phi (3 n^2) = [P2, P1, P3], with P3 = M^-1, P2 = -P3 Q, P1 = -P3 C. */
int arm_lpv(int n, double dt, double s_q, const double *M, const double *C, const double *Q, double *A,
            double *B, double *phi)
{
    double P3[MAXN * MAXN];
    if (n > MAXN || invert(n, M, P3)) return -1;
    const int n2 = 2 * n;
    for (int r = 0; r < n; r++)
        for (int c = 0; c < n; c++) {
            double p2 = 0.0, p1 = 0.0;
            for (int k = 0; k < n; k++) {
                p2 -= P3[r * n + k] * Q[k * n + c];
                p1 -= P3[r * n + k] * C[k * n + c];
            }
            const double eye = r == c ? 1.0 : 0.0, p3 = P3[r * n + c];
            A[r * n2 + c] = eye + s_q * p2;
            A[r * n2 + n + c] = dt * eye + s_q * p1;
            A[(n + r) * n2 + c] = dt * p2;
            A[(n + r) * n2 + n + c] = eye + dt * p1;
            B[r * n + c] = s_q * p3;
            B[(n + r) * n + c] = dt * p3;
            phi[r * n + c] = p2;
            phi[n * n + r * n + c] = p1;
            phi[2 * n * n + r * n + c] = p3;
        }
    return 0;
}
