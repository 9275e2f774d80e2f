/* phzd.c: the runtime of a plan (phase, steps, v_d, touch-down), mirroring gaitlib.control.PlanController.
 * The mathematics of (17), the impact map and the swing sole's height are CasADi's generated code (phzd_model.c). */
#include "phzd.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "phzd_model.h"

#define PHZD_MAX(a, b) ((a) > (b) ? (a) : (b))

size_t phzd_controller_size(void) { return sizeof(phzd_controller); }
size_t phzd_plan_size(void) { return sizeof(phzd_plan); }
int phzd_nq(void) { return PHZD_NQ; }
int phzd_ny(void) { return PHZD_NY; }
const char *phzd_digest(void) { return PHZD_ROBOT_DIGEST; }
void phzd_set_floor_tolerance(phzd_controller *c, double tolerance) { c->floor_tolerance = tolerance; }

const phzd_step *phzd_step_at(const phzd_plan *plan, int k, int *held) {
    int last = plan->n_steps - 1;
    if (held) *held = k > last;
    return &plan->steps[k < last ? k : last];
}

/* Binomial coefficient C(n, k) as a double (exact for the small degrees of a profile). */
static double binomial(int n, int k) {
    double b = 1.0;
    int i;
    for (i = 1; i <= k; ++i) b = b * (double)(n - k + i) / (double)i;
    return b;
}

double phzd_v_d(const phzd_step *s, int held, double t) {
    int K = s->n_coeffs - 1, k;
    double x, v = 0.0;
    if (held) return s->coeffs[K];
    x = t / s->duration;
    x = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
    for (k = 0; k <= K; ++k) v += s->coeffs[k] * binomial(K, k) * pow(x, k) * pow(1.0 - x, K - k);
    return v;
}

static void set_step(phzd_controller *c, int k) {
    int i, j;
    c->step = k;
    c->cur_ = phzd_step_at(c->plan, k, &c->held_);
    for (i = 0; i < PHZD_NY; ++i)
        for (j = 0; j < PHZD_NB; ++j) c->alpha_[j * PHZD_NY + i] = c->cur_->alpha[i][j];
    c->t_start = c->t;
    c->lifted = 0;
    c->tau = 0.0;
}

int phzd_init(phzd_controller *c, const phzd_plan *plan, double dt) {
    if (!c || !plan || plan->n_steps < 1 || !plan->steps || !(dt > 0.0) || !isfinite(dt)) return PHZD_ERR_ARG;
    memset(c, 0, sizeof(*c));
    c->plan = plan;
    c->dt = dt;
    c->floor_tolerance = PHZD_FLOOR_TOLERANCE;
    set_step(c, 0);
    return PHZD_OK;
}

/* (17) of the running step on (q, dq) at the clock's time; the clock is not advanced. */
static int evaluate(phzd_controller *c, const double *q, const double *dq) {
    const casadi_real *arg[phzd_control_SZ_ARG];
    casadi_real *res[phzd_control_SZ_RES];
    casadi_int iw[PHZD_MAX(phzd_control_SZ_IW, 1)];
    casadi_real w[PHZD_MAX(phzd_control_SZ_W, 1)];
    double z1p = c->cur_->z1_plus, z1m = c->cur_->z1_minus, eps = c->cur_->epsilon, y1 = 0.0;
    int i;
    c->time_in_step = c->t - c->t_start;
    c->v_d = phzd_v_d(c->cur_, c->held_, c->time_in_step);
    arg[0] = q; arg[1] = dq; arg[2] = c->alpha_; arg[3] = &z1p; arg[4] = &z1m; arg[5] = &c->v_d; arg[6] = &eps;
    res[0] = c->u; res[1] = &y1; res[2] = c->y2; res[3] = c->dy2; res[4] = &c->tau;
    phzd_control(arg, res, iw, w, 0);
    c->y1 = y1;
    c->z2 = y1 + c->v_d;
    for (i = 0; i < PHZD_NQ; ++i)
        if (!isfinite(c->u[i])) return PHZD_ERR_NONFINITE;
    return PHZD_OK;
}

int phzd_evaluate(phzd_controller *c, const double q[PHZD_NQ], const double dq[PHZD_NQ], double u[PHZD_NQ]) {
    int rc = evaluate(c, q, dq);
    c->t += c->dt;
    if (u) memcpy(u, c->u, sizeof(c->u));
    return rc;
}

int phzd_touchdown(phzd_controller *c, int contact) {
    if (!contact) {
        c->lifted = 1;
        return 0;
    }
    if (c->lifted && c->tau > PHZD_GUARD_PHASE) {
        set_step(c, c->step + 1);
        return 1;
    }
    return 0;
}

int phzd_at_guard(const phzd_controller *c, const double q[PHZD_NQ]) {
    const casadi_real *arg[phzd_swing_height_SZ_ARG];
    casadi_real *res[phzd_swing_height_SZ_RES];
    casadi_int iw[PHZD_MAX(phzd_swing_height_SZ_IW, 1)];
    casadi_real w[PHZD_MAX(phzd_swing_height_SZ_W, 1)];
    double height = 0.0;
    if (c->tau < 1.0) return 0;
    arg[0] = q;
    res[0] = &height;
    phzd_swing_height(arg, res, iw, w, 0);
    return height <= c->floor_tolerance;
}

