/* The outer loop's period as one call (loaded through aeromanip/controllers/kernels.py by
   aeromanip/controllers/outer_kernel.py; OuterLoop's Python in aeromanip/controllers/outer.py, with
   TranslationalLMPC and AttitudeReference, is the reference). Compiled after lmpc.c, whose lmpc_step it
   calls, and loops.c (model_fn). Equation numbers are the paper's:

     the LMPC's reference over its horizon, x_m^r(t + i dt), i = 1..N: from the scenario's analytic
     reference p(t) = c + A sin(w t + phi) + v max(0, t - t0) per axis, or the second-order Taylor
     expansion of the reference at t, or as the caller wrote it; the translational LMPC (13)-(18)
     (lmpc_step) and its bookkeeping on a solution; the reaction-force terms M_f, f_bar of (11) (the
     model's generated function, through its address); the attitude reference (19)-(21) with the
     corrections of attitude_reference.py, its held output where (19)-(21) have no solution, the yaw,
     the body-rate reference w_r = T(eta)(eta_dot_r + K (eta_r - eta)) of (2); the backward difference
     of w_r; the thrust clipped to the actuators' range.

   What is left to the caller is rare: the LMPC's softened QP and fallbacks when the hard QP is not
   solved (outer_step returns DAQP's flag; the caller then calls outer_finish with the force it chose).

   Row-major doubles. */

#define OUTER_REF_GIVEN 0    /* the caller wrote the horizon reference into the LMPC's buffer */
#define OUTER_REF_SCENARIO 1 /* from the scenario's parameters (scen) */
#define OUTER_REF_TAYLOR 2   /* from the reference at t (sig's ref_pos, ref_vel, ref_acc) */
#define OUTER_TWO_PI 6.283185307179586 /* the double nearest 2 pi, as Python's 2.0 * math.pi */

/* Offsets into sig, the period's signals: the measured pos, vel, euler, omega (3 each), q, dq, ddq (n_l
   each), domega (3), then the reference's pos, vel, acc (3 each). */
#define SIG_POS 0
#define SIG_VEL 3
#define SIG_EULER 6
#define SIG_OMEGA 9
#define SIG_Q 12

/* Offsets into out, what the period produced: u* (3), eta_r (3), w_r (3), its backward difference (3),
   M_f (3), f_bar (3), eta_dot_r (3), the reference's thrust before the clip (1), DAQP's solve time (s) and
   iterations of the hard QP (1 each), then what the LMPC's predictions are computed from where they are
   asked for: [x_zeta; eps] (15), the plan du (3 N), u(k-1) (3). */
#define OUT_U 0
#define OUT_EULER 3
#define OUT_OMEGA 6
#define OUT_DOMEGA 9
#define OUT_MF 12
#define OUT_FBAR 15
#define OUT_RATE 18
#define OUT_FZ 21
#define OUT_QP 22
#define OUT_Z 24
#define OUT_DU 39

typedef struct {
    int N, n_l;
    int horizon;     /* OUTER_REF_* */
    int incremental; /* the LMPC's last call was one period ago (the caller decides) */
    int use_acc;     /* the reaction terms at the estimated accelerations (else domega = ddq = 0) */
    int feedforward; /* eta_dot_r enters w_r */
    int has_ar;      /* the attitude reference has a previous call (cleared by the caller's reset) */
    int has_omega;   /* a previous w_r exists (likewise) */
    int ok;          /* out: (19)-(21) had a solution this period */
    int failures;    /* periods without a solution since the reset */
    double t, dt, yaw, f_min, f_max; /* this period's time and yaw reference; the LMPC's period; thrust range */
    double t_ar, fz_prev, t_omega;   /* the attitude reference's last time and thrust; the last w_r's time */
    double f_z;                      /* out: the thrust command, clipped to [f_min, f_max] */
    model_fn force_terms; /* reaction_force_terms(q, dq, ddq, w, dw) -> M_f (3), f_bar (3) */
    double *fn_in, *fn_out;
    const double *scen; /* (6, 3): A, w, phi, c, t0, v of the three axes */
    const double *gain; /* (3) K of the attitude error, 1/s */
    const double *sig;  /* the period's signals (SIG_*) */
    double *x, *ref, *w_dist;           /* the LMPC's state (6), horizon reference (N, 6), disturbance (3) */
    double *u, *u_prev, *x_prev, *plan; /* the LMPC's force (3), u(k-1) (3), last state (6), last plan (3 N) */
    double *du;                         /* the LMPC's plan of this period (3 N) */
    double *eta, *eta_prev, *rate, *omega_prev; /* (3) each: the attitude reference's state */
    double *out;                                /* what the period produced (OUT_*) */
    double stage_s[4]; /* out: wall time of the LMPC's numbers (horizon, QP data, bookkeeping), DAQP's
                          update and solve, the reaction terms, the attitude reference, s */
} outer_ws;

