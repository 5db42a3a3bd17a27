/* The attitude and arm loops' step, one call per period each (loaded through
   aeromanip/controllers/kernels.py; the loops' stage-by-stage Python is the reference). Compiled after
   tube.c, tube_step.c, lpv.c and daqp.c, whose functions it calls:

     the attitude's rotor-lag step on the torque commanded last and each loop's offset monitor, the
     model's generated terms (through the pointer of the compiled function: the reaction torque
     decomposition (10) for the attitude, M, C, G, Q, T of (8)/(39) for the arm), the LPV model along
     the horizon ((24)-(25), (41)), the rate monitor of the scheduling parameters, the tube's
     containment of the measured state in the previous step's one-step tube, the MPC's state,
     reference and input box in its own input coordinates, then tube_prepare, DAQP's solve and
     tube_finish. What is left to the caller is rare: the terminal rows imposed when the plan without
     them leaves X_f (-) R(N) (tube_cut.c), and the fallback when the solve fails.

   Row-major doubles. */

typedef void (*model_fn)(const double *in, double *out);

#define LOOP_SINGULAR 1 /* the LPV model could not be formed (a singular matrix) */
#define LOOP_RATE 2     /* some |theta - theta_prev| exceeded its bound */
/* 4 is free: whether the measured state lies in the previous one-step tube is the last entry of the
   tube sample's row (tube_sample) */
#define LOOP_TUBE_SHIFT 3 /* tube_prepare's flags, shifted left by this */
#define LOOP_SOLVE_SHIFT 6 /* tube_solve's flags, shifted left by this */
#define LOOP_OFFSET_CHECKED 512 /* the offset monitor checked the period that ended */
#define LOOP_OFFSET 1024        /* ... and its mean acceleration was off the assumed one by more than the bound */
#define LOOP_LAG_SATURATED 2048 /* the lag model's allocation was not the pseudo-inverse's by ALLOCATION_MARGIN:
                                   the call took the allocation's saturating branch */
#define LOOP_SETTLED 4096       /* the arm's call ran the cascade's settle step on the attitude's torque */
#define LOOP_PLAN_RATES 8192    /* the call wrote its final plan's accelerations (attitude_ws.plan_domega,
                                   arm_ws.plan_ddq) and the arm's its torque (arm_ws.tau) */

/* Thrusts at least this far inside the limits (N) are the pseudo-inverse's in C and in the caller's
   reference alike, whose matrix products round differently; nearer a limit, or beyond it, the call takes the
   saturating branch, which gives the pseudo-inverse's torque to round-off wherever that is in the limits. */
#define ALLOCATION_MARGIN 1e-9

/* The offset monitor of a tube loop (controllers/monitors.py OffsetMonitor, same arithmetic): the mean
   acceleration of the period that ended, (v - v_prev)/dt, against the one its input offset assumed. */
typedef struct {
    int k;            /* entries of the velocity */
    int active;       /* 0: no monitor (the loop's design assumes nothing) */
    int has_velocity; /* a previous velocity exists (cleared by the caller's reset) */
    int has_assumed;  /* an assumed acceleration exists for the period that ended */
    double dt, bound; /* the period, s; the bound, rad/s^2 */
    double *velocity, *assumed; /* (k) each */
} offset_monitor;

/* Check the period that just ended against the velocity v, then start the next one at v assuming a. */
static int offset_check(offset_monitor *m, const double *v, const double *a)
{
    if (!m->active) return 0;
    int flags = 0;
    if (m->has_assumed && m->has_velocity) {
        int over = 0, nan = 0; /* NumPy's max: NaN when any entry is, and NaN > bound is false */
        for (int r = 0; r < m->k; r++) {
            const double d = fabs((v[r] - m->velocity[r]) / m->dt - m->assumed[r]);
            if (d != d) nan = 1;
            else if (d > m->bound) over = 1;
        }
        flags = LOOP_OFFSET_CHECKED | (over && !nan ? LOOP_OFFSET : 0);
    }
    for (int r = 0; r < m->k; r++) {
        m->velocity[r] = v[r];
        m->assumed[r] = a[r];
    }
    m->has_velocity = m->has_assumed = 1;
    return flags;
}

