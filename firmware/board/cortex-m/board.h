/*
 * board.h - the Cortex-M board: a fictional STM32-class part (64 KiB flash at
 * 0x08000000, 8 KiB RAM at 0x20000000, as an STM32L053 or a small STM32F0),
 * with peripherals at the addresses their STM32 counterparts use:
 *   TIM2/TIM3 (0x40000000/0x40000400) encoder counters, CNT at +0x24;
 *   TIM1 (0x40012C00) PWM, CCR1/CCR2 at +0x34/+0x38, direction pins on GPIOB;
 *   ADC (0x40012400) injected channels: left/right current, battery;
 *   bxCAN (0x40006400) transmit mailboxes, receive FIFO 0 (every frame)
 *   and FIFO 1 (the ESTOP ids, through filter bank 1);
 *   byte-programmable data EEPROM (0x08080000, 2 KiB, as on STM32L0)
 *   behind the flash interface (0x40022000).
 * Nothing here needs the real chip: the code must compile and link, and would
 * run on a part with this register map.
 *
 * struct hal (hal.h's opaque hal_t) is defined here so main.c can own the one
 * instance. Only main.c and hal_board.c include this file.
 */
#ifndef DDRIVE_BOARD_H
#define DDRIVE_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

#define BOARD_CPU_HZ 32000000u                   /* core clock */
#define BOARD_SYSTICK_HZ 1000u                   /* SysTick interrupt rate: one per control step */
#define BOARD_PWM_PERIOD_COUNTS 1600u            /* TIM1 ARR + 1: 20 kHz PWM at 32 MHz */
#define BOARD_NVM_SIZE 2048u                     /* bytes of data EEPROM */
#define BOARD_CAN_RX_IRQN 20u                    /* NVIC line of the CAN FIFO 0 interrupt */
#define BOARD_CAN_RX1_IRQN 21u                   /* NVIC line of the CAN FIFO 1 (ESTOP) interrupt */

/* Current sense: an INA-style amplifier centred at mid-scale of the 12-bit
 * ADC; BOARD_CURRENT_UA_PER_LSB microamps per count (±16.4 A full scale). */
#define BOARD_CURRENT_ZERO_LSB 2048
#define BOARD_CURRENT_UA_PER_LSB 8000
/* Battery divider: 3.3 V full scale behind 1:17.5, 14.1 mV per count, as
 * BOARD_BATTERY_UV_PER_LSB microvolts (60 V full scale would need 1:18.2). */
#define BOARD_BATTERY_UV_PER_LSB 14100u

struct hal {
    volatile uint32_t *enc_cnt[HAL_SIDE_COUNT];   /* TIMx->CNT, low 16 bits count */
    volatile uint32_t *pwm_ccr[HAL_SIDE_COUNT];   /* TIM1->CCRx */
    volatile uint32_t *dir_bsrr;                  /* GPIOB->BSRR: direction pins */
    uint32_t dir_pin[HAL_SIDE_COUNT];             /* GPIOB pin mask per side */
    volatile uint32_t *adc_current[HAL_SIDE_COUNT]; /* ADC->JDR1/JDR2 */
    volatile uint32_t *adc_battery;               /* ADC->JDR3 */
    volatile uint32_t *can;                       /* bxCAN register block */
    volatile uint8_t *nvm;                        /* data EEPROM, byte-addressable */
    volatile uint32_t *flash;                     /* flash interface register block */
};

/* Point *hal at the board's registers and bring the peripherals into their
 * idle state (PWM zero, CAN receive interrupt enabled at the CAN block).
 * Called once from main() before fw_init(). */
void board_hal_init(hal_t *hal);

/* From the CAN receive interrupt: move the oldest frame of receive FIFO 0
 * into *frame and release it. Returns false when the FIFO is empty. */
bool board_can_rx_pop(hal_t *hal, hal_can_frame_t *frame);

/* From the CAN FIFO 1 interrupt: release its oldest frame (an ESTOP: the
 * filter passes nothing else, so its contents do not matter). Returns false
 * when the FIFO is empty. */
bool board_can_rx1_pop(hal_t *hal);

#endif /* DDRIVE_BOARD_H */
