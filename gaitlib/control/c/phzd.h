/* phzd.h: the PHZD controller (17) of robot "@ROBOT_NAME@" and the runtime of its plans, in C99 (libm only).
 *
 * Written by `gaitlib export controller` (gaitlib @GAITLIB_VERSION@); the controller's mathematics is CasADi's code
 * generation of gaitlib's (17) for this robot (phzd_model.c), the step logic below mirrors
 * gaitlib.control.PlanController (Python) line for line.
 *
 * Every control period, give phzd_torques() the measured pinned state (q, dq) of the current stance leg (gaitlib's
 * coordinates, the stance foot flat: q[0] is the absolute angle of the stance shin [rad]) and the swing foot's
 * contact flag; it returns the joint torques u [N m]. A step ends at touch-down: a contact after the swing foot
 * lifted off, at a phase (16) past PHZD_GUARD_PHASE, or with contact = PHZD_NO_SENSOR the guard (8), z1 >= z1-
 * with the swing sole at most floor_tolerance above the floor. The next step's surface and v_d then run, the legs
 * swap (the stance leg is the step's parity: controller.step % 2), and after the plan's steps its final orbit is
 * held (the last step, v_d at its profile's end value).
 *
 * Units: SI, angles in rad. Arrays of length PHZD_NQ (coordinates) or PHZD_NY (outputs). Not thread-safe per
 * controller; any number of controllers may share one plan.
 */
#ifndef PHZD_H
#define PHZD_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PHZD_NQ @NQ@            /* pinned coordinates of the robot */
#define PHZD_NY @NY@            /* relative-degree-two outputs y2 (14), NQ - 1 */
#define PHZD_NB @NB@            /* Bezier coefficients per output (15) */
#define PHZD_MAX_COEFFS @MAX_COEFFS@    /* most Bezier coefficients of a step's v_d profile */
#define PHZD_ROBOT_DIGEST "@ROBOT_DIGEST@" /* SHA-256 prefix of the robot's parameters: plans must carry it */
#define PHZD_GUARD_PHASE @GUARD_PHASE@  /* a contact ends the step once the phase (16) is past this */
#define PHZD_FLOOR_TOLERANCE @FLOOR_TOLERANCE@ /* [m] the guard's swing-sole height at the floor (default) */
#define PHZD_NO_SENSOR (-1)      /* contact flag: no sensor, the guard (8) on the state ends the step */
#define PHZD_STATE_SIZE (8 + 2 * PHZD_NY) /* doubles phzd_state() writes */

/* A step's role in its plan. */
enum { PHZD_GAIT = 0, PHZD_INITIAL_ORBIT = 1, PHZD_TRANSITION = 2, PHZD_FINAL_ORBIT = 3 };

/* Return codes: >= 0 success (PHZD_SWITCHED: the step switched in this call), < 0 an error. */
enum {
    PHZD_OK = 0,
    PHZD_SWITCHED = 1,
    PHZD_ERR_NONFINITE = -1, /* the torques are not finite (singular decoupling matrix (18)) */
    PHZD_ERR_FILE = -2,      /* the plan file cannot be opened */
    PHZD_ERR_FORMAT = -3,    /* the plan file is not a plan of this format (see phzd_plan_load) */
    PHZD_ERR_ROBOT = -4,     /* the plan is for another robot (digest or shapes differ) */
    PHZD_ERR_MEMORY = -5,    /* out of memory */
    PHZD_ERR_ARG = -6        /* a bad argument (NULL, no steps, dt <= 0) */
};

/* One step of a plan: the controller's parameters. */
typedef struct {
    int role;                             /* PHZD_GAIT, PHZD_INITIAL_ORBIT, ... */
    double alpha[PHZD_NY][PHZD_NB];       /* Bezier coefficients of the desired outputs (15), a row per output [rad] */
    double z1_plus, z1_minus;             /* z1 (10) at the step's start and end: the phase (16) is 0 and 1 there [m] */
    double epsilon;                       /* gain of (17) [1/s] */
    double duration;                      /* the v_d profile's duration [s]; v_d is held after it */
    int n_coeffs;                         /* Bezier coefficients of v_d, 1..PHZD_MAX_COEFFS */
    double coeffs[PHZD_MAX_COEFFS];       /* v_d(t) = sum_k c_k C(K,k) s^k (1-s)^(K-k), s = min(t/duration, 1) [m/s] */
} phzd_step;

/* A plan: its steps (the final orbit is held after them) and the post-impact state it starts from. */
typedef struct {
    int n_steps;
    const phzd_step *steps;
    double q0[PHZD_NQ], dq0[PHZD_NQ];    /* the first step's post-impact state [rad, rad/s] */
    phzd_step *owned_;                    /* steps allocated by phzd_plan_load (freed by phzd_plan_free) */
} phzd_plan;