#define SOLVE_OK 1             /* the QP was solved (DAQP's exit flag >= 1, a finite solution) */
#define SOLVE_TERMINAL_UNMET 2 /* the plan leaves X_f (-) R(N): the caller imposes the terminal rows */
#define SOLVE_LEFT_ASSUMED 4   /* the plan and its tube left the bounds W assumed */

/* After tube_prepare (flags: what it returned): hand the QP to DAQP and, unless the tightened sets are
   empty, solve it; on a solution check the terminal set and keep the plan (tube_finish). */
static int tube_solve(tube_ws *t, qp_call *q, int flags)
{
    const int clamped = flags & TUBE_CLAMPED, empty = flags & TUBE_EMPTY;
    const double c0 = tube_clock();
    const int status = qp_solve(q, QP_UPDATE_ALL, !empty);
    const double c1 = tube_clock();
    t->stage_s[3] = c1 - c0;
    t->stage_s[4] = 0.0;
    if (empty || status < 1) return 0;
    const int tight = t->tube && !clamped, check = (flags & TUBE_ASSUMED) && !clamped;
    const int done = tube_finish(t, q->res.x, t->n_term > 0, tight, check, t->out);
    t->stage_s[4] = tube_clock() - c1;
    return SOLVE_OK | (done & TUBE_TERMINAL_UNMET ? SOLVE_TERMINAL_UNMET : 0) |
           (done & TUBE_LEFT_ASSUMED ? SOLVE_LEFT_ASSUMED : 0);
}

/* One tube MPC step whose model the caller wrote: tube_prepare, then tube_solve. */
int tube_step(tube_ws *t, qp_call *q)
{
    const double c0 = tube_clock();
    const int flags = tube_prepare(t);
    t->stage_s[0] = t->stage_s[1] = 0.0;
    t->stage_s[2] = tube_clock() - c0;
    return flags | (tube_solve(t, q, flags) << LOOP_TUBE_SHIFT);
}

/* |theta - prev| > bound anywhere (0 on the first call, has_prev = 0); prev <- theta. */
static int rate_exceeded(int p, const double *theta, double *prev, const double *bound, int *has_prev)
{
    int out = 0;
    if (*has_prev)
        for (int j = 0; j < p; j++)
            if (fabs(theta[j] - prev[j]) > bound[j]) { out = 1; break; }
    for (int j = 0; j < p; j++) prev[j] = theta[j];
    *has_prev = 1;
    return out;
}

/* The previous plan's tube at this sample (controllers/monitors.py tube_sample): into row (3 k + 1)
   x~(1|k-1), x~(1|k-1) - hull(1), x~(1|k-1) + hull(1) (the first k states), then 1 if x (k entries) lies
   within those bounds +- 1e-9, else 0. */
static void tube_sample(int k, const double *x, const double *prev_x1, const double *prev_hull1, double *row)
{
    int inside = 1;
    for (int r = 0; r < k; r++) {
        const double lo = prev_x1[r] - prev_hull1[r], hi = prev_x1[r] + prev_hull1[r];
        row[r] = prev_x1[r];
        row[k + r] = lo;
        row[2 * k + r] = hi;
        if (!(x[r] >= lo - 1e-9) || !(x[r] <= hi + 1e-9)) inside = 0;
    }
    row[3 * k] = inside;
}

/* The end of a loop's prepare: tube_prepare, and the stage times (c0: before the model's terms, c1: after
   them). Returns the loop's flags with tube_prepare's, shifted. */
static int loop_tube_prepare(tube_ws *t, int flags, double c0, double c1)
{
    const double c2 = tube_clock();
    flags |= tube_prepare(t) << LOOP_TUBE_SHIFT;
    t->stage_s[0] = c1 - c0;
    t->stage_s[1] = c2 - c1;
    t->stage_s[2] = tube_clock() - c2;
    return flags;
}

/* After a loop's prepare (flags: what it returned): the solve and the plan, unless the model was singular
   (LOOP_SINGULAR). */
static int loop_solve(int flags, tube_ws *t, qp_call *q)
{
    if (flags & LOOP_SINGULAR) return flags;
    return flags | (tube_solve(t, q, flags >> LOOP_TUBE_SHIFT) << LOOP_SOLVE_SHIFT);
}

