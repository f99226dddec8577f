/*
 * hal_sim.h - the simulator's implementation of firmware/include/hal.h.
 *
 * It turns plant state into what the firmware's sensors read (16-bit encoder
 * counter registers, current and battery ADC readings), keeps the PWM duty the
 * firmware set (the host loop applies duty x battery voltage to the plant), sends
 * CAN frames on the link, keeps the ESTOP filter the firmware set (on the link:
 * the ESTOP socket's CAN_RAW_FILTER), and backs the NVM with a file written byte by byte, so
 * a process killed in the middle of a save leaves a torn store, as power loss would.
 */
#ifndef DDRIVE_SIM_HAL_SIM_H
#define DDRIVE_SIM_HAL_SIM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "canlink.h"
#include "hal.h"
#include "plant.h"

#define HAL_SIM_NVM_SIZE 1024u /* bytes of parameter store */

struct hal {
    plant_t *plant;                  /* the plant the sensors read */
    canlink_t *link;                 /* NULL: no bus, frames are only counted */
    int16_t duty_q15[HAL_SIDE_COUNT];  /* last duty the firmware set */
    bool encoder_dead[HAL_SIDE_COUNT]; /* fault: counter register frozen */
    uint16_t encoder_frozen[HAL_SIDE_COUNT]; /* the register value while dead */
    uint8_t nvm[HAL_SIM_NVM_SIZE];   /* the store's contents (erased = 0xFF) */
    int nvm_fd;                      /* backing file, -1 for RAM only */
    void (*tx_tap)(void *ctx, const hal_can_frame_t *f); /* sees every frame sent, or NULL */
    void *tx_tap_ctx;                /* its first argument */
    int64_t enc_offset[HAL_SIDE_COUNT];  /* counts lost while an encoder was dead */
    uint16_t estop_id[2];            /* hal_can_estop_filter's ids */
    bool estop_set;                  /* estop_id is valid */
    int estop_errno;                 /* the link refused the filter (errno), else 0 */
};

/* Set up *h on plant p and link (may be NULL), RAM-only NVM, erased. */
void hal_sim_init(hal_t *h, plant_t *p, canlink_t *link);

/* Back the NVM with the file at path: its bytes are loaded (a short file reads
 * as erased past its end; a missing file is created) and every later write goes
 * through to it byte by byte. Returns false with a message in err on failure. */
__attribute__((warn_unused_result))
bool hal_sim_open_nvm(hal_t *h, const char *path, char *err, size_t err_len);

void hal_sim_close(hal_t *h);

/* Motor voltage of one side now: duty x battery voltage (averaged PWM). */
double hal_sim_motor_voltage(const hal_t *h, hal_side_t side);

/* Fault: freeze (or release) one encoder's counter register. A revived
 * encoder counts on from its frozen value (the motion it missed is lost, as
 * with a real encoder whose signal drops out), not with a jump to the truth. */
void hal_sim_set_encoder_dead(hal_t *h, hal_side_t side, bool dead);

/* True when the firmware's ESTOP filter routes id to its ESTOP FIFO: such a
 * frame goes to fw_can_estop_isr(), every other to fw_can_rx_isr(). */
bool hal_sim_is_estop(const hal_t *h, uint16_t id);

#endif /* DDRIVE_SIM_HAL_SIM_H */
