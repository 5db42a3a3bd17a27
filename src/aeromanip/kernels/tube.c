/* The per-step arithmetic of the tube LPV-MPC (loaded by aeromanip/controllers/tube/kernel.py, whose
   NumPy path is the reference). Equation numbers are those of the paper the controller implements:
   nominal prediction (31), disturbance bound W(i|k) (34), reachable tube (35), tightening (36)-(37),
   condensed QP (38). Every array is row-major double. N: horizon, n: states, m: inputs. */
#include <math.h>
#include <stdint.h>
#include <string.h>

/* Prediction (31) stacked, x~(1..N) = Phi x + Gam U, and the tube (35): R(0) = {0},
   R(i+1) = A_K(i) R(i) + W(i) as zonotope generators, A_K(i) = A(i) + B(i) K; its margins for (36):
   hull(i) = half-widths of the interval hull of R(i), u_margin(i) = support of K R(i) per input axis.
   A (N,n,n), B (N,n,m), K (m,n), W (N,n) -> Phi (N n, n), Gam (N n, N m), AK (N,n,n),
   G (N+1, n, N n), u_margin (N, m), hull (N+1, n). Gam's blocks above the diagonal are not written. */
void tube_predict(int N, int n, int m, const double *A, const double *B, const double *K,
                  const double *W, double *Phi, double *Gam, double *AK, double *G,
                  double *u_margin, double *hull)
{
    const int Nn = N * n, Nm = N * m;
    for (int r = 0; r < n * n; r++) Phi[r] = A[r];
    for (int i = 1; i < N; i++) {
        const double *Ai = A + i * n * n, *Pp = Phi + (i - 1) * n * n;
        double *Pi = Phi + i * n * n;
        for (int r = 0; r < n; r++)
            for (int c = 0; c < n; c++) {
                double s = 0.0;
                for (int k = 0; k < n; k++) s += Ai[r * n + k] * Pp[k * n + c];
                Pi[r * n + c] = s;
            }
    }
    for (int i = 0; i < N; i++) {
        const double *Ai = A + i * n * n, *Bi = B + i * n * m;
        double *Gi = Gam + i * n * Nm;
        if (i > 0) {
            const double *Gp = Gam + (i - 1) * n * Nm;
            for (int r = 0; r < n; r++)
                for (int c = 0; c < i * m; c++) {
                    double s = 0.0;
                    for (int k = 0; k < n; k++) s += Ai[r * n + k] * Gp[k * Nm + c];
                    Gi[r * Nm + c] = s;
                }
        }
        for (int r = 0; r < n; r++)
            for (int c = 0; c < m; c++) Gi[r * Nm + i * m + c] = Bi[r * m + c];
        double *AKi = AK + i * n * n;
        for (int r = 0; r < n; r++)
            for (int c = 0; c < n; c++) {
                double s = Ai[r * n + c];
                for (int j = 0; j < m; j++) s += Bi[r * m + j] * K[j * n + c];
                AKi[r * n + c] = s;
            }
    }
    memset(G, 0, sizeof(double) * (size_t)((N + 1) * n * Nn));
    for (int i = 0; i < N; i++) {
        const double *Gc = G + i * n * Nn, *AKi = AK + i * n * n;
        double *Gn = G + (i + 1) * n * Nn;
        const int a = i * n;
        if (i > 0)
            for (int r = 0; r < n; r++)
                for (int c = 0; c < a; c++) {
                    double s = 0.0;
                    for (int k = 0; k < n; k++) s += AKi[r * n + k] * Gc[k * Nn + c];
                    Gn[r * Nn + c] = s;
                }
        for (int r = 0; r < n; r++) Gn[r * Nn + a + r] = W[i * n + r];
    }
    for (int i = 0; i <= N; i++) {
        const double *Gi = G + i * n * Nn;
        const int cols = i * n; /* R(i) has i n generators; the rest of G(i) is zero */
        for (int r = 0; r < n; r++) {
            double s = 0.0;
            for (int c = 0; c < cols; c++) s += fabs(Gi[r * Nn + c]);
            hull[i * n + r] = s;
        }
        if (i == N) break;
        for (int j = 0; j < m; j++) {
            double s = 0.0;
            for (int c = 0; c < cols; c++) {
                double kg = 0.0;
                for (int k = 0; k < n; k++) kg += K[j * n + k] * Gi[k * Nn + c];
                s += fabs(kg);
            }
            u_margin[i * m + j] = s;
        }
    }
}

