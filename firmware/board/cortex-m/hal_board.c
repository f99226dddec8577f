/*
 * hal_board.c - hal.h on the Cortex-M board's registers (see board.h).
 *
 * Every register is reached through the pointers in struct hal, set once by
 * board_hal_init(); no function here keeps state of its own.
 */
#include <stddef.h>

#include "board.h"

/* ---------------------------------------------------------------- register map */

#define REG32(addr) ((volatile uint32_t *)(uintptr_t)(addr))

#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM1_BASE 0x40012C00u
#define TIM_CR1 (0x00u / 4u)
#define TIM_SMCR (0x08u / 4u)
#define TIM_CCMR1 (0x18u / 4u)
#define TIM_CCER (0x20u / 4u)
#define TIM_CNT (0x24u / 4u)
#define TIM_ARR (0x2Cu / 4u)
#define TIM_CCR1 (0x34u / 4u)
#define TIM_CCR2 (0x38u / 4u)
#define TIM_BDTR (0x44u / 4u)
#define TIM_CR1_CEN 0x0001u
#define TIM_SMCR_ENCODER_MODE3 0x0003u   /* count on both edges of both inputs */
#define TIM_CCMR1_PWM1_BOTH 0x6868u      /* PWM mode 1 with preload, channels 1 and 2 */
#define TIM_CCER_CC1E_CC2E 0x0011u
#define TIM_BDTR_MOE 0x8000u

#define GPIOB_BASE 0x48000400u
#define GPIO_BSRR (0x18u / 4u)
#define DIR_PIN_LEFT (1u << 12)          /* PB12: left H-bridge direction */
#define DIR_PIN_RIGHT (1u << 13)         /* PB13: right H-bridge direction */

#define ADC_BASE 0x40012400u
#define ADC_JDR1 (0x3Cu / 4u)            /* left motor current */
#define ADC_JDR2 (0x40u / 4u)            /* right motor current */
#define ADC_JDR3 (0x44u / 4u)            /* battery divider */
#define ADC_CODE_MASK 0x0FFFu            /* 12-bit conversions, right aligned */

#define CAN_BASE 0x40006400u
#define CAN_MCR (0x000u / 4u)            /* master control: ABOM */
#define CAN_TSR (0x008u / 4u)
#define CAN_RF0R (0x00Cu / 4u)
#define CAN_RF1R (0x010u / 4u)
#define CAN_IER (0x014u / 4u)
#define CAN_ESR (0x018u / 4u)            /* error status: EPVF, BOFF, TEC, REC */
#define CAN_TIR(n) ((0x180u + 0x10u * (n)) / 4u)
#define CAN_TDTR(n) ((0x184u + 0x10u * (n)) / 4u)
#define CAN_TDLR(n) ((0x188u + 0x10u * (n)) / 4u)
#define CAN_TDHR(n) ((0x18Cu + 0x10u * (n)) / 4u)
#define CAN_RI0R (0x1B0u / 4u)
#define CAN_RDT0R (0x1B4u / 4u)
#define CAN_RDL0R (0x1B8u / 4u)
#define CAN_RDH0R (0x1BCu / 4u)
#define CAN_FMR (0x200u / 4u)            /* filter master: FINIT */
#define CAN_FM1R (0x204u / 4u)           /* filter mode: 1 = identifier list */
#define CAN_FS1R (0x20Cu / 4u)           /* filter scale: 1 = 32-bit */
#define CAN_FFA1R (0x214u / 4u)          /* filter FIFO: 1 = FIFO 1 */
#define CAN_FA1R (0x21Cu / 4u)           /* filter active */
#define CAN_FR1(n) ((0x240u + 8u * (n)) / 4u)
#define CAN_FR2(n) ((0x244u + 8u * (n)) / 4u)
#define CAN_FMR_FINIT 0x01u
#define CAN_FILTER_ESTOP_BANK 1u         /* bank 0: mask 0, every frame to FIFO 0 */
#define CAN_TSR_TME0 (1u << 26)          /* transmit mailbox n empty: TME0 << n */
#define CAN_RF0R_FMP0 0x03u              /* frames pending in FIFO 0 */
#define CAN_RF0R_RFOM0 (1u << 5)         /* release the FIFO's output mailbox */
#define CAN_IER_FMPIE0 (1u << 1)         /* interrupt on a frame pending in FIFO 0 */
#define CAN_IER_FMPIE1 (1u << 4)         /* interrupt on a frame pending in FIFO 1 */
#define CAN_TIR_TXRQ 0x01u
#define CAN_MCR_ABOM (1u << 6)           /* leave bus-off by itself after 128 x 11 recessive bits */
#define CAN_ESR_EPVF (1u << 1)           /* error-passive */
#define CAN_ESR_BOFF (1u << 2)           /* bus-off */
#define CAN_XIR_STID_SHIFT 21u
#define CAN_RIR_IDE (1u << 2)            /* extended id: not ours (classic 11-bit only) */
#define CAN_RIR_RTR (1u << 1)            /* remote frame: not ours */
#define CAN_XDTR_DLC 0x0Fu

