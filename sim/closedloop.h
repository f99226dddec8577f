/*
 * closedloop.h - ddrive-sim's closed loop (plant + firmware + CAN link).
 * Written against the lead's sim/closedloop.c; the lead owns both.
 */
#ifndef DDRIVE_SIM_CLOSEDLOOP_H
#define DDRIVE_SIM_CLOSEDLOOP_H

#include <signal.h>

#include "opts.h"
#include "params.h"
#include "robot.h"

/* Run the closed loop per SPEC.md §4 until o->duration_s of simulated time (if
 * > 0) or until *stop becomes non-zero (set by the SIGINT/SIGTERM handler).
 * factory, when not NULL, is the robot file's factory configuration: an erased
 * parameter store is seeded with it before the firmware boots, and a store that
 * differs is named in a warning (sim/factory.h, docs/robots.md §4).
 * Returns the process exit code: 0 done, 1 no CAN interface, 2 bad input. */
int closedloop_run(const sim_opts_t *o, const robot_t *r, const params_t *factory,
                   volatile sig_atomic_t *stop);

#endif /* DDRIVE_SIM_CLOSEDLOOP_H */
