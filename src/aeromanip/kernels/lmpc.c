/* The translational LMPC's step as one call, DAQP's solve included (loaded through
   aeromanip/controllers/kernels.py by aeromanip/controllers/lmpc.py, whose NumPy path is the reference;
   compiled after daqp.c). Equation numbers are those of the
   paper the controller implements: the velocity form (16)-(17), the condensed cost and constraints (18).
   Row-major doubles. */

typedef struct {
    int N, nf, nb;   /* horizon, 3 N decision variables, general constraint rows */
    int has_w_prev;  /* a previous disturbance exists (cleared by the caller's reset) */
    double g;        /* gravity, m/s^2 */
    const double *K; /* (nf + nb, 24): [f; shift] = K [x_zeta; eps; r; u(k-1)] */
    const double *B_m, *Bd_m, *A_m_inv; /* (6, 3), (6, 3), (6, 6) of the model (13), (15) */
    const double *G_traj;               /* (nf, 6 N): Gam' Qbar X_r as a map of the (N, 6) reference */
    const double *bu_const, *bl_const;  /* (nb) the rows' bounds before the shift */
    const double *Py, *Gy, *S;          /* (6 N, 15), (6 N, nf), (nf, nf) predictions and inputs */
    const double *x, *w, *ref, *u_prev; /* (6), (3), (N, 6) or (6), (3): this step's signals */
    double *x_prev, *w_prev;            /* (6), (3): the previous call's */
    double *z, *fs, *fref, *tmp6;       /* work: (24), (nf + nb), (nf), (6) */
    double *f, *bu, *bl;                /* DAQP's linear term and row bounds */
    double *pred, *inputs;              /* (N, 6), (N, 3) of lmpc_finish */
} lmpc_ws;

/* z = [x_zeta(k); eps(k); r; u(k-1)] with x_zeta = [dx_m; x_m]: the measured increment when incremental
   (the last call one period ago), else the model-consistent one x(k-1) = A^-1 (x - B u(k-1) - B_d (w - g e3));
   eps = w - w(k-1) (0 on the first call). A trajectory reference (traj) enters f through Gam' Qbar X_r, X_r
   stacking [r(i) - r(i-1); r(i)] with the first increment taken equal to the second: a linear map of the
   (N, 6) reference, G_traj, folded once by the caller; a constant one through z. Then [f; shift] = K z
   and the row bounds are the constant ones less the shift, clipped to +-1e30. K's blocks are those the
   caller builds: f's rows read [x_zeta; eps; r] (columns 0..20), the 5 N input rows u(k-1) alone (21..23),
   the velocity rows [x_zeta; eps] (0..14); the products skip the zero blocks. */
void lmpc_prepare(lmpc_ws *w, int incremental, int traj)
{
    const int N = w->N, nf = w->nf, nb = w->nb, nz = 24;
    double *z = w->z;
    if (incremental) {
        for (int r = 0; r < 6; r++) z[r] = w->x[r] - w->x_prev[r];
    } else {
        for (int r = 0; r < 6; r++) {
            double s = w->x[r];
            for (int c = 0; c < 3; c++) s -= w->B_m[r * 3 + c] * w->u_prev[c];
            for (int c = 0; c < 2; c++) s -= w->Bd_m[r * 3 + c] * w->w[c];
            s -= w->Bd_m[r * 3 + 2] * (w->w[2] - w->g);
            w->tmp6[r] = s;
        }
        for (int r = 0; r < 6; r++) {
            double s = 0.0;
            for (int c = 0; c < 6; c++) s += w->A_m_inv[r * 6 + c] * w->tmp6[c];
            z[r] = w->x[r] - s;
        }
    }
    for (int r = 0; r < 6; r++) z[6 + r] = w->x[r];
    for (int r = 0; r < 3; r++) {
        z[12 + r] = w->has_w_prev ? w->w[r] - w->w_prev[r] : 0.0;
        w->w_prev[r] = w->w[r];
    }
    w->has_w_prev = 1;
    if (traj) {
        for (int r = 0; r < 6; r++) z[15 + r] = 0.0;
        for (int a = 0; a < nf; a++) {
            double s = 0.0;
            for (int c = 0; c < 6 * N; c++) s += w->G_traj[a * 6 * N + c] * w->ref[c];
            w->fref[a] = s;
        }
    } else {
        for (int r = 0; r < 6; r++) z[15 + r] = w->ref[r];
    }
    for (int r = 0; r < 3; r++) z[21 + r] = w->u_prev[r];
    const int ni = 5 * N, f_cols = traj ? 15 : 21;
    for (int a = 0; a < nf + nb; a++) {
        const double *k = w->K + a * nz;
        double s = 0.0;
        if (a < nf)
            for (int c = 0; c < f_cols; c++) s += k[c] * z[c];
        else if (a < nf + ni)
            for (int c = 21; c < nz; c++) s += k[c] * z[c];
        else
            for (int c = 0; c < 15; c++) s += k[c] * z[c];
        w->fs[a] = s;
    }
    for (int a = 0; a < nf; a++) w->f[a] = traj ? w->fs[a] - w->fref[a] : w->fs[a];
    for (int b = 0; b < nb; b++) {
        double up = w->bu_const[b] - w->fs[nf + b], lo = w->bl_const[b] - w->fs[nf + b];
        w->bu[b] = up > 1e30 ? 1e30 : (up < -1e30 ? -1e30 : up);
        w->bl[b] = lo > 1e30 ? 1e30 : (lo < -1e30 ? -1e30 : lo);
    }
}

/* The predictions of the plan du (nf) applied: y_m(i|k) = Py [x_zeta; eps] + Gy du, u(i|k) = S du + u(k-1). */
void lmpc_finish(lmpc_ws *w, const double *du)
{
    const int N = w->N, nf = w->nf;
    for (int r = 0; r < 6 * N; r++) {
        double s = 0.0;
        for (int c = 0; c < 15; c++) s += w->Py[r * 15 + c] * w->z[c];
        for (int c = 0; c < nf; c++) s += w->Gy[r * nf + c] * du[c];
        w->pred[r] = s;
    }
    for (int r = 0; r < nf; r++) {
        double s = 0.0;
        for (int c = 0; c < nf; c++) s += w->S[r * nf + c] * du[c];
        w->inputs[r] = s + w->u_prev[r % 3];
    }
}

/* One step where nothing fails: lmpc_prepare, DAQP's solve of the hard QP (f and the bounds changed) and,
   on a solution, du (nf) = that solution and lmpc_finish. Returns what qp_solve returned; below 1 the
   caller takes its fallbacks (the softened QP, the shifted plan, the LQR law) and calls lmpc_finish. */
int lmpc_step(lmpc_ws *w, qp_call *q, int incremental, int traj, double *du)
{
    lmpc_prepare(w, incremental, traj);
    const int status = qp_solve(q, QP_UPDATE_VECTORS, 1);
    if (status < 1) return status;
    for (int a = 0; a < w->nf; a++) du[a] = q->res.x[a];
    lmpc_finish(w, du);
    return status;
}