void phzd_reset(const double q[PHZD_NQ], const double dq[PHZD_NQ], double q_plus[PHZD_NQ], double dq_plus[PHZD_NQ]) {
    const casadi_real *arg[phzd_impact_SZ_ARG];
    casadi_real *res[phzd_impact_SZ_RES];
    casadi_int iw[PHZD_MAX(phzd_impact_SZ_IW, 1)];
    casadi_real w[PHZD_MAX(phzd_impact_SZ_W, 1)];
    arg[0] = q; arg[1] = dq;
    res[0] = q_plus; res[1] = dq_plus;
    phzd_impact(arg, res, iw, w, 0);
}

int phzd_torques(phzd_controller *c, const double q[PHZD_NQ], const double dq[PHZD_NQ], int contact,
                 double u[PHZD_NQ]) {
    double qp[PHZD_NQ], dqp[PHZD_NQ];
    int rc, switched = 0;
    if (contact != PHZD_NO_SENSOR) {
        if (phzd_touchdown(c, contact)) {
            phzd_reset(q, dq, qp, dqp);
            q = qp;
            dq = dqp;
            switched = 1;
        }
        rc = evaluate(c, q, dq);
    } else {
        rc = evaluate(c, q, dq);
        if (phzd_at_guard(c, q)) {
            set_step(c, c->step + 1);
            phzd_reset(q, dq, qp, dqp);
            rc = evaluate(c, qp, dqp);
            switched = 1;
        }
    }
    c->t += c->dt;
    if (u) memcpy(u, c->u, sizeof(c->u));
    if (rc < 0) return rc;
    return switched ? PHZD_SWITCHED : PHZD_OK;
}

void phzd_state(const phzd_controller *c, double out[PHZD_STATE_SIZE]) {
    int i;
    out[0] = (double)c->step; out[1] = (double)c->cur_->role; out[2] = c->tau; out[3] = c->v_d; out[4] = c->z2;
    out[5] = c->y1; out[6] = (double)c->lifted; out[7] = c->time_in_step;
    for (i = 0; i < PHZD_NY; ++i) {
        out[8 + i] = c->y2[i];
        out[8 + PHZD_NY + i] = c->dy2[i];
    }
}

/* ---------------------------------------------------------------------------------------------- plan files */
static int read_doubles(FILE *f, double *x, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (fscanf(f, "%lf", &x[i]) != 1) return 0;
    return 1;
}

static int load(FILE *f, phzd_plan *plan) {
    char magic[32], digest[80];
    int version, nq, ny, nb, n, k, i;
    phzd_step *steps;
    if (fscanf(f, "%31s %d %79s %d %d %d %d", magic, &version, digest, &nq, &ny, &nb, &n) != 7
        || strcmp(magic, "phzd-plan") != 0 || version != 1 || n < 1)
        return PHZD_ERR_FORMAT;
    if (strcmp(digest, PHZD_ROBOT_DIGEST) != 0 || nq != PHZD_NQ || ny != PHZD_NY || nb != PHZD_NB)
        return PHZD_ERR_ROBOT;
    if (!read_doubles(f, plan->q0, PHZD_NQ) || !read_doubles(f, plan->dq0, PHZD_NQ)) return PHZD_ERR_FORMAT;
    steps = (phzd_step *)calloc((size_t)n, sizeof(phzd_step));
    if (!steps) return PHZD_ERR_MEMORY;
    for (k = 0; k < n; ++k) {
        phzd_step *s = &steps[k];
        double head[4];
        if (fscanf(f, "%d", &s->role) != 1 || s->role < PHZD_GAIT || s->role > PHZD_FINAL_ORBIT
            || !read_doubles(f, head, 4) || fscanf(f, "%d", &s->n_coeffs) != 1 || s->n_coeffs < 1
            || s->n_coeffs > PHZD_MAX_COEFFS || !read_doubles(f, s->coeffs, s->n_coeffs) || !(head[3] > 0.0)) {
            free(steps);
            return PHZD_ERR_FORMAT;
        }
        s->z1_plus = head[0]; s->z1_minus = head[1]; s->epsilon = head[2]; s->duration = head[3];
        for (i = 0; i < PHZD_NY; ++i)
            if (!read_doubles(f, s->alpha[i], PHZD_NB)) {
                free(steps);
                return PHZD_ERR_FORMAT;
            }
    }
    plan->n_steps = n;
    plan->steps = steps;
    plan->owned_ = steps;
    return PHZD_OK;
}

int phzd_plan_load(const char *path, phzd_plan *plan) {
    FILE *f;
    int rc;
    if (!path || !plan) return PHZD_ERR_ARG;
    memset(plan, 0, sizeof(*plan));
    f = fopen(path, "r");
    if (!f) return PHZD_ERR_FILE;
    rc = load(f, plan);
    fclose(f);
    return rc;
}

void phzd_plan_free(phzd_plan *plan) {
    if (!plan) return;
    free(plan->owned_);
    plan->owned_ = NULL;
    plan->steps = NULL;
    plan->n_steps = 0;
}
