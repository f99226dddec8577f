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

/* The bus's bit rate, and the bus-off recovery it sets: ISO 11898-1 lets a
 * bus-off node back after 128 occurrences of 11 consecutive recessive bits,
 * 1408 bit times = 2816 us at 500 kbit/s (an idle bus). */
#define HAL_SIM_CAN_BITRATE 500000u
#define HAL_SIM_CAN_RECOVERY_US (128u * 11u * 1000000u / HAL_SIM_CAN_BITRATE)
/* Transmit error counter steps (ISO 11898-1 fault confinement): +8 per
 * failed transmission, -1 per good one; error-passive above 127, bus-off
 * above 255. */
#define HAL_SIM_CAN_TEC_FAIL 8u
#define HAL_SIM_CAN_TEC_PASSIVE 127u
#define HAL_SIM_CAN_TEC_BUS_OFF 255u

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
    uint64_t now_us;                 /* simulated time of the step (hal_sim_set_time) */
    uint32_t can_tec;                /* transmit error counter */
    bool can_bus_off;                /* the controller is bus-off */
    bool can_off_held;               /* the cause of the bus-off lasts (a --fault +DURATION) */
    uint64_t can_recover_us;         /* bus-off ends at this time (when not held) */
    double can_tx_fail_percent;      /* share of transmissions that fail (can-tx-fail) */
    uint64_t can_rng;                /* xorshift64 state of the failures: repeatable */
    uint32_t can_tx_failed;          /* transmissions that failed, total */
    uint32_t can_bus_offs;           /* times the controller went bus-off */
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

/* The simulated time of the step about to run: a bus-off whose recovery is
 * due by then ends (error-active, TEC 0). */
void hal_sim_set_time(hal_t *h, uint64_t t_us);

/* Fault can-bus-off: on = the controller goes bus-off now and stays so while
 * the cause lasts; off = the cause is gone, the recovery sequence starts
 * (HAL_SIM_CAN_RECOVERY_US). */
void hal_sim_can_bus_off(hal_t *h, bool on);

/* True when the controller can receive (not bus-off): frames that arrive
 * otherwise never reach the firmware. */
bool hal_sim_can_rx_ok(const hal_t *h);

/* True when the firmware's ESTOP filter routes id to its ESTOP FIFO: such a
 * frame goes to fw_can_estop_isr(), every other to fw_can_rx_isr(). */
bool hal_sim_is_estop(const hal_t *h, uint16_t id);

#endif /* DDRIVE_SIM_HAL_SIM_H */