typedef struct {
    int n_l;       /* joints */
    int has_theta; /* a previous theta exists (cleared by the caller's reset) */
    double dt, c_lag, f_z;
    model_fn terms; /* reaction_torque_terms(q, dq, ddq, f_z) -> M_d, M_c, M_s, M_l (3 x 3 each), tau_bar */
    double *fn_in, *fn_out;
    const double *uav, *inertia, *rate_bound, *tau_max; /* (2, 9) the UAV's own M_c, M_s; (3); (18); (3) */
    const double *q, *dq, *ddq, *omega, *omega_ref;      /* this period's signals */
    double *tau_act;                                     /* (3) the lag model's torque */
    double *omegas, *theta, *theta_prev, *offset;        /* (N, 3), (18), (18), (3) tau_bar */
    double *settled;                                     /* (3) the torque of attitude_settle */
    /* The lag model's step (controllers/attitude/loop.py _lag_step): the torque commanded last, through
       the plant's allocation, acts for the period that ended. */
    int lag_mode;          /* 1: advance tau_act here; 0: no lag state, or the caller advances it */
    int n_rot;             /* rotors */
    double lag_a;          /* exp(-dt / T) */
    double f_z_cmd;        /* the thrust commanded with tau_cmd, N */
    double t_min, t_max;   /* the rotors' thrust limits, N */
    const double *alloc_P; /* (n_rot, 4) the allocation's pseudo-inverse */
    const double *alloc_A; /* (4, n_rot) the allocation matrix: the rotors' wrench [f_z; tau] */
    double *alloc_work;    /* (3 n_rot) the saturating allocation's work */
    double *alloc_given;   /* (3) the torque the rotors give under the saturating allocation */
    const double *tau_cmd; /* (3) the torque commanded last, N m */
    offset_monitor offsets; /* velocity dq, assumed acceleration ddq */
    /* Where the call's plan is final: the plan's omega' over the coming period, (omega~(1|k) -
       omega~(0|k)) / dt, what the arm's coupling reads; and this period's torque u~(0|k) - tau_bar with
       settle_pending = 1 (else 0), what the arm's call settles (arm_ws.settle). */
    double *plan_domega;
    double *tau_now;
    int settle_pending;
    double *sample; /* (10) the tube's cross-section at the measured omega (tube_sample), with a tube and
                       a previous plan */
} attitude_ws;

/* The pseudo-inverse allocation of (f_z_cmd, tau_cmd) lies inside the thrust limits by ALLOCATION_MARGIN:
   the allocation is exact and the rotors give tau_cmd. */
static int allocation_exact(const attitude_ws *a)
{
    for (int i = 0; i < a->n_rot; i++) {
        const double *P = a->alloc_P + 4 * i;
        const double t = ((P[0] * a->f_z_cmd + P[1] * a->tau_cmd[0]) + P[2] * a->tau_cmd[1]) + P[3] * a->tau_cmd[2];
        if (!(t >= a->t_min + ALLOCATION_MARGIN && t <= a->t_max - ALLOCATION_MARGIN)) return 0;
    }
    return 1;
}

/* The saturating allocation of w = (f_z_cmd, tau_cmd) (plant/allocation.py, Allocator._saturate, the same
   operations in the same order), and the torque the rotors then give, tau_cmd - (w - A t)[1:3]: the roll
   and pitch share r = P[:, 1:3] w[1:3] scaled by the largest alpha in [0, 1] that leaves a collective
   keeping every rotor in [t_min, t_max]; the collective c, within the interval that does, nearest f_z_cmd;
   the yaw share y = P[:, 3] w[3] scaled by the largest beta in [0, 1] that keeps every rotor in range;
   the thrusts clipped (round-off only). u = P[:, 0], the thrust per newton of collective, is positive. */
