/* main.c: an example of the exported controller. Runs the plan compiled in (gaitlib export controller --plan) or the
 * plan file given, prints the torques at the plan's initial post-impact state and times the evaluation:
 *
 *     ./phzd_example [plan.txt] [--bench N]
 *
 * On a robot, call phzd_torques() once per control period with the measured state and the contact flag. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "phzd.h"

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    phzd_plan file_plan;
    const phzd_plan *plan = phzd_builtin_plan();
    phzd_controller c;
    double u[PHZD_NQ], rounds[31];
    long n = 0, i;
    int a, r, rc;
    for (a = 1; a < argc; ++a) {
        if (strcmp(argv[a], "--bench") == 0 && a + 1 < argc) {
            n = atol(argv[++a]);
        } else {
            rc = phzd_plan_load(argv[a], &file_plan);
            if (rc != PHZD_OK) {
                fprintf(stderr, "cannot load the plan %s (error %d)\n", argv[a], rc);
                return 1;
            }
            plan = &file_plan;
        }
    }
    if (!plan) {
        fprintf(stderr, "usage: %s plan.txt [--bench N] (no plan was compiled in)\n", argv[0]);
        return 2;
    }
    if (phzd_init(&c, plan, 1e-3) != PHZD_OK) return 1;
    rc = phzd_torques(&c, plan->q0, plan->dq0, 0, u);
    printf("robot %s: %d steps; at the initial state, step %d, tau %.6f, v_d %.6f m/s, z2 %.6f m/s\nu [N m]:",
           PHZD_ROBOT_DIGEST, plan->n_steps, c.step, c.tau, c.v_d, c.z2);
    for (i = 0; i < PHZD_NQ; ++i) printf(" %.10g", u[i]);
    printf("\n");
    if (n > 0) { /* the median over 31 rounds of n evaluations each */
        for (r = 0; r < 31; ++r) {
            double t0 = now();
            for (i = 0; i < n; ++i) phzd_evaluate(&c, plan->q0, plan->dq0, u);
            rounds[r] = (now() - t0) / (double)n;
        }
        qsort(rounds, 31, sizeof(double), compare);
        printf("evaluation: median %.3f us (min %.3f us) over 31 rounds of %ld\n", 1e6 * rounds[15], 1e6 * rounds[0],
               n);
    }
    if (plan == &file_plan) phzd_plan_free(&file_plan);
    return rc < 0 ? 1 : 0;
}
