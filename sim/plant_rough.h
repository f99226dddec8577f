/*
 * plant_rough.h - internal to the plant (plant.c, plant_rough.c): the rough
 * model and the sensor imperfections of docs/imperfections.md. Not an API:
 * callers use plant.h.
 */
#ifndef DDRIVE_SIM_PLANT_ROUGH_H
#define DDRIVE_SIM_PLANT_ROUGH_H

#include "plant.h"

/* Set up p->rough and p->sense from p->robot.imp (after the ideal constants). */
void plant_rough_init(plant_t *p);

/* Advance the rough model by dt_s with motor voltages e[2] (after dead time). */
void plant_rough_step(plant_t *p, const double e[2], double dt_s);

/* Voltage the driver applies for a commanded e_v (PWM dead time, §7). */
double plant_sense_drive_v(const plant_t *p, double e_v);

/* Draw this step's sensor noise and count missed edges (§5-6). */
void plant_sense_update(plant_t *p);

/* Pose along an arc of length ds turning by dth (exact for constant v, omega). */
void plant_arc_advance(plant_t *p, double ds, double dth);

#endif /* DDRIVE_SIM_PLANT_ROUGH_H */