static void allocation_saturated(const attitude_ws *a, double *given)
{
    const int nr = a->n_rot;
    const double lo = a->t_min, hi = a->t_max, *P = a->alloc_P, *A = a->alloc_A;
    const double w[4] = {a->f_z_cmd, a->tau_cmd[0], a->tau_cmd[1], a->tau_cmd[2]};
    double *r = a->alloc_work, *y = r + nr, *t = y + nr;
    for (int i = 0; i < nr; i++) {
        r[i] = P[4 * i + 1] * w[1] + P[4 * i + 2] * w[2];
        y[i] = P[4 * i + 3] * w[3];
    }
    /* alpha (r_j/u_j - r_i/u_i) <= t_max/u_j - t_min/u_i for every pair i, j */
    double alpha = 1.0, bound = HUGE_VAL;
    int any = 0;
    for (int i = 0; i < nr; i++)
        for (int j = 0; j < nr; j++) {
            const double ui = P[4 * i], uj = P[4 * j], coef = r[j] / uj - r[i] / ui;
            if (!(coef > 0.0)) continue;
            const double v = (hi / uj - lo / ui) / coef;
            if (!any || v < bound) bound = v;
            any = 1;
        }
    if (any && bound < alpha) alpha = bound;
    if (alpha < 0.0) alpha = 0.0;
    double c_lo = -HUGE_VAL, c_hi = HUGE_VAL;
    for (int i = 0; i < nr; i++) {
        const double base = alpha * r[i], lo_i = (lo - base) / P[4 * i], hi_i = (hi - base) / P[4 * i];
        if (lo_i > c_lo) c_lo = lo_i;
        if (hi_i < c_hi) c_hi = hi_i;
    }
    const double top = c_hi > c_lo ? c_hi : c_lo;
    double c = w[0] > c_lo ? w[0] : c_lo;
    if (top < c) c = top;
    double beta = 1.0;
    for (int i = 0; i < nr; i++) {
        t[i] = alpha * r[i] + c * P[4 * i];
        if (y[i] > 0.0 && (hi - t[i]) / y[i] < beta) beta = (hi - t[i]) / y[i];
        if (y[i] < 0.0 && (lo - t[i]) / y[i] < beta) beta = (lo - t[i]) / y[i];
    }
    if (beta < 0.0) beta = 0.0;
    for (int i = 0; i < nr; i++) {
        double ti = t[i] + beta * y[i];
        if (ti < lo) ti = lo;
        if (ti > hi) ti = hi;
        t[i] = ti;
    }
    for (int k = 1; k < 4; k++) {
        double s = 0.0;
        for (int i = 0; i < nr; i++) s += A[k * nr + i] * t[i];
        given[k - 1] = w[k] - (w[k] - s);
    }
}

/* The attitude loop (eqs. 22-38): tau_bar and the model along omega~(i|k) (i = 0 at the measurement,
   i >= 1 along the previous nominal, omega~(i+1|k-1)), x = [omega; tau_act + tau_bar] with the lag
   state, the box tau_bar +- tau_max of u = tau + tau_bar; then tube_prepare. */
int attitude_prepare(attitude_ws *a, tube_ws *t)
{
    const int n = a->n_l, N = t->N, nx = t->n;
    int saturated = 0;
    if (a->lag_mode) { /* controllers/attitude/loop.py _lag_step */
        const double *given = a->tau_cmd;
        if (!allocation_exact(a)) {
            allocation_saturated(a, a->alloc_given);
            given = a->alloc_given;
            saturated = LOOP_LAG_SATURATED;
        }
        for (int r = 0; r < 3; r++) a->tau_act[r] = a->lag_a * a->tau_act[r] + (1.0 - a->lag_a) * given[r];
    }
    const int monitored = offset_check(&a->offsets, a->dq, a->ddq) | saturated;
    for (int i = 0; i < n; i++) {
        a->fn_in[i] = a->q[i];
        a->fn_in[n + i] = a->dq[i];
        a->fn_in[2 * n + i] = a->ddq[i];
    }
    a->fn_in[3 * n] = a->f_z;
    const double c0 = tube_clock();
    a->terms(a->fn_in, a->fn_out);
    const double c1 = tube_clock();
    const double *tau_bar = a->fn_out + 36;
    int flags = monitored;
    if (t->tube && t->has_prev) tube_sample(3, a->omega, t->prev_x + nx, t->prev_hull + nx, a->sample);
    for (int r = 0; r < 3; r++) a->omegas[r] = a->omega[r];
    for (int i = 1; i < N; i++)
        for (int r = 0; r < 3; r++)
            a->omegas[3 * i + r] = t->has_prev ? t->prev_x[(i + 1) * nx + r] : a->omega[r];
    if (attitude_horizon(N, nx, a->dt, a->c_lag, a->fn_out, a->uav, a->inertia, a->omegas,
                         (double *)t->A, (double *)t->B, a->theta))
        return LOOP_SINGULAR | monitored;
    if (rate_exceeded(18, a->theta, a->theta_prev, a->rate_bound, &a->has_theta)) flags |= LOOP_RATE;
    double *x = (double *)t->x, *x_ref = (double *)t->x_ref, *u_lo = (double *)t->u_lo, *u_hi = (double *)t->u_hi;
    for (int r = 0; r < 3; r++) {
        a->offset[r] = tau_bar[r];
        x[r] = a->omega[r];
        x_ref[r] = a->omega_ref[r];
        u_lo[r] = tau_bar[r] - a->tau_max[r];
        u_hi[r] = tau_bar[r] + a->tau_max[r];
        if (nx == 6) {
            x[3 + r] = a->tau_act[r] + tau_bar[r];
            x_ref[3 + r] = 0.0;
        }
    }
    return loop_tube_prepare(t, flags, c0, c1);
}

