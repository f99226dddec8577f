/*
 * plant_ideal.h - internal to the plant: the ideal model (plant.c,
 * docs/model.md) under the imperfections layer (plant_rough.c,
 * docs/imperfections.md), which implements the entry points of plant.h that
 * the imperfections change and calls these for an ideal robot. The calls go
 * one way: plant_rough.c -> plant.c. Not an API: callers use plant.h.
 */
#ifndef DDRIVE_SIM_PLANT_IDEAL_H
#define DDRIVE_SIM_PLANT_IDEAL_H

#include "plant.h"

/* plant_init's ideal part: *p for robot *r at rest, every imperfection off. */
void plant_ideal_init(plant_t *p, const robot_t *r);

/* plant_step of the ideal model, with the voltages the motors get. */
void plant_ideal_step(plant_t *p, double e_left_v, double e_right_v, double dt_s);

/* plant_get_state, plant_set_state, plant_encoder_count and
 * plant_set_wheel_locked of the ideal model. */
void plant_ideal_get_state(const plant_t *p, plant_state_t *s);
void plant_ideal_set_state(plant_t *p, const plant_state_t *s);
int64_t plant_ideal_encoder_count(const plant_t *p, int side);
void plant_ideal_set_wheel_locked(plant_t *p, int side, bool locked);

/* Pose along an arc of length ds turning by dth (exact for constant v, omega). */
void plant_arc_advance(plant_t *p, double ds, double dth);

#endif /* DDRIVE_SIM_PLANT_IDEAL_H */
