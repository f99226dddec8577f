/*
 * factory.h - a robot file's factory configuration of the firmware, as a
 * parameter set, and seeding the parameter store with it (docs/robots.md §4).
 */
#ifndef DDRIVE_SIM_FACTORY_H
#define DDRIVE_SIM_FACTORY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "hal.h"
#include "params.h"
#include "robot.h"

/* The DBC defaults of the firmware's speed and acceleration limits
 * (max_linear_speed .. max_angular_accel), in physical units: what
 * robot_fw_derive keeps where the robot file does not override them. */
robot_fw_limits_t factory_fw_limit_defaults(void);

/* *out = the firmware defaults with every parameter the robot configures
 * (robot_fw_derive) in its place, each rounded to its DBC scale. Returns
 * false, with "PATH: the firmware cannot take NAME = VALUE UNIT: its range is
 * MIN..MAX" in err, when a value is outside the parameter's range. */
__attribute__((warn_unused_result))
bool factory_params(const robot_t *r, const char *path, params_t *out, char *err, size_t err_len);

/* Before the firmware boots: an erased store gets *factory (saved as the
 * firmware would, both slots' rules kept); a store that already holds a
 * valid set keeps it, and each parameter the robot configures whose stored
 * value differs is named on one warning line to warn (none when they agree).
 * A store that is neither (torn, corrupt) is left for the firmware, which
 * loads defaults and raises NVM_DEFAULTS. Returns false only when saving
 * failed (message in err). */
__attribute__((warn_unused_result))
bool factory_seed_store(hal_t *hal, const params_t *factory, const char *robot_path, const char *store_name,
                FILE *warn, char *err, size_t err_len);

/* Print *factory's parameters that the robot configures (physical units, by
 * parameter name) and the robot's figures (robot_figures_t, the 60 % step's
 * rise bound) to f as one JSON object. */
void factory_print_json(FILE *f, const robot_t *r, const params_t *factory);

#endif /* DDRIVE_SIM_FACTORY_H */