/* Whether a loop's flags say its plan is final: solved, and meeting the terminal set without its rows
   (else the caller imposes them or falls back, and changes the plan). */
static int plan_final(int flags)
{
    const int solved = flags >> LOOP_SOLVE_SHIFT;
    return !(flags & LOOP_SINGULAR) && (solved & SOLVE_OK) && !(solved & SOLVE_TERMINAL_UNMET);
}

int attitude_step(attitude_ws *a, tube_ws *t, qp_call *q)
{
    const int flags = loop_solve(attitude_prepare(a, t), t, q);
    a->settle_pending = plan_final(flags);
    if (!a->settle_pending) return flags;
    for (int r = 0; r < 3; r++) {
        a->plan_domega[r] = (t->X[t->n + r] - t->X[r]) / a->dt;
        a->tau_now[r] = t->prev_u[r] - a->offset[r];
    }
    return flags | LOOP_PLAN_RATES;
}

/* The period's torque with tau_bar at the arm's plan ddq (the settle step, after this period's
   attitude_step wrote q, dq and f_z): tau + gain (tau_bar_old - tau_bar_new) (gain = 1 / (1 - c)),
   clipped to +-tau_max, into a->settled. The offset monitor now assumes ddq for the period. */
void attitude_settle(attitude_ws *a, const double *ddq, double gain, const double *tau)
{
    const int n = a->n_l;
    for (int i = 0; i < n; i++) a->fn_in[2 * n + i] = ddq[i];
    if (a->offsets.active) {
        for (int i = 0; i < n; i++) a->offsets.assumed[i] = ddq[i];
        a->offsets.has_assumed = 1;
    }
    a->terms(a->fn_in, a->fn_out);
    const double *tau_bar = a->fn_out + 36;
    for (int r = 0; r < 3; r++) {
        double v = tau[r] + (-gain) * (tau_bar[r] - a->offset[r]);
        v = v > -a->tau_max[r] ? v : -a->tau_max[r];
        a->settled[r] = v < a->tau_max[r] ? v : a->tau_max[r];
    }
}

typedef struct {
    int n_l;     /* joints */
    int has_phi; /* a previous phi exists (cleared by the caller's reset) */
    int fixed_base;
    double dt, s_q, f_z, f_rest;
    model_fn terms; /* arm_terms(q, dq, omega, domega, f_z) -> M, C (n x n), G (n), Q (n x n), T (n) */
    double *fn_in, *fn_out;
    const double *rate_bound, *tau_max;                    /* (3 n^2), (n) */
    const double *q, *dq, *omega, *domega, *q_ref, *dq_ref; /* this period's signals */
    double *phi, *phi_prev, *T;                             /* (3 n^2), (3 n^2), (n) */
    offset_monitor offsets; /* velocity omega, assumed acceleration domega (inactive on a fixed base) */
    /* A final plan's accelerations (dq~(i+1|k) - dq~(i|k)) / dt, i = 0 .. plan_rows - 1 (plan_rows =
       min(2, N)): what the cascade's coupling reads of the arm's plan. */
    double *plan_ddq;
    int plan_rows;
    /* The cascade's settle step (controllers/cascade.py, step 5) where both loops are compiled and run in
       every period: once this call's plan is final, the attitude's torque of the period (its
       settle_pending) settled on the plan's q'' over the period, plan_ddq's first row, by
       attitude_settle. 0: the caller settles. */
    attitude_ws *settle;
    double settle_gain; /* 1 / (1 - c) of the attitude's lag */
    /* A final plan's joint torque tau_arm = u~(0|k) + T clipped to +-tau_max (n). */
    double *tau;
    double *sample; /* (6 n + 1) the tube's cross-section at the measured state (tube_sample), with a
                       tube and a previous plan */
} arm_ws;