#define EEPROM_BASE 0x08080000u
#define FLASH_BASE_REGS 0x40022000u
#define FLASH_PECR (0x04u / 4u)
#define FLASH_PEKEYR (0x0Cu / 4u)
#define FLASH_SR (0x18u / 4u)
#define FLASH_PECR_PELOCK 0x01u
#define FLASH_PEKEY1 0x89ABCDEFu
#define FLASH_PEKEY2 0x02030405u
#define FLASH_SR_BSY 0x01u
#define FLASH_SR_ERRORS 0x00010F00u      /* NOTZEROERR, OPTVERR, SIZERR, PGAERR, WRPERR */
/* A data EEPROM byte takes at most 3.2 ms to program; at 32 MHz and a few
 * cycles per poll, this bound is well beyond that and still finite. */
#define FLASH_BUSY_POLLS 400000u

/* ---------------------------------------------------------------- init */

/* A timer as a free-running 16-bit quadrature counter (both channels, x4). */
static void encoder_timer_init(volatile uint32_t *tim)
{
    tim[TIM_ARR] = 0xFFFFu;
    tim[TIM_SMCR] = TIM_SMCR_ENCODER_MODE3;
    tim[TIM_CR1] = TIM_CR1_CEN;
}

void board_hal_init(hal_t *hal)
{
    volatile uint32_t *tim1 = REG32(TIM1_BASE);
    volatile uint32_t *tim2 = REG32(TIM2_BASE);
    volatile uint32_t *tim3 = REG32(TIM3_BASE);

    hal->enc_cnt[HAL_SIDE_LEFT] = &tim2[TIM_CNT];
    hal->enc_cnt[HAL_SIDE_RIGHT] = &tim3[TIM_CNT];
    hal->pwm_ccr[HAL_SIDE_LEFT] = &tim1[TIM_CCR1];
    hal->pwm_ccr[HAL_SIDE_RIGHT] = &tim1[TIM_CCR2];
    hal->dir_bsrr = &REG32(GPIOB_BASE)[GPIO_BSRR];
    hal->dir_pin[HAL_SIDE_LEFT] = DIR_PIN_LEFT;
    hal->dir_pin[HAL_SIDE_RIGHT] = DIR_PIN_RIGHT;
    hal->adc_current[HAL_SIDE_LEFT] = &REG32(ADC_BASE)[ADC_JDR1];
    hal->adc_current[HAL_SIDE_RIGHT] = &REG32(ADC_BASE)[ADC_JDR2];
    hal->adc_battery = &REG32(ADC_BASE)[ADC_JDR3];
    hal->can = REG32(CAN_BASE);
    hal->nvm = (volatile uint8_t *)(uintptr_t)EEPROM_BASE;
    hal->flash = REG32(FLASH_BASE_REGS);

    /* Encoders: free-running 16-bit quadrature counters. The right motor is
     * mounted mirrored; its channels are swapped on the board so that both
     * count up when their wheel rolls forward (hal.h). */
    encoder_timer_init(tim2);
    encoder_timer_init(tim3);

    /* PWM: 20 kHz, both channels at zero before the outputs are enabled. */
    tim1[TIM_ARR] = BOARD_PWM_PERIOD_COUNTS - 1u;
    tim1[TIM_CCR1] = 0u;
    tim1[TIM_CCR2] = 0u;
    tim1[TIM_CCMR1] = TIM_CCMR1_PWM1_BOTH;
    tim1[TIM_CCER] = TIM_CCER_CC1E_CC2E;
    tim1[TIM_BDTR] = TIM_BDTR_MOE;
    tim1[TIM_CR1] = TIM_CR1_CEN;

    /* CAN: interrupt on a pending received frame (the NVIC line is enabled
     * by main() once the firmware is initialised). */
    hal->can[CAN_IER] = CAN_IER_FMPIE0 | CAN_IER_FMPIE1;
    /* the ISO 11898-1 recovery in hardware: the firmware only watches ESR */
    hal->can[CAN_MCR] |= CAN_MCR_ABOM;
}

