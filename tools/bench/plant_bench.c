/*
 * plant_bench.c - the plant's cost per simulated millisecond (issue 3's figure).
 *
 *   plant_bench [RUNS] [SECONDS] [INDUCTANCE_H]
 *
 * Steps the default robot's plant (sim/plant.c) in 1 ms calls, as the closed
 * loop does, through a cycle of straight, arc, spin and reversal voltages, for
 * SECONDS of simulated time, RUNS times; prints the per-run ns per simulated ms
 * and their median. Built -O2 like the release simulator.
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "plant.h"

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv)
{
    int runs = argc > 1 ? atoi(argv[1]) : 7;
    double seconds = argc > 2 ? atof(argv[2]) : 20.0;
    robot_t r;
    robot_defaults(&r);
    if (argc > 3)
        r.inductance_h = atof(argv[3]);
    if (runs < 1 || runs > 99 || seconds < 1.0) {
        fprintf(stderr, "usage: plant_bench [RUNS 1..99] [SECONDS >= 1] [INDUCTANCE_H]\n");
        return 2;
    }
    static plant_t p;
    const long n = (long)(seconds * 1000.0);
    double ns[99];
    for (int run = 0; run < runs; run++) {
        plant_init(&p, &r);
        double t0 = now_s();
        for (long k = 0; k < n; k++) {
            int phase = (int)((k / 500) % 4);
            double el = phase == 0 ? 12 : phase == 1 ? 4 : phase == 2 ? 6 : -12;
            double er = phase == 0 ? 12 : phase == 1 ? 8 : phase == 2 ? -6 : -12;
            plant_step(&p, el, er, 1e-3);
        }
        ns[run] = (now_s() - t0) / (double)n * 1e9;
        printf("run %d: %.1f ns per simulated ms\n", run + 1, ns[run]);
    }
    qsort(ns, (size_t)runs, sizeof ns[0], cmp);
    printf("median %.1f ns per simulated ms (min %.1f, max %.1f; %d runs of %.0f s simulated, L = %g H)\n",
           ns[runs / 2], ns[0], ns[runs - 1], runs, seconds, r.inductance_h);
    return 0;
}