/* x_m^r(i|k) at t + i dt, i = 1..N, into ref (N, 6) = [x, xdot, y, ydot, z, zdot]. */
static void outer_horizon(outer_ws *o)
{
    const int N = o->N;
    const double *s = o->scen, *rp = o->sig + SIG_Q + 3 * o->n_l + 3;
    for (int i = 0; i < N; i++) {
        const double tau = o->dt * (double)(i + 1), t = o->t + tau;
        for (int a = 0; a < 3; a++) {
            double p, v;
            if (o->horizon == OUTER_REF_SCENARIO) {
                const double A = s[a], w = s[3 + a], phi = s[6 + a], c = s[9 + a], t0 = s[12 + a], vr = s[15 + a];
                const double arg = w * t + phi, ramp = t - t0;
                p = c + A * sin(arg) + vr * (ramp > 0.0 ? ramp : 0.0);
                v = A * w * cos(arg) + (t >= t0 ? vr : 0.0);
            } else {
                const double pos = rp[a], vel = rp[3 + a], acc = rp[6 + a];
                p = pos + vel * tau + 0.5 * acc * tau * tau;
                v = vel + acc * tau;
            }
            o->ref[i * 6 + 2 * a] = p;
            o->ref[i * 6 + 2 * a + 1] = v;
        }
    }
}

/* Largest root f_z of (19), |M_f f_z + f_bar + f_z e3|^2 = |u*|^2, into *f_z; 0 where there is no
   positive real root. */
