/* One tube LPV-MPC step as two calls around the QP solver (loaded by aeromanip/controllers/tube/kernel.py
   as FusedTubeStep; the stage-by-stage path of TubeKernel is the reference). Compiled after tube.c, whose
   stage functions it calls in the order TubeLPVMPC runs them:

     tube_prepare: W(i|k) (34) from the previous plan, prediction (31) and tube (35), condensed QP data (38),
                   tightened bounds (36)-(37) and the state rows of the constraint matrix, every bound
                   clipped to DAQP's +-1e30;
     [the caller hands H, f, A and the bounds to DAQP and solves]
     tube_finish:  the terminal check x~(N) in X_f (-) R(N) without its rows, then the nominal plan (31),
                   whether it left the bounds W assumed, and the plan, its tube and its inputs kept as the
                   next step's previous plan.

   Every array is row-major double; the workspace holds pointers into buffers the Python side owns. */
#include <time.h>

typedef struct {
    int N, n, m, np_;  /* horizon, states, inputs, entries of the disturbance map */
    int tube;          /* tighten by the tube (0: the nominal MPC, W = 0) */
    int n_term;        /* rows of the terminal set X_f (0: none imposed) */
    int n_bounds;      /* entries of DAQP's bound vectors: N m simple bounds, then the general rows */
    int has_prev;      /* a previous plan exists (set by tube_finish, cleared by the caller's reset) */
    /* design constants */
    const double *K, *absK, *Q, *P, *R, *x_max, *x_lim;
    const double *z_lo, *z_hi, *w_gain, *w_offset, *W_env;
    const int64_t *idx;
    const double *Ff, *absFf, *ff, *ff_tol, *ff_floor, *ff_floor_tol;
    /* half-widths of boxes centred on the reference inside {F_f e <= ff_tol} and {F_f e <= ff_floor_tol}:
       an error inside the first meets every row without tightening, inside the second every row with it */
    const double *box_own, *box_tight;
    double term_tol; /* slack of the terminal check (TERMINAL_CHECK_TOL) */
    /* this step's inputs */
    const double *x, *x_ref, *A, *B, *u_lo, *u_hi;
    /* the previous plan: x~(0..N|k-1), the hull of its tube, u~(0..N-1|k-1) */
    double *prev_x, *prev_hull, *prev_u;
    /* work: W, the |x|,|u| bounds z, Phi, Gam, A_K, G, margins, hull, free response, QG, E */
    double *W, *z, *Phi, *Gam, *AK, *G, *u_margin, *hull, *freev, *QG, *E;
    /* DAQP's buffers: H, f, the constraint matrix, the bound vectors (simple bounds first) */
    double *H, *f, *qpA, *bu, *bl;
    /* work of the terminal check and the plan of tube_finish, and where tube_finish's callers in C
       have it write [X; X - hull; X + hull; U] */
    double *term_e, *X, *out;
    /* wall time of the last compiled step's stages, s: the model's terms, the LPV model and monitors,
       tube_prepare, DAQP (update and solve), tube_finish (the first two 0 for tube_step) */
    double *stage_s;
} tube_ws;

