/*
 * openloop.h - `ddrive-sim --open-loop`: the plant alone, driven by a voltage
 * CSV, writing a state CSV (docs/simulator.md §5).
 */
#ifndef DDRIVE_SIM_OPENLOOP_H
#define DDRIVE_SIM_OPENLOOP_H

#include <stddef.h>

#include "opts.h"
#include "robot.h"

/* Run the plant of robot *r from rest at the origin on the voltages of CSV
 * in_path (header `t,left_voltage,right_voltage`; each row's voltages hold from
 * its t to the next row's; first t = 0, t strictly increasing; the run ends at
 * the last row's t) and write out_path (header
 * `t,x,y,theta,v,omega,left_speed,right_speed,left_current,right_current`, one
 * row per sample_period_s > 0 from t = 0, SI units). Returns the exit code:
 * 0 done; 2 a file that cannot be opened ("--open-loop FILE: ...", "--out
 * FILE: ...") or a bad input CSV ("FILE:LINE: what is wrong") in err; 1 an I/O
 * error while writing, with the reason in err. */
__attribute__((warn_unused_result))
int openloop_run_files(const char *in_path, const char *out_path, double sample_period_s,
                       const robot_t *r, char *err, size_t err_len);

/* openloop_run_files() with o->open_loop_in, o->open_loop_out and
 * o->sample_period_s; prints the error to stderr as "ddrive-sim: ...".
 * Returns the exit code. */
int openloop_run(const sim_opts_t *o, const robot_t *r);

#endif /* DDRIVE_SIM_OPENLOOP_H */