/* The box W(i|k) of (34), i = 0..N-1 (TubeLPVMPC's disturbance bounds): the bound z of |x|, |u| along the
   previous plan shifted by one step (x: |x~(i+1|k-1)| + hull(i+1); u: |u~(i+1|k-1)| (the last repeated)
   + |K| hull(i+1)), clipped to [lo, hi]; then W(i) = (i+1) (z[idx] w_gain) + w_offset.
   prev_x, prev_hull (N+1, n); prev_u (N, m); absK (m, n) = |K|; lo, hi (n+m); idx (np_) indices into z;
   w_gain (np_, n); w_offset (n) -> z (N, n+m), W (N, n). */
void tube_disturbance(int N, int n, int m, int np_, const double *prev_x, const double *prev_hull,
                      const double *prev_u, const double *absK, const double *lo, const double *hi,
                      const int64_t *idx, const double *w_gain, const double *w_offset, double *z,
                      double *W)
{
    const int nm = n + m;
    for (int i = 0; i < N; i++) {
        const double *h = prev_hull + (i + 1) * n, *x = prev_x + (i + 1) * n;
        const double *u = prev_u + (i + 1 < N ? i + 1 : N - 1) * m;
        double *zi = z + i * nm, *Wi = W + i * n;
        for (int r = 0; r < n; r++) zi[r] = fabs(x[r]) + h[r];
        for (int j = 0; j < m; j++) {
            double s = 0.0;
            for (int r = 0; r < n; r++) s += h[r] * absK[j * n + r];
            zi[n + j] = fabs(u[j]) + s;
        }
        for (int c = 0; c < nm; c++) {
            double v = zi[c] > lo[c] ? zi[c] : lo[c];
            zi[c] = v < hi[c] ? v : hi[c];
        }
        for (int r = 0; r < n; r++) Wi[r] = 0.0;
        for (int p = 0; p < np_; p++) {
            const double zp = zi[idx[p]];
            for (int r = 0; r < n; r++) Wi[r] += zp * w_gain[p * n + r];
        }
        for (int r = 0; r < n; r++) Wi[r] = (i + 1) * Wi[r] + w_offset[r];
    }
}

/* Bounds of the tightened QP, (36)-(37) with the terminal row x~(N) handled by the caller, after tube_predict and tube_qp: returns bit 0 = clamped (a
   margin exceeds its limit: u_margin > 0.45 (u_hi - u_lo), or hull(1..N) > x_lim; then no tightening),
   bit 1 = empty (a lower bound above its upper bound).
   u_lo, u_hi (m); x_max, x_lim (n); u_margin (N, m); hull (N+1, n); freev (N n)
   -> lb, ub (N m) input bounds; bl, bu ((N-1) n) bounds of the state rows x~(1..N-1). */
int tube_bounds(int N, int n, int m, int tube, const double *u_lo, const double *u_hi,
                const double *x_max, const double *x_lim, const double *u_margin, const double *hull,
                const double *freev, double *lb, double *ub, double *bl, double *bu)
{
    int clamped = 0, empty = 0;
    if (tube) {
        for (int i = 0; i < N && !clamped; i++)
            for (int j = 0; j < m; j++)
                if (u_margin[i * m + j] > 0.45 * (u_hi[j] - u_lo[j])) { clamped = 1; break; }
        for (int k = n; k < (N + 1) * n && !clamped; k++)
            if (hull[k] > x_lim[k % n]) clamped = 1;
    }
    const int use = tube && !clamped;
    for (int i = 0; i < N; i++)
        for (int j = 0; j < m; j++) {
            const double d = use ? u_margin[i * m + j] : 0.0;
            lb[i * m + j] = u_lo[j] + d;
            ub[i * m + j] = u_hi[j] - d;
            if (lb[i * m + j] > ub[i * m + j]) empty = 1;
        }
    for (int k = 0; k < (N - 1) * n; k++) {
        const double xm = x_max[k % n] - (use ? hull[n + k] : 0.0);
        bu[k] = xm - freev[k];
        bl[k] = -xm - freev[k];
        if (bl[k] > bu[k]) empty = 1;
    }
    return clamped | (empty << 1);
}