/* A monotonic clock, s, for stage_s. */
static double tube_clock(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define TUBE_CLAMPED 1
#define TUBE_EMPTY 2
#define TUBE_ASSUMED 4 /* W came from the previous plan: the new plan can be checked against z */
#define TUBE_BOUND 1e30

int tube_prepare(tube_ws *w)
{
    const int N = w->N, n = w->n, m = w->m, Nm = N * m, nsr = (N - 1) * n;
    int assumed = 0;
    if (!w->tube) {
        for (int k = 0; k < N * n; k++) w->W[k] = 0.0;
    } else if (!w->has_prev) {
        for (int k = 0; k < N * n; k++) w->W[k] = w->W_env[k];
    } else {
        tube_disturbance(N, n, m, w->np_, w->prev_x, w->prev_hull, w->prev_u, w->absK, w->z_lo, w->z_hi,
                         w->idx, w->w_gain, w->w_offset, w->z, w->W);
        assumed = 1;
    }
    tube_predict(N, n, m, w->A, w->B, w->K, w->W, w->Phi, w->Gam, w->AK, w->G, w->u_margin, w->hull);
    tube_qp(N, n, m, w->Phi, w->Gam, w->Q, w->P, w->R, w->x, w->x_ref, w->freev, w->QG, w->E, w->H, w->f);
    const int flags = tube_bounds(N, n, m, w->tube, w->u_lo, w->u_hi, w->x_max, w->x_lim, w->u_margin,
                                  w->hull, w->freev, w->bl, w->bu, w->bl + Nm, w->bu + Nm);
    /* The state rows x~(1..N-1) of the constraint matrix are Gam's first rows; rows below them (input rows
       on u~(0)) are constant and were written once. */
    for (int k = 0; k < nsr * Nm; k++) w->qpA[k] = w->Gam[k];
    for (int k = 0; k < w->n_bounds; k++) {
        if (w->bu[k] > TUBE_BOUND) w->bu[k] = TUBE_BOUND;
        if (w->bu[k] < -TUBE_BOUND) w->bu[k] = -TUBE_BOUND;
        if (w->bl[k] > TUBE_BOUND) w->bl[k] = TUBE_BOUND;
        if (w->bl[k] < -TUBE_BOUND) w->bl[k] = -TUBE_BOUND;
    }
    return flags | (assumed ? TUBE_ASSUMED : 0);
}

/* Row j's offset in X_f (-) R(N) (36): f_j less the support of the zonotope R(N) along the row,
   ||G(N)' F_j'||_1, but at least the floor (10 % of f_j: the tightened X_f may be empty). */
static double terminal_offset(const tube_ws *w, int j)
{
    const int n = w->n, Nn = w->N * n;
    const double *G_N = w->G + w->N * n * Nn;
    double support = 0.0;
    for (int c = 0; c < Nn; c++) {
        double v = 0.0;
        for (int r = 0; r < n; r++) v += w->Ff[j * n + r] * G_N[r * Nn + c];
        support += fabs(v);
    }
    const double exact = w->ff[j] - support;
    return exact < w->ff_floor[j] ? w->ff_floor[j] : exact;
}

/* Whether the plan U ends in X_f (-) R(N) centred on the reference: F_f (x~(N) - r) <= offsets + tol
   (tol folded into ff_tol, ff_floor_tol; term_tol on the exact support). An error inside box_own
   (box_tight) passes at once: the box lies inside the rows' bounds. With tight = 0 the offsets are X_f's
   own; else the interval hull of R(N) gives a lower bound max(f_f - |F_f| hull(N), 10 % f_f) of each
   offset and only rows above it get the zonotope's exact support ||G(N)' F_r'||_1. */
static int terminal_met(const tube_ws *w, const double *U, int tight)
{
    const int N = w->N, n = w->n, Nm = N * w->m;
    const double *Gam_N = w->Gam + (N - 1) * n * Nm, *free_N = w->freev + (N - 1) * n;
    const double *hull_N = w->hull + N * n;
    for (int r = 0; r < n; r++) {
        double s = free_N[r];
        for (int c = 0; c < Nm; c++) s += Gam_N[r * Nm + c] * U[c];
        w->term_e[r] = s - w->x_ref[r];
    }
    /* Most plans end well inside X_f: a box inside every row's bound (the floor's, which no tightened
       offset goes below) settles them with n comparisons instead of n_term dot products. */
    const double *box = tight ? w->box_tight : w->box_own;
    int r_in = 0;
    while (r_in < n && fabs(w->term_e[r_in]) <= box[r_in]) r_in++;
    if (r_in == n) return 1;
    for (int j = 0; j < w->n_term; j++) {
        double lhs = 0.0;
        for (int r = 0; r < n; r++) lhs += w->Ff[j * n + r] * w->term_e[r];
        if (!tight) {
            if (!(lhs <= w->ff_tol[j])) return 0;
            continue;
        }
        double lower = 0.0;
        for (int r = 0; r < n; r++) lower += w->absFf[j * n + r] * hull_N[r];
        lower = w->ff_tol[j] - lower;
        if (lower < w->ff_floor_tol[j]) lower = w->ff_floor_tol[j];
        if (lhs <= lower) continue;
        if (!(lhs <= terminal_offset(w, j) + w->term_tol)) return 0;
    }
    return 1;
}

#define TUBE_TERMINAL_UNMET 1
#define TUBE_LEFT_ASSUMED 2

/* After a solve with solution U (N m). With terminal (the plan must be checked against X_f, tight: the
   tube tightened this step): an unmet terminal check returns TUBE_TERMINAL_UNMET at once (the caller
   imposes the rows and calls again with terminal = 0). Otherwise the plan X = [x; Phi x + Gam U], with
   check whether it left z (TUBE_LEFT_ASSUMED); the plan, the hull and U become the previous plan, and out
   (3 (N+1) n + N m) receives [X; X - hull; X + hull; U]. */
int tube_finish(tube_ws *w, const double *U, int terminal, int tight, int check, double *out)
{
    if (terminal && !terminal_met(w, U, tight)) return TUBE_TERMINAL_UNMET;
    const int N = w->N, n = w->n, m = w->m, size = (N + 1) * n;
    const int left = tube_nominal(N, n, m, check, w->x, w->freev, w->Gam, U, w->hull, w->absK, w->z, w->X);
    for (int k = 0; k < size; k++) {
        const double xk = w->X[k], hk = w->hull[k];
        out[k] = xk;
        out[size + k] = xk - hk;
        out[2 * size + k] = xk + hk;
        w->prev_x[k] = xk;
        w->prev_hull[k] = hk;
    }
    for (int k = 0; k < N * m; k++) out[3 * size + k] = w->prev_u[k] = U[k];
    w->has_prev = 1;
    return left ? TUBE_LEFT_ASSUMED : 0;
}
