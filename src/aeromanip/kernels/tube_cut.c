/* The terminal rows of the tube LPV-MPC imposed by cutting planes (loaded by
   aeromanip/controllers/tube/kernel.py as TerminalCut; the loop of TubeLPVMPC.impose_terminal in Python is
   the reference). Compiled after tube_step.c and daqp.c, whose step workspace, terminal offsets and
   solver call it uses.

   It runs when the plan U of the QP without the terminal rows ends outside X_f (-) R(N). The terminal rows
   are F_f Gam_N U <= g, g = offsets + F_f (r - Phi_N x), since x~(N) = Phi_N x + Gam_N U (the condensed
   (37) with x~(N) in X_f (-) R(N), centred on the reference). Each round puts the per_round rows the plan
   leaves by most into the cut problem (the QP's own rows with room for capacity terminal rows between
   its state rows and its input rows) and solves it again, until its plan meets every row to term_tol.
   The cut problem's feasible set contains the one with every row: once its optimum meets them all, it is
   the optimum with them all; when it is infeasible, so is the problem with every row. */

typedef struct {
    int per_round;          /* rows added per round */
    int capacity;           /* terminal rows the cut problem holds */
    int rounds, iterations; /* of the last call: solves, DAQP's iterations summed */
    double solve_time;      /* of the last call: DAQP's solve times summed, s */
    qp_call *solver;        /* DAQP on the cut problem, over the buffers below */
    double *H, *f, *A, *bu, *bl; /* the cut problem's H, f, constraint matrix, whole bound vectors */
    double *x;              /* its solution */
    double *g;              /* (n_term) the rows' right-hand sides */
    double *left;           /* (per_round) by how much the plan leaves the rows a round adds */
    int *taken;             /* (per_round) those rows */
} tube_cut_ws;

#define CUT_MET 1        /* a plan meets every row: U (no round) or the cut problem's solution */
#define CUT_INFEASIBLE 2 /* a solve failed (DAQP's flag: solver->status) */
#define CUT_FULL 3       /* the capacity ran out before a plan met every row */
#define CUT_FREE 1e30    /* a bound DAQP reads as none */

int tube_cut(tube_ws *w, tube_cut_ws *c, const double *U, int tight)
{
    const int N = w->N, n = w->n, Nm = N * w->m, nsr = (N - 1) * n, t = w->n_term;
    const int cap = c->capacity, inputs = w->n_bounds - Nm - nsr; /* rows on u~(0) below the state rows */
    const double *Gam_N = w->Gam + (N - 1) * n * Nm, *free_N = w->freev + (N - 1) * n, *F = w->Ff;
    double *e = w->term_e;
    c->rounds = c->iterations = 0;
    c->solve_time = 0.0;
    /* g = F_f (r - free_N) + offsets: X_f (-) R(N)'s on a step the tube tightened, else X_f's own. */
    for (int r = 0; r < n; r++) e[r] = w->x_ref[r] - free_N[r];
    for (int j = 0; j < t; j++) {
        double s = 0.0;
        for (int r = 0; r < n; r++) s += F[j * n + r] * e[r];
        c->g[j] = s + (tight ? terminal_offset(w, j) : w->ff[j]);
    }
    /* The QP's numbers: H, f, the simple bounds, the state rows and the input rows (whose matrix rows are
       constant and were written once). */
    for (int k = 0; k < Nm * Nm; k++) c->H[k] = w->H[k];
    for (int k = 0; k < Nm; k++) c->f[k] = w->f[k];
    for (int k = 0; k < Nm + nsr; k++) {
        c->bu[k] = w->bu[k];
        c->bl[k] = w->bl[k];
    }
    for (int k = 0; k < nsr * Nm; k++) c->A[k] = w->qpA[k];
    for (int k = 0; k < inputs; k++) {
        c->bu[Nm + nsr + cap + k] = w->bu[Nm + nsr + k];
        c->bl[Nm + nsr + cap + k] = w->bl[Nm + nsr + k];
    }
    const double *plan = U;
    for (int used = 0;;) {
        for (int r = 0; r < n; r++) {
            double s = 0.0;
            for (int col = 0; col < Nm; col++) s += Gam_N[r * Nm + col] * plan[col];
            e[r] = s;
        }
        /* One pass over the rows: by how much the plan leaves each, and the want rows it leaves by most,
           kept in taken, sorted by that amount, the largest first (of equal ones the first row). */
        const int room = cap - used < c->per_round ? cap - used : c->per_round, want = room > 0 ? room : 1;
        int k = 0;
        for (int j = 0; j < t; j++) {
            double s = 0.0;
            for (int r = 0; r < n; r++) s += F[j * n + r] * e[r];
            const double v = s - c->g[j];
            if (!(v > w->term_tol) || (k == want && !(v > c->left[k - 1]))) continue;
            int q = k < want ? k++ : want - 1;
            for (; q > 0 && v > c->left[q - 1]; q--) {
                c->left[q] = c->left[q - 1];
                c->taken[q] = c->taken[q - 1];
            }
            c->left[q] = v;
            c->taken[q] = j;
        }
        if (k == 0) return CUT_MET;
        if (room == 0) return CUT_FULL;
        for (int q = 0; q < k; q++) {
            const int j = c->taken[q], row = nsr + used + q;
            for (int col = 0; col < Nm; col++) {
                double s = 0.0;
                for (int r = 0; r < n; r++) s += F[j * n + r] * Gam_N[r * Nm + col];
                c->A[row * Nm + col] = s;
            }
            c->bu[Nm + row] = c->g[j];
            c->bl[Nm + row] = -CUT_FREE;
        }
        if (used == 0) /* the rows not cut yet: the first one again, with no bounds (never active) */
            for (int row = nsr + k; row < nsr + cap; row++) {
                for (int col = 0; col < Nm; col++) c->A[row * Nm + col] = c->A[nsr * Nm + col];
                c->bu[Nm + row] = CUT_FREE;
                c->bl[Nm + row] = -CUT_FREE;
            }
        /* The first round starts cold: the cut rows meant other rows of X_f at the last step. */
        const int flag = qp_solve(c->solver, used == 0 ? QP_UPDATE_ALL | QP_COLD : QP_UPDATE_ALL, 1);
        used += k;
        c->rounds++;
        c->iterations += c->solver->res.iter;
        c->solve_time += c->solver->res.solve_time;
        if (flag < 1) return CUT_INFEASIBLE;
        plan = c->x;
    }
}