/* The controller: read its fields after a call (do not write them). */
typedef struct {
    const phzd_plan *plan;
    double dt;                            /* control period: time between two calls [s] */
    double floor_tolerance;               /* [m] */
    int step;                             /* the step running (0: the plan's first; >= n_steps: final orbit held) */
    int lifted;                           /* the swing foot has been off the floor in this step */
    double t, t_start;                    /* the controller's clock and the running step's start [s] */
    double time_in_step;                  /* at the last evaluation [s] */
    double tau;                           /* phase (16) at the last evaluation [-] */
    double v_d;                           /* desired hip speed (11) [m/s] */
    double z2;                            /* measured hip speed (12) [m/s] */
    double y1;                            /* z2 - v_d [m/s] */
    double y2[PHZD_NY], dy2[PHZD_NY];     /* output errors (13) [rad] and their rates [rad/s] */
    double u[PHZD_NQ];                    /* torques of the last evaluation [N m] */
    const phzd_step *cur_;                /* the running step */
    int held_;                            /* the running step is the held final orbit (v_d constant) */
    double alpha_[PHZD_NY * PHZD_NB];     /* its alpha, column-major as the generated code takes it */
} phzd_controller;

/* Read a plan file written by `gaitlib export plan` (format: docs/control.md): whitespace-separated tokens,
 *   phzd-plan 1 <robot digest> <nq> <ny> <nb> <n_steps>
 *   q0[nq] dq0[nq]
 *   then per step: <role> <z1_plus> <z1_minus> <epsilon> <duration> <n_coeffs> coeffs[n_coeffs] alpha[ny*nb]
 * (alpha row by row). Returns PHZD_OK, PHZD_ERR_FILE, PHZD_ERR_FORMAT, PHZD_ERR_ROBOT or PHZD_ERR_MEMORY. */
int phzd_plan_load(const char *path, phzd_plan *plan);
void phzd_plan_free(phzd_plan *plan);
/* The plan compiled in with `gaitlib export controller --plan`, or NULL. */
const phzd_plan *phzd_builtin_plan(void);

/* Start running `plan` (step 0, clock 0) with control period dt [s]. Returns PHZD_OK or PHZD_ERR_ARG. */
int phzd_init(phzd_controller *c, const phzd_plan *plan, double dt);
/* The joint torques u of (17) on the measured state, switching steps at touch-down (see the top of this file).
 * contact: 1 the swing foot touches the floor, 0 it does not, PHZD_NO_SENSOR none measured. At a touch-down (q, dq)
 * are taken to the new stance leg by the impact map (phzd_reset) and the new step's torques returned; from the
 * next call on give the state in the new stance leg's coordinates. Returns PHZD_OK, PHZD_SWITCHED or
 * PHZD_ERR_NONFINITE. */
int phzd_torques(phzd_controller *c, const double q[PHZD_NQ], const double dq[PHZD_NQ], int contact,
                 double u[PHZD_NQ]);
/* (17) for the running step without a touch-down check; advances the clock. Returns PHZD_OK or PHZD_ERR_NONFINITE. */
int phzd_evaluate(phzd_controller *c, const double q[PHZD_NQ], const double dq[PHZD_NQ], double u[PHZD_NQ]);
/* Report the swing foot's contact measured since the last evaluation; 1 if it is the touch-down (the next step
 * has begun), else 0. */
int phzd_touchdown(phzd_controller *c, int contact);
/* The guard (8) on q with the last evaluation's phase: tau >= 1 and the swing sole at the floor. */
int phzd_at_guard(const phzd_controller *c, const double q[PHZD_NQ]);
/* The impact map (3)-(5): the touch-down state in the old stance leg's coordinates to the new one's. */
void phzd_reset(const double q[PHZD_NQ], const double dq[PHZD_NQ], double q_plus[PHZD_NQ], double dq_plus[PHZD_NQ]);
/* What step k runs (the held final orbit from n_steps on; *held is set to 1 there). */
const phzd_step *phzd_step_at(const phzd_plan *plan, int k, int *held);
/* v_d of a step at time t since its start [s] -> [m/s] (held: the profile's end value). */
double phzd_v_d(const phzd_step *s, int held, double t);
/* The state as PHZD_STATE_SIZE doubles: step, role, tau, v_d, z2, y1, lifted, time_in_step, y2[NY], dy2[NY]. */
void phzd_state(const phzd_controller *c, double out[PHZD_STATE_SIZE]);
/* For foreign-function interfaces (Python's ctypes): sizeof of the structs, PHZD_NQ, PHZD_NY, PHZD_ROBOT_DIGEST,
 * and the guard's floor tolerance [m] of a controller (set after phzd_init). */
size_t phzd_controller_size(void);
size_t phzd_plan_size(void);
int phzd_nq(void);
int phzd_ny(void);
const char *phzd_digest(void);
void phzd_set_floor_tolerance(phzd_controller *c, double tolerance);

#ifdef __cplusplus
}
#endif
#endif /* PHZD_H */
