/* DAQP's C API called from compiled code (loaded by aeromanip/controllers/qp.py as CompiledDAQP; the
   Python binding, through DenseQP, is the reference). The daqp wheel ships no headers: the structs below
   are declarations of the solver's documented API types (problem, settings, result, workspace) for the
   release the project pins, in the solver's field order; tests/unit/test_qp.py checks every result
   against the binding. The solver's functions are taken from its extension module by the Python side and
   passed in as addresses.

   The calls mirror the binding's Model: set up once (settings, then setup over the caller's buffers);
   each step refresh the LDP form of what changed (after a solve, the working set of that solve is the
   warm start of the update, as the binding does) and solve. */
#include <math.h>
#include <stdlib.h>

typedef struct {
    int n, m, ms;         /* variables, constraints (simple bounds first), simple bounds */
    double *H, *f, *A;    /* (n, n), (n), (m - ms, n) */
    double *bupper, *blower; /* (m) */
    int *sense;           /* (m) constraint states */
    int *break_points;    /* hierarchy (unused: NULL) */
    int nh;               /* hierarchy levels (0) */
    int problem_type;     /* 0: QP */
} daqp_problem;

typedef struct {
    double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
    int cycle_tol, iter_limit;
    double fval_bound, eps_prox, eta_prox, rho_soft, rel_subopt, abs_subopt, sing_tol, refactor_tol;
    double time_limit, w_soft;
    int eq_reduction, presolve;
} daqp_settings;

typedef struct {
    double *x, *lam;
    double fval, soft_slack;
    int exitflag, iter, nodes;
    double solve_time, setup_time;
} daqp_result;

typedef struct {
    daqp_problem *qp;
    int n, m, ms;
    double *M, *dupper, *dlower, *Rinv, *v;
    int *sense;
    double *scaling, *RinvD, *x, *xold, *lam, *lam_star, *u;
    double fval;
    double *L, *D, *xldl, *zldl;
    int reuse_ind;
    int *WS;
    int n_active, iterations, sing_ind;
    int *prox_mask;
    int n_prox;
    double soft_slack;
    daqp_settings *settings;
    void *bnb;
    int outer_iter;
    void *hierarchy, *avi, *eq, *timer;
    double *Mu, *rho_ls, *rho_us, *w_ls, *w_us;
    int state;
} daqp_workspace;

typedef int (*daqp_setup_fn)(daqp_problem *qp, daqp_workspace *work, double *setup_time, int init_mask);
typedef int (*daqp_update_fn)(int mask, daqp_workspace *work, daqp_problem *qp);
typedef void (*daqp_solve_fn)(daqp_result *res, daqp_workspace *work);
typedef void (*daqp_work_fn)(daqp_workspace *work);

#define QP_UPDATE_ALL 31     /* DAQP_UPDATE_Rinv | _M | _v | _d | _sense: H, A, f, bounds changed */
#define QP_UPDATE_VECTORS 12 /* DAQP_UPDATE_v | _d: f and the bounds changed */
#define QP_COLD 32           /* with H or A changed: start from the setup's constraint states, not the
                                last solve's working set (rows whose meaning changed since) */
#define QP_INVALID_DATA -100 /* the solver refused the numbers; nothing was solved */
#define QP_NONFINITE -101    /* the solution has a NaN or an infinity */

typedef struct {
    daqp_problem qp;
    daqp_result res;
    daqp_workspace *work; /* allocated by qp_open */
    int ready;            /* the workspace is set up */
    int allocated;        /* the workspace holds the solver's allocations (freed before a new setup) */
    int solved;           /* a solve since the setup (its working set warm-starts the next update) */
    int status;           /* what the last qp_solve returned */
    int *sense0;          /* the constraint states the problem was set up with */
    double primal_tol;
    daqp_setup_fn setup;
    daqp_update_fn update;
    daqp_solve_fn solve;
    daqp_work_fn allocate_settings, free_workspace, free_ldp;
} qp_call;

static int qp_setup(qp_call *q)
{
    q->qp.sense = q->sense0;
    q->work->settings = 0;
    q->allocate_settings(q->work);
    q->work->settings->primal_tol = q->primal_tol;
    double t = 0.0;
    /* A failed setup frees what it allocated itself (and drops the settings). */
    q->ready = q->allocated = q->setup(&q->qp, q->work, &t, 0) >= 0;
    q->solved = 0;
    return q->ready;
}

/* Allocate the workspace and set the problem up; returns 1 on success. */
int qp_open(qp_call *q)
{
    q->work = (daqp_workspace *)calloc(1, sizeof(daqp_workspace));
    if (!q->work) return 0;
    return qp_setup(q);
}

/* Set the problem up again, as qp_open did: the next solve starts from the constraint states the problem
   was set up with, not from the last solve's working set (a controller's reset). Returns 1 on success. */
int qp_reset(qp_call *q)
{
    if (q->allocated) {
        q->free_workspace(q->work);
        q->free_ldp(q->work);
        q->allocated = 0;
    }
    return qp_setup(q);
}

void qp_close(qp_call *q)
{
    if (!q->work) return;
    if (q->allocated) {
        q->free_workspace(q->work);
        q->free_ldp(q->work);
    }
    free(q->work);
    q->work = 0;
    q->ready = q->allocated = 0;
}

/* Hand the buffers' numbers to the solver (mask: what changed, or-ed with QP_COLD for a cold start) and,
   with solve, solve into q->res (x: the caller's buffer). Returns (and keeps in q->status) DAQP's exit
   flag, QP_INVALID_DATA or QP_NONFINITE; 0 when only the numbers were handed over. */
int qp_solve(qp_call *q, int mask, int solve)
{
    q->res.solve_time = 0.0;
    q->res.iter = 0;
    if (!q->ready) { /* after a failed update or setup: start again from a fresh setup */
        if (q->allocated) {
            q->free_workspace(q->work);
            q->free_ldp(q->work);
            q->allocated = 0;
        }
        if (!qp_setup(q)) return q->status = QP_INVALID_DATA;
    } else {
        if (mask & 3) { /* H or A changed: the working set of the last solve warm-starts the update */
            q->qp.sense = q->solved && !(mask & QP_COLD) ? q->work->sense : q->sense0;
            mask |= 16;
        }
        mask &= 31;
        if (q->update(mask, q->work, &q->qp) < 0) {
            q->ready = 0;
            return q->status = QP_INVALID_DATA;
        }
    }
    if (!solve) return q->status = 0;
    q->res.exitflag = 0;
    q->solve(&q->res, q->work);
    q->solved = 1;
    if (q->res.exitflag >= 1)
        for (int i = 0; i < q->qp.n; i++)
            if (!isfinite(q->res.x[i])) return q->status = QP_NONFINITE;
    return q->status = q->res.exitflag;
}