/* The nominal plan (31) of the solution U (N m): X (N+1, n) = [x; Phi x + Gam U]. With check: whether the
   plan and its tube leave the bounds z (N, n+m) that W assumed (|x~(i)| + hull(i), |u~(i)| + |K| hull(i),
   i = 0..N-1, against z + 1e-9); returns 1 if so. */
int tube_nominal(int N, int n, int m, int check, const double *x, const double *freev,
                 const double *Gam, const double *U, const double *hull, const double *absK,
                 const double *z, double *X)
{
    const int Nm = N * m, nm = n + m;
    for (int r = 0; r < n; r++) X[r] = x[r];
    for (int k = 0; k < N * n; k++) {
        double s = freev[k];
        for (int c = 0; c < Nm; c++) s += Gam[k * Nm + c] * U[c];
        X[n + k] = s;
    }
    if (!check) return 0;
    for (int i = 0; i < N; i++) {
        const double *h = hull + i * n, *zi = z + i * nm;
        for (int r = 0; r < n; r++)
            if (fabs(X[i * n + r]) + h[r] > zi[r] + 1e-9) return 1;
        for (int j = 0; j < m; j++) {
            double s = fabs(U[i * m + j]);
            for (int r = 0; r < n; r++) s += h[r] * absK[j * n + r];
            if (s > zi[n + j] + 1e-9) return 1;
        }
    }
    return 0;
}

/* Condensed QP data of (38): H = 2 (Gam' Qb Gam + Rb), f = 2 Gam' Qb (Phi x - r), Qb = blkdiag(Q..Q, P),
   Rb = blkdiag(R..R). Phi, Gam as above; Q, P (n,n); R (m,m); x, x_ref (n) -> free = Phi x (N n),
   H (N m, N m), f (N m).
   QG (N n, N m) is work space. */
void tube_qp(int N, int n, int m, const double *Phi, const double *Gam, const double *Q,
             const double *P, const double *R, const double *x, const double *x_ref, double *freev,
             double *QG, double *E, double *H, double *f)
{
    const int Nn = N * n, Nm = N * m;
    for (int r = 0; r < Nn; r++) {
        double s = 0.0;
        for (int c = 0; c < n; c++) s += Phi[r * n + c] * x[c];
        freev[r] = s;
    }
    for (int k = 0; k < N; k++) {
        const double *Qk = k == N - 1 ? P : Q;
        const int cols = (k + 1) * m;
        for (int r = 0; r < n; r++) {
            double e = 0.0;
            for (int s = 0; s < n; s++) e += Qk[r * n + s] * (freev[k * n + s] - x_ref[s]);
            E[k * n + r] = e;
            for (int c = 0; c < cols; c++) {
                double v = 0.0;
                for (int s = 0; s < n; s++) v += Qk[r * n + s] * Gam[(k * n + s) * Nm + c];
                QG[(k * n + r) * Nm + c] = v;
            }
        }
    }
    for (int a = 0; a < Nm; a++) {
        const int ba = a / m;
        double fa = 0.0;
        for (int row = ba * n; row < Nn; row++) fa += Gam[row * Nm + a] * E[row];
        f[a] = 2.0 * fa;
        for (int b = a; b < Nm; b++) {
            const int bb = b / m, first = (ba > bb ? ba : bb) * n;
            double s = 0.0;
            for (int row = first; row < Nn; row++) s += Gam[row * Nm + a] * QG[row * Nm + b];
            if (ba == bb) s += R[(a % m) * m + (b % m)];
            H[a * Nm + b] = H[b * Nm + a] = 2.0 * s;
        }
    }
}