/* ---------------------------------------------------------------- sensors, PWM */

uint16_t hal_encoder_read(hal_t *hal, hal_side_t side)
{
    return (uint16_t)(*hal->enc_cnt[side] & 0xFFFFu);
}

void hal_pwm_set(hal_t *hal, hal_side_t side, int16_t duty_q15)
{
    /* |duty| in 0..32767; -32768 is clamped to full scale. */
    uint32_t mag = duty_q15 < 0 ? (uint32_t)(-(int32_t)duty_q15) : (uint32_t)duty_q15;
    if (mag > (uint32_t)HAL_PWM_DUTY_MAX_Q15) {
        mag = (uint32_t)HAL_PWM_DUTY_MAX_Q15;
    }
    /* duty x period / 2^15, rounded: 32767 maps to the full period. */
    uint32_t ccr = (mag * BOARD_PWM_PERIOD_COUNTS + 16384u) >> 15;
    uint32_t pin = hal->dir_pin[side];
    /* BSRR: low half sets a pin, high half resets it. Direction first, so
     * the bridge never drives the new magnitude the old way round. */
    *hal->dir_bsrr = duty_q15 < 0 ? pin : pin << 16;
    *hal->pwm_ccr[side] = ccr;
}

int32_t hal_current_read_ma(hal_t *hal, hal_side_t side)
{
    int32_t code = (int32_t)(*hal->adc_current[side] & ADC_CODE_MASK);
    /* the sense spans +-16.4 A, the trip may be set up to 30 A: a code at either
     * end of the ADC means at least that much, so it reads as over-range (hal.h) */
    if (code == 0 || code == (int32_t)ADC_CODE_MASK)
        return code == 0 ? -HAL_CURRENT_OVER_RANGE_MA : HAL_CURRENT_OVER_RANGE_MA;
    return (code - BOARD_CURRENT_ZERO_LSB) * BOARD_CURRENT_UA_PER_LSB / 1000;
}

uint32_t hal_battery_read_mv(hal_t *hal)
{
    uint32_t code = *hal->adc_battery & ADC_CODE_MASK;
    return code * BOARD_BATTERY_UV_PER_LSB / 1000u;
}

/* ---------------------------------------------------------------- CAN */

bool hal_can_send(hal_t *hal, const hal_can_frame_t *frame)
{
    volatile uint32_t *can = hal->can;
    uint32_t tsr = can[CAN_TSR];
    uint32_t mb;

    for (mb = 0; mb < 3u; mb++) {
        if ((tsr & (CAN_TSR_TME0 << mb)) != 0u) {
            break;
        }
    }
    if (mb == 3u || (can[CAN_ESR] & CAN_ESR_BOFF) != 0u) {
        return false; /* all three mailboxes busy, or bus-off */
    }
    uint32_t dlc = frame->dlc > 8u ? 8u : frame->dlc;
    const uint8_t *d = frame->data;
    can[CAN_TDTR(mb)] = dlc;
    can[CAN_TDLR(mb)] = (uint32_t)d[0] | (uint32_t)d[1] << 8 | (uint32_t)d[2] << 16 |
                        (uint32_t)d[3] << 24;
    can[CAN_TDHR(mb)] = (uint32_t)d[4] | (uint32_t)d[5] << 8 | (uint32_t)d[6] << 16 |
                        (uint32_t)d[7] << 24;
    can[CAN_TIR(mb)] = ((uint32_t)(frame->id & 0x7FFu) << CAN_XIR_STID_SHIFT) | CAN_TIR_TXRQ;
    return true;
}

hal_can_error_state_t hal_can_error_state(hal_t *hal)
{
    uint32_t esr = hal->can[CAN_ESR];
    if ((esr & CAN_ESR_BOFF) != 0u) {
        return HAL_CAN_BUS_OFF;
    }
    return (esr & CAN_ESR_EPVF) != 0u ? HAL_CAN_ERROR_PASSIVE : HAL_CAN_ERROR_ACTIVE;
}