/* The arm loop (eqs. 39-48): the arm terms at the measurement (the fixed-base model: omega = domega = 0,
   f_z = f_rest), the symplectic LPV model (41) frozen over the horizon, x = [q; dq], the box
   -tau_max - T .. tau_max - T of u = tau_arm - T; then tube_prepare. */
int arm_prepare(arm_ws *a, tube_ws *t)
{
    const int n = a->n_l, n2 = 2 * n, N = t->N;
    const int monitored = offset_check(&a->offsets, a->omega, a->domega);
    for (int i = 0; i < n; i++) {
        a->fn_in[i] = a->q[i];
        a->fn_in[n + i] = a->dq[i];
    }
    for (int r = 0; r < 3; r++) {
        a->fn_in[2 * n + r] = a->fixed_base ? 0.0 : a->omega[r];
        a->fn_in[2 * n + 3 + r] = a->fixed_base ? 0.0 : a->domega[r];
    }
    a->fn_in[2 * n + 6] = a->fixed_base ? a->f_rest : a->f_z;
    const double c0 = tube_clock();
    a->terms(a->fn_in, a->fn_out);
    const double c1 = tube_clock();
    const double *M = a->fn_out, *C = M + n * n, *Q = C + n * n + n, *T = Q + n * n;
    double *x = (double *)t->x, *x_ref = (double *)t->x_ref, *u_lo = (double *)t->u_lo, *u_hi = (double *)t->u_hi;
    for (int i = 0; i < n; i++) {
        x[i] = a->q[i];
        x[n + i] = a->dq[i];
        x_ref[i] = a->q_ref[i];
        x_ref[n + i] = a->dq_ref[i];
    }
    int flags = monitored;
    if (t->tube && t->has_prev) tube_sample(n2, x, t->prev_x + n2, t->prev_hull + n2, a->sample);
    double *A = (double *)t->A, *B = (double *)t->B;
    if (arm_lpv(n, a->dt, a->s_q, M, C, Q, A, B, a->phi)) return LOOP_SINGULAR | monitored;
    for (int i = 1; i < N; i++) {
        for (int k = 0; k < n2 * n2; k++) A[i * n2 * n2 + k] = A[k];
        for (int k = 0; k < n2 * n; k++) B[i * n2 * n + k] = B[k];
    }
    if (rate_exceeded(3 * n * n, a->phi, a->phi_prev, a->rate_bound, &a->has_phi)) flags |= LOOP_RATE;
    for (int i = 0; i < n; i++) {
        a->T[i] = T[i];
        u_lo[i] = -a->tau_max[i] - T[i];
        u_hi[i] = a->tau_max[i] - T[i];
    }
    return loop_tube_prepare(t, flags, c0, c1);
}

int arm_step(arm_ws *a, tube_ws *t, qp_call *q)
{
    int flags = loop_solve(arm_prepare(a, t), t, q);
    if (!plan_final(flags)) return flags;
    const int n = a->n_l, n2 = 2 * n; /* the plan's rows x~(i|k) = [q; dq] */
    for (int i = 0; i < a->plan_rows; i++)
        for (int j = 0; j < n; j++)
            a->plan_ddq[i * n + j] = (t->X[(i + 1) * n2 + n + j] - t->X[i * n2 + n + j]) / a->dt;
    for (int i = 0; i < n; i++) { /* as the loop's np.minimum(np.maximum(u + T, -tau_max), tau_max) */
        double v = t->prev_u[i] + a->T[i];
        if (v < -a->tau_max[i]) v = -a->tau_max[i];
        if (v > a->tau_max[i]) v = a->tau_max[i];
        a->tau[i] = v;
    }
    flags |= LOOP_PLAN_RATES;
    attitude_ws *s = a->settle;
    if (s && s->settle_pending) {
        attitude_settle(s, a->plan_ddq, a->settle_gain, s->tau_now);
        s->settle_pending = 0;
        flags |= LOOP_SETTLED;
    }
    return flags;
}
