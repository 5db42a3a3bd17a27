/* The plant's period around MuJoCo's step (loaded through aeromanip/plant/kernel.py; Plant's Python path,
   plant.py and state_io.py, is the reference), in two calls:

     plant_command: the command written to the actuators (the pseudo-inverse allocation of the body wrench
     to the rotor thrusts, or the wrench itself in wrench mode; joint torques clipped to their limits);
     plant_advance: MuJoCo's step repeated for a stretch between events.
   Each reads the state out as it leaves it: [qpos, qvel, ZYX Euler angles of the normalised quaternion].
   plant_sample copies the raw sample row (mj_getState) and tests it.

   MuJoCo is reached through the addresses of its own mj_step and mj_getState in the library the Python
   bindings loaded, on the bindings' mjModel and mjData; no MuJoCo header is needed. Row-major doubles. */

#include <math.h>

typedef void (*mj_step_fn)(const void *m, void *d);
typedef void (*mj_get_state_fn)(const void *m, const void *d, double *state, int sig);

#define PLANT_FINITE 1   /* plant_sample: every position and velocity is finite */
#define PLANT_DEFERRED 2 /* plant_command: the pseudo-inverse thrusts come within ALLOCATION_MARGIN of a
                            thrust limit (or beyond it, or NaN): nothing was written, the caller
                            allocates */

/* Thrusts at least this far inside the limits (N) are the pseudo-inverse's here and in the reference
   (Allocator.allocate_into, whose matrix product may round differently); nearer a limit the caller decides,
   so that both paths take the same branch. */
#define ALLOCATION_MARGIN 1e-9

typedef struct {
    int nq, nv, n_joints, n_rotors;
    int wrench;            /* 1: the controls after the joint torques are the body wrench (f_z, tau) */
    int sig;               /* mj_getState's components of the sample row */
    int width;             /* entries of the sample row */
    int thrust_start, thrust_count; /* where the row holds the rotor thrusts acting (SampleLayout) */
    double t_min, t_max;   /* thrust limits, N */
    const void *model;
    void *data;
    mj_step_fn step;
    mj_get_state_fn get_state;
    double *qpos, *qvel;   /* (nq), (nv): mjData's */
    double *ctrl;          /* (n_joints + n_rotors or + 4): mjData's, joint torques first */
    const double *P;       /* (n_rotors, 4) pseudo-inverse of the allocation matrix */
    const double *tau_lim; /* (n_joints) joint torque limits, N m */
    const double *scale;   /* (n_rotors) share of its thrust each rotor still gives */
    const double *command; /* (4 + n_joints) [f_z, tau (3), tau_arm (n_joints)], N and N m */
    double *state;         /* (nq + nv + 3) out: [qpos, qvel, euler] */
    double *sample;        /* (width) out: the raw sample row */
} plant_ws;

/* Write the command into the controls; 0 (nothing written) where the allocation is the caller's. */
static int write_command(const plant_ws *w)
{
    const double *c = w->command;
    double *thr = w->ctrl + w->n_joints;
    if (w->wrench) {
        for (int i = 0; i < 4; i++) thr[i] = c[i];
    } else {
        double t[64];
        if (w->n_rotors > 64) return 0;
        for (int i = 0; i < w->n_rotors; i++) {
            const double *p = w->P + 4 * i;
            /* The order of the BLAS kernel NumPy's P.dot(w) reaches on x86-64: the same sums there. */
            t[i] = (p[0] * c[0] + p[2] * c[2]) + (p[1] * c[1] + p[3] * c[3]);
            if (!(t[i] >= w->t_min + ALLOCATION_MARGIN && t[i] <= w->t_max - ALLOCATION_MARGIN)) return 0;
        }
        for (int i = 0; i < w->n_rotors; i++) thr[i] = t[i];
    }
    /* clip to [-lim, lim] as np.minimum(np.maximum(.)): a NaN stays NaN */
    for (int i = 0; i < w->n_joints; i++) {
        const double v = c[4 + i], lim = w->tau_lim[i];
        w->ctrl[i] = v < -lim ? -lim : (v > lim ? lim : v);
    }
    return 1;
}

/* [qpos, qvel, euler] of the current state (state_io.read_state_of: the same operations in order). */
static void read_out(const plant_ws *w)
{
    const int nq = w->nq, nv = w->nv;
    double *s = w->state;
    for (int i = 0; i < nq; i++) s[i] = w->qpos[i];
    for (int i = 0; i < nv; i++) s[nq + i] = w->qvel[i];
    const double *q = w->qpos + 3;
    const double norm = sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
    const double qw = q[0] / norm, x = q[1] / norm, y = q[2] / norm, z = q[3] / norm;
    const double r00 = 1.0 - 2.0 * (y * y + z * z), r10 = 2.0 * (x * y + qw * z);
    const double r20 = 2.0 * (x * z - qw * y), r21 = 2.0 * (y * z + qw * x), r22 = 1.0 - 2.0 * (x * x + y * y);
    const double e1 = r20 < 1.0 ? (r20 > -1.0 ? r20 : -1.0) : 1.0;
    s[nq + nv] = atan2(r21, r22);
    s[nq + nv + 1] = -asin(e1);
    s[nq + nv + 2] = atan2(r10, r00);
}

/* Write the command into the controls and read the state out; PLANT_DEFERRED (nothing written) where the
   caller allocates. */
int plant_command(const plant_ws *w)
{
    const int written = write_command(w);
    read_out(w);
    return written ? 0 : PLANT_DEFERRED;
}

/* Step MuJoCo nstep times with the controls as they are and read the state out. */
void plant_advance(const plant_ws *w, int nstep)
{
    for (int k = 0; k < nstep; k++) w->step(w->model, w->data);
    read_out(w);
}

/* The raw sample row of now (Plant.write_sample), the thrusts acting scaled by each rotor's share;
   PLANT_FINITE where positions and velocities are finite. */
int plant_sample(const plant_ws *w)
{
    w->get_state(w->model, w->data, w->sample, w->sig);
    for (int i = 0; i < w->thrust_count; i++) w->sample[w->thrust_start + i] *= w->scale[i];
    for (int i = 0; i < w->nq + w->nv; i++)
        if (!isfinite(w->sample[i])) return 0;
    return PLANT_FINITE;
}