void hal_can_estop_filter(hal_t *hal, uint16_t estop_a, uint16_t estop_b)
{
    volatile uint32_t *can = hal->can;
    const uint32_t bank = 1u << CAN_FILTER_ESTOP_BANK;

    /* Bank 0 masks nothing (every frame to FIFO 0); bank 1 lists the two ids
     * as 32-bit words with IDE = RTR = 0, so only classic data frames match.
     * A 32-bit list filter wins over a 32-bit mask filter, so an ESTOP goes to
     * FIFO 1 alone. */
    can[CAN_FMR] = CAN_FMR_FINIT;
    can[CAN_FM1R] = bank;
    can[CAN_FS1R] = bank | 1u;
    can[CAN_FFA1R] = bank;
    can[CAN_FR1(0)] = 0u;
    can[CAN_FR2(0)] = 0u;
    can[CAN_FR1(CAN_FILTER_ESTOP_BANK)] = (uint32_t)(estop_a & 0x7FFu) << CAN_XIR_STID_SHIFT;
    can[CAN_FR2(CAN_FILTER_ESTOP_BANK)] = (uint32_t)(estop_b & 0x7FFu) << CAN_XIR_STID_SHIFT;
    can[CAN_FA1R] = bank | 1u;
    can[CAN_FMR] = 0u;
}

bool board_can_rx1_pop(hal_t *hal)
{
    volatile uint32_t *can = hal->can;

    if ((can[CAN_RF1R] & CAN_RF0R_FMP0) == 0u) {
        return false;
    }
    can[CAN_RF1R] = CAN_RF0R_RFOM0; /* same bits as FIFO 0's */
    return true;
}

bool board_can_rx_pop(hal_t *hal, hal_can_frame_t *frame)
{
    volatile uint32_t *can = hal->can;

    for (;;) {
        if ((can[CAN_RF0R] & CAN_RF0R_FMP0) == 0u) {
            return false;
        }
        uint32_t rir = can[CAN_RI0R];
        uint32_t dtr = can[CAN_RDT0R];
        uint32_t lo = can[CAN_RDL0R];
        uint32_t hi = can[CAN_RDH0R];
        can[CAN_RF0R] = CAN_RF0R_RFOM0;
        if ((rir & (CAN_RIR_IDE | CAN_RIR_RTR)) != 0u) {
            continue; /* extended or remote frame: the protocol has none */
        }
        frame->id = (uint16_t)((rir >> CAN_XIR_STID_SHIFT) & 0x7FFu);
        frame->dlc = (uint8_t)(dtr & CAN_XDTR_DLC);
        for (unsigned i = 0; i < 4u; i++) {
            frame->data[i] = (uint8_t)(lo >> (8u * i));
            frame->data[4u + i] = (uint8_t)(hi >> (8u * i));
        }
        return true;
    }
}

/* ---------------------------------------------------------------- NVM */

uint32_t hal_nvm_size(hal_t *hal)
{
    (void)hal;
    return BOARD_NVM_SIZE;
}

bool hal_nvm_read(hal_t *hal, uint32_t addr, void *buf, uint32_t len)
{
    uint8_t *dst = buf;

    if (addr > BOARD_NVM_SIZE || len > BOARD_NVM_SIZE - addr) {
        return false;
    }
    for (uint32_t i = 0; i < len; i++) {
        dst[i] = hal->nvm[addr + i];
    }
    return true;
}

/* Wait for the flash interface to finish; false on a timeout or an error
 * flag (which is then cleared, write-1-to-clear). */
static bool flash_wait(volatile uint32_t *flash)
{
    uint32_t polls = FLASH_BUSY_POLLS;
    while ((flash[FLASH_SR] & FLASH_SR_BSY) != 0u) {
        if (--polls == 0u) {
            return false;
        }
    }
    uint32_t err = flash[FLASH_SR] & FLASH_SR_ERRORS;
    if (err != 0u) {
        flash[FLASH_SR] = err;
        return false;
    }
    return true;
}

bool hal_nvm_write(hal_t *hal, uint32_t addr, const void *buf, uint32_t len)
{
    volatile uint32_t *flash = hal->flash;
    const uint8_t *src = buf;
    bool ok = true;

    if (addr > BOARD_NVM_SIZE || len > BOARD_NVM_SIZE - addr) {
        return false;
    }
    /* Unlock the data EEPROM (PELOCK clears after the two-key sequence). */
    if ((flash[FLASH_PECR] & FLASH_PECR_PELOCK) != 0u) {
        flash[FLASH_PEKEYR] = FLASH_PEKEY1;
        flash[FLASH_PEKEYR] = FLASH_PEKEY2;
    }
    /* Byte by byte, in order (hal.h): a failure leaves a prefix written. */
    for (uint32_t i = 0; i < len && ok; i++) {
        hal->nvm[addr + i] = src[i];
        ok = flash_wait(flash);
    }
    flash[FLASH_PECR] = FLASH_PECR_PELOCK;
    return ok;
}