static int outer_thrust(const double *u, const double *Mf, const double *fb, double *f_z)
{
    const double m1 = Mf[0], m2 = Mf[1], m3 = 1.0 + Mf[2];
    const double alpha = m1 * m1 + m2 * m2 + m3 * m3;
    const double beta = m1 * fb[0] + m2 * fb[1] + m3 * fb[2]; /* half the linear coefficient */
    const double gamma = fb[0] * fb[0] + fb[1] * fb[1] + fb[2] * fb[2] - (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    const double disc = beta * beta - alpha * gamma;
    if (alpha <= 0.0 || disc < 0.0) return 0;
    const double sq = sqrt(disc);
    /* the cancellation-free form when beta > 0 */
    *f_z = beta <= 0.0 ? (-beta + sq) / alpha : -gamma / (beta + sq);
    return *f_z > 0.0;
}

/* Roll and pitch with R(phi, theta, psi) F = u*, (20) and (21) corrected (attitude_reference.py); 0 where
   a^2 + b^2 < c^2 beyond round-off. */
static int outer_angles(const double *u, double psi, const double *F, double *phi, double *theta)
{
    const double cp = cos(psi), sp = sin(psi);
    const double a = F[2], b = F[1], c = sp * u[0] - cp * u[1];
    const double ab = a * a + b * b;
    double r2 = ab - c * c;
    if (r2 < 0.0) {
        if (r2 < -1e-12 * (ab > 1.0 ? ab : 1.0)) return 0;
        r2 = 0.0; /* round-off can make an exactly reachable force look unreachable by a few ulps */
    }
    const double r = sqrt(r2);
    *phi = atan2((a * c + b * r) / ab, (-b * c + a * r) / ab);  /* (20), corrected sign of b c */
    const double d = cp * u[0] + sp * u[1], e = F[0], h = u[2];
    const double i = b * sin(*phi) + a * cos(*phi); /* (21), corrected: F_y s_phi + F_z c_phi */
    *theta = atan2(d * i - e * h, d * e + h * i);
    return 1;
}

/* After the LMPC's force u* (o->u): the reaction terms, the attitude reference, w_r's backward difference
   and the clipped thrust, into out. */
void outer_finish(outer_ws *o)
{
    const int n = o->n_l;
    const double *sig = o->sig, *euler = sig + SIG_EULER, *u = o->u;
    double *out = o->out;
    for (int i = 0; i < n; i++) {
        o->fn_in[i] = sig[SIG_Q + i];
        o->fn_in[n + i] = sig[SIG_Q + n + i];
        o->fn_in[2 * n + i] = o->use_acc ? sig[SIG_Q + 2 * n + i] : 0.0;
    }
    for (int r = 0; r < 3; r++) {
        o->fn_in[3 * n + r] = sig[SIG_OMEGA + r];
        o->fn_in[3 * n + 3 + r] = o->use_acc ? sig[SIG_Q + 3 * n + r] : 0.0;
    }
    const double c0 = tube_clock();
    o->force_terms(o->fn_in, o->fn_out);
    const double c1 = tube_clock();
    const double *Mf = o->fn_out, *fb = o->fn_out + 3;

    /* (19)-(21); without a solution the previous thrust and attitude are held (hover, level, at first) */
    double *eta = o->eta, f_z = 0.0, phi = 0.0, theta = 0.0;
    int ok = outer_thrust(u, Mf, fb, &f_z);
    if (ok) {
        const double F[3] = {Mf[0] * f_z + fb[0], Mf[1] * f_z + fb[1], (1.0 + Mf[2]) * f_z + fb[2]};
        ok = outer_angles(u, o->yaw, F, &phi, &theta);
    }
    if (ok) {
        eta[0] = phi;
        eta[1] = theta;
        eta[2] = o->yaw;
    } else {
        o->failures++;
        if (!o->has_ar) {
            f_z = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
            eta[0] = eta[1] = 0.0;
        } else {
            f_z = o->fz_prev;
            eta[0] = o->eta_prev[0];
            eta[1] = o->eta_prev[1];
        }
        eta[2] = o->yaw;
    }
    o->ok = ok;

    /* eta_dot_r by backward difference (a repeated time keeps the last one), then (2) */
    double *rate = o->rate;
    if (o->has_ar) {
        const double dt = o->t - o->t_ar;
        if (dt > 0.0) {
            for (int r = 0; r < 3; r++) rate[r] = eta[r] - o->eta_prev[r];
            rate[2] = remainder(rate[2], OUTER_TWO_PI);
            for (int r = 0; r < 3; r++) rate[r] /= dt;
        }
    }
    double err[3];
    for (int r = 0; r < 3; r++) err[r] = eta[r] - euler[r];
    err[2] = remainder(err[2], OUTER_TWO_PI);
    for (int r = 0; r < 3; r++) {
        err[r] *= o->gain[r];
        if (o->feedforward) err[r] += rate[r];
    }
    const double cf = cos(euler[0]), sf = sin(euler[0]), ct = cos(euler[1]), st = sin(euler[1]);
    double *omega = out + OUT_OMEGA;
    omega[0] = err[0] - st * err[2];
    omega[1] = cf * err[1] + sf * ct * err[2];
    omega[2] = -sf * err[1] + cf * ct * err[2];
    o->t_ar = o->t;
    for (int r = 0; r < 3; r++) o->eta_prev[r] = eta[r];
    o->fz_prev = f_z;
    o->has_ar = 1;

    /* the attitude target's domega: w_r's backward difference over outer periods */
    const int diff = o->has_omega && o->t > o->t_omega;
    for (int r = 0; r < 3; r++) {
        out[OUT_DOMEGA + r] = diff ? (omega[r] - o->omega_prev[r]) / (o->t - o->t_omega) : 0.0;
        o->omega_prev[r] = omega[r];
    }
    o->t_omega = o->t;
    o->has_omega = 1;

    for (int r = 0; r < 3; r++) {
        out[OUT_U + r] = u[r];
        out[OUT_EULER + r] = eta[r];
        out[OUT_MF + r] = Mf[r];
        out[OUT_FBAR + r] = fb[r];
        out[OUT_RATE + r] = rate[r];
    }
    out[OUT_FZ] = f_z;
    const double lo = o->f_min > f_z ? o->f_min : f_z; /* min(max(f_z, f_min), f_max), NaN kept */
    o->f_z = o->f_max < lo ? o->f_max : lo;
    o->stage_s[2] = c1 - c0;
    o->stage_s[3] = tube_clock() - c1;
}

/* One outer period: the LMPC's state and horizon reference, its QP's numbers (lmpc_prepare) and DAQP's
   solve and, on a solution of the hard QP, the LMPC's bookkeeping (u = u(k-1) + du(0), the plan kept, x
   and u remembered), then outer_finish. The predictions of the plan (lmpc_finish) are left to whoever
   asks for them, from what out keeps. Returns DAQP's flag; where it is no solution (not 1 or 2) the
   caller takes the LMPC's fallbacks and calls outer_finish. */
int outer_step(outer_ws *o, lmpc_ws *w, qp_call *q)
{
    const int N = o->N, nf = 3 * N;
    const double *sig = o->sig;
    const double c0 = tube_clock();
    for (int r = 0; r < 3; r++) {
        o->x[2 * r] = sig[SIG_POS + r];
        o->x[2 * r + 1] = sig[SIG_VEL + r];
        o->w_dist[r] = 0.0;
    }
    if (o->horizon != OUTER_REF_GIVEN) outer_horizon(o);
    lmpc_prepare(w, o->incremental, 1);
    const double c1 = tube_clock();
    const int flag = qp_solve(q, QP_UPDATE_VECTORS, 1);
    const double c2 = tube_clock();
    o->stage_s[0] = c1 - c0;
    o->stage_s[1] = c2 - c1;
    if (flag != 1 && flag != 2) return flag;
    double *out = o->out;
    for (int a = 0; a < nf; a++) o->plan[a] = o->du[a] = out[OUT_DU + a] = q->res.x[a];
    for (int r = 0; r < 15; r++) out[OUT_Z + r] = w->z[r];
    for (int r = 0; r < 3; r++) {
        out[OUT_DU + nf + r] = o->u_prev[r];
        o->u[r] = o->u_prev[r] + o->du[r];
        o->u_prev[r] = o->u[r];
    }
    for (int r = 0; r < 6; r++) o->x_prev[r] = o->x[r];
    out[OUT_QP] = q->res.solve_time;
    out[OUT_QP + 1] = (double)q->res.iter;
    o->stage_s[0] += tube_clock() - c2;
    outer_finish(o);
    return flag;
}
