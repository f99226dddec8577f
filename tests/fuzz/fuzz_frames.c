/*
 * fuzz_frames.c - libFuzzer target: the whole firmware (fw.h) driven by a
 * sequence of received CAN frames, time steps and sensor changes, against
 * the fake HAL (tests/unit/fake_hal.h).
 *
 * Input: one byte choosing the start time t0, then records to the end of the
 * input (a record cut short by the end is dropped). Multi-byte fields are
 * little-endian. tests/fuzz/gen_fuzz_seeds.py writes this format.
 *
 *   byte 0       t0: s < 128: t0 = 0xFFFFFFFF - s x 31250 us, so the 32-bit
 *                microsecond clock wraps within the first 4 s; s >= 128:
 *                t0 = (s - 128) x 0x02000000 + 1 (anywhere in the range)
 *   0x00..0x3F   STEP     (tag + 1) control steps, FW_STEP_PERIOD_US apart
 *   0x40..0x4F   FRAME    dlc = min(tag & 0x0F, 8); then id (2 bytes,
 *                         & 0x7FF), then dlc data bytes: fw_can_rx_isr()
 *   0x50..0x5F   BURST    the last FRAME again, 4 x ((tag & 0x0F) + 1) times
 *                         (overruns the receive queue)
 *   0x60..0x7F   GAP      the clock jumps (tag & 0x1F) + 1 ms with no step
 *                         (a stalled main loop)
 *   0x80, 0x81   ENC_RATE left, right: int8, counts added to that encoder
 *                         register before every step (wheel motion)
 *   0x82, 0x83   CURRENT  left, right: int16, motor current, mA
 *   0x84         BATTERY  uint16, battery voltage, mV
 *   0x85         TX_FULL  1 byte, bit 0: the CAN transmit mailboxes are full
 *   0x86, 0x87   ENC_JUMP left, right: int16, added once to the register
 *   0x88         RESTART  power cycle: fake HAL reset except the NVM and the
 *                         sensor inputs, fw_init() again at the current time
 *   0x89..0xFF   one control step
 * At most FUZZ_FRAMES_MAX_STEPS steps run per input (the rest is ignored).
 *
 * Invariants, checked after fw_init and after every fw_step (abort() after a
 * line on stderr, so libFuzzer reports the input):
 *   - no crash, no ASan/UBSan report (the build makes them fatal);
 *   - state is 1..5 (never BOOT after init);
 *   - while the state is neither ACTIVE nor CALIBRATING (docs/calibration.md) the last PWM duty the fake recorded on
 *     both sides is 0, and the commanded voltages in fw_get_status are 0;
 *     every duty is within +-HAL_PWM_DUTY_MAX_Q15;
 *   - latched faults only in FAULT or ESTOP; IDLE and ACTIVE have none;
 *   - an ESTOP (id 0x000, or this node's, any DLC) among the frames the
 *     receive queue accepted before a step, not followed by this node's
 *     CLEAR_FAULTS, leaves the state ESTOP after that step (docs/firmware.md §2: zero
 *     voltage in the same control step);
 *   - the heading stays in (-pi, pi];
 *   - every frame sent has an 11-bit id and DLC <= 8; its id is this node's
 *     and a robot->host message, with exactly the DLC its DBC entry gives;
 *   - HEARTBEAT: state, faults and warnings are those of fw_get_status after
 *     the step (RX_OVERRUN aside: the heartbeat clears it); the counter is
 *     the previous heartbeat's + 1 (mod 256); RX_OVERRUN is set exactly when
 *     the receive queue dropped a frame (more than CANQ_CAPACITY between two
 *     steps) since the previous heartbeat. Both counter and RX_OVERRUN are
 *     checked except across a restart or a step with the transmit mailboxes
 *     full (a heartbeat may have been lost there).
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "canq.h"
#include "ddrive_can.h"
#include "fake_hal.h"
#include "fw.h"

#ifndef FUZZ_FRAMES_MAX_STEPS
#define FUZZ_FRAMES_MAX_STEPS 3000u /* 3 s of firmware time per input */
#endif

#define STATE_BOOT 0u
#define STATE_IDLE 1u
#define STATE_ACTIVE 2u
#define STATE_FAULT 3u
#define STATE_ESTOP 4u
#define STATE_CALIBRATING 5u
#define WARN_RX_OVERRUN 0x04u
#define THETA_MAX_URAD 3141593 /* pi, rounded up: the status heading is in (-pi, pi] */

#define MSG(name) (DDRIVE_CAN_##name##_FRAME_ID & 0x1Fu)
#define MSG_ESTOP MSG(ESTOP)
#define MSG_CLEAR_FAULTS MSG(CLEAR_FAULTS)

#define CHECK(cond, ...)                                                       \
    do {                                                                       \
        if (!(cond)) {                                                         \
            fprintf(stderr, "fuzz_frames: invariant failed at step %u (t=%lu us): %s: ", \
                    (unsigned)fz.steps, (unsigned long)fz.now_us, #cond);      \
            fprintf(stderr, __VA_ARGS__);                                      \
            fprintf(stderr, "\n");                                             \
            abort();                                                           \
        }                                                                      \
    } while (0)

/* The robot->host messages and the DLC of each (the generated codec's). */
static const struct {
    uint8_t msg;
    uint8_t dlc;
} tx_msgs[] = {
    {MSG(HEARTBEAT), DDRIVE_CAN_HEARTBEAT_LENGTH},
    {MSG(PARAM_RESPONSE), DDRIVE_CAN_PARAM_RESPONSE_LENGTH},
    {MSG(ODOM_POSE), DDRIVE_CAN_ODOM_POSE_LENGTH},
    {MSG(ODOM_TWIST), DDRIVE_CAN_ODOM_TWIST_LENGTH},
    {MSG(WHEEL_STATE), DDRIVE_CAN_WHEEL_STATE_LENGTH},
    {MSG(POWER_STATE), DDRIVE_CAN_POWER_STATE_LENGTH},
    {MSG(CALIB_STATUS), DDRIVE_CAN_CALIB_STATUS_LENGTH},
    {MSG(GOAL_STATUS), DDRIVE_CAN_GOAL_STATUS_LENGTH},
    {MSG(ALIVE_COUNTERS), DDRIVE_CAN_ALIVE_COUNTERS_LENGTH},
};

static struct {
    hal_t hal;
    fw_t fw;
    uint32_t now_us;             /* the clock handed to the firmware */
    uint32_t steps;              /* fw_step calls this input */
    uint8_t node;                /* node id in force (fw_get_status) */
    int8_t enc_rate[HAL_SIDE_COUNT]; /* counts per step */
    hal_can_frame_t last;        /* the last FRAME record */
    bool have_last;
    uint32_t pushed;             /* frames handed to fw_can_rx_isr since the last step */
    bool estop_pending;          /* an accepted ESTOP not followed by CLEAR_FAULTS */
    bool hb_seen;                /* a heartbeat since the last (re)start */
    uint8_t hb_counter;          /* its counter */
    bool hb_gap_ok;              /* a heartbeat may have been lost since then */
    bool dropped;                /* the receive queue dropped a frame since the last heartbeat */
} fz;

static void check_status(void)
{
    fw_status_t st;
    fw_get_status(&fz.fw, &st);
    fz.node = st.node_id;

    CHECK(st.state >= STATE_IDLE && st.state <= STATE_CALIBRATING, "state %u", st.state);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        int16_t duty = fz.hal.pwm_duty_q15[s];
        CHECK(duty >= -HAL_PWM_DUTY_MAX_Q15 && duty <= HAL_PWM_DUTY_MAX_Q15, "side %d duty %d", s,
              duty);
        /* CLEAR_FAULTS' pulse test (proof.h, docs/protocol.md "Clearing a fault"): in FAULT,
         * on a wheel whose drive fault (ENCODER_*, OVERCURRENT_*) it tests, at most V_test
         * either way */
        if (st.state == STATE_FAULT && proof_running(&fz.fw.proof)) {
            const long v_test_mv = (long)(((int64_t)fz.fw.proof_cfg.volt_v * 1000) >> 16) + 1;
            const uint8_t drive = (uint8_t)((SAFETY_FAULT_ENCODER_LEFT | SAFETY_FAULT_OVERCURRENT_LEFT) << s);
            CHECK(duty == 0 || (st.faults & drive) != 0u,
                  "motor %d driven (duty %d) in FAULT 0x%02x by the pulse test", s, duty, st.faults);
            CHECK(labs((long)st.voltage_mv[s]) <= v_test_mv, "motor %d pulse %ld mV > V_test %ld mV", s,
                  (long)st.voltage_mv[s], v_test_mv);
        } else if (st.state != STATE_ACTIVE && st.state != STATE_CALIBRATING) {
            CHECK(duty == 0, "motor %d driven (duty %d) in state %u", s, duty, st.state);
            CHECK(st.voltage_mv[s] == 0, "motor %d voltage %ld mV in state %u", s,
                  (long)st.voltage_mv[s], st.state);
        }
    }
    if (st.faults != 0u) {
        CHECK(st.state == STATE_FAULT || st.state == STATE_ESTOP, "faults 0x%02x in state %u",
              st.faults, st.state);
    }
    CHECK(st.theta_urad > -THETA_MAX_URAD && st.theta_urad <= THETA_MAX_URAD, "theta %ld urad",
          (long)st.theta_urad);
    if (fz.estop_pending) {
        CHECK(st.state == STATE_ESTOP, "ESTOP received before the step, state %u after it",
              st.state);
    }

    /* the frames this step sent */
    for (uint32_t i = 0; i < fz.hal.can_log_count; i++) {
        const hal_can_frame_t *f = &fz.hal.can_log[i];
        CHECK(f->id <= 0x7FFu, "sent id 0x%x is not 11-bit", f->id);
        CHECK(f->dlc <= 8u, "sent id 0x%03x with DLC %u", f->id, f->dlc);
        CHECK((f->id >> 5) == fz.node, "sent id 0x%03x, node in force %u", f->id, fz.node);
        uint8_t msg = (uint8_t)(f->id & 0x1Fu);
        size_t k = 0;
        while (k < sizeof tx_msgs / sizeof tx_msgs[0] && tx_msgs[k].msg != msg) {
            k++;
        }
        CHECK(k < sizeof tx_msgs / sizeof tx_msgs[0], "sent id 0x%03x: not a robot->host message",
              f->id);
        CHECK(f->dlc == tx_msgs[k].dlc, "sent id 0x%03x with DLC %u, the DBC says %u", f->id,
              f->dlc, tx_msgs[k].dlc);
        if (msg == MSG(HEARTBEAT)) {
            struct ddrive_can_heartbeat_t hb;
            CHECK(ddrive_can_heartbeat_unpack(&hb, f->data, f->dlc) == 0, "heartbeat unpack");
            CHECK(hb.state == st.state, "heartbeat state %u, status %u", hb.state, st.state);
            CHECK(hb.faults == st.faults, "heartbeat faults 0x%02x, status 0x%02x", hb.faults,
                  st.faults);
            CHECK((hb.warnings & ~WARN_RX_OVERRUN) == (st.warnings & ~WARN_RX_OVERRUN),
                  "heartbeat warnings 0x%02x, status 0x%02x", hb.warnings, st.warnings);
            if (fz.hb_seen && !fz.hb_gap_ok) {
                CHECK(hb.counter == (uint8_t)(fz.hb_counter + 1u),
                      "heartbeat counter %u after %u", hb.counter, fz.hb_counter);
            }
            if (!fz.hb_gap_ok) {
                CHECK(((hb.warnings & WARN_RX_OVERRUN) != 0u) == fz.dropped,
                      "heartbeat RX_OVERRUN %u, frames dropped since the last one: %s",
                      (hb.warnings & WARN_RX_OVERRUN) != 0u, fz.dropped ? "yes" : "no");
            }
            fz.dropped = false;
            fz.hb_seen = true;
            fz.hb_counter = hb.counter;
            fz.hb_gap_ok = false;
        }
    }
    CHECK(fz.hal.can_log_lost == 0u, "harness: send log overflowed");
    fake_hal_can_clear(&fz.hal);
    if (fz.hal.can_tx_full) {
        fz.hb_gap_ok = true; /* a heartbeat of the next step may be lost, counter still advances */
    }
}

static void step(void)
{
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        fz.hal.encoder[s] = (uint16_t)(fz.hal.encoder[s] + (uint16_t)(int16_t)fz.enc_rate[s]);
    }
    fz.now_us += FW_STEP_PERIOD_US;
    fw_step(&fz.fw, fz.now_us);
    fz.steps++;
    check_status();
    fw_background(&fz.fw); /* between steps, as the board's main loop (a pending SAVE) */
    fz.pushed = 0;
    fz.estop_pending = false;
}

static void push(const hal_can_frame_t *f)
{
    bool accepted = fz.pushed < CANQ_CAPACITY; /* the queue drains fully every step */
    fw_can_rx_isr(&fz.fw, f);
    fz.pushed++;
    if (!accepted) {
        fz.dropped = true;
        return;
    }
    uint8_t node = (uint8_t)(f->id >> 5), msg = (uint8_t)(f->id & 0x1Fu);
    if (f->id == 0u || (node == fz.node && msg == MSG_ESTOP)) {
        fz.estop_pending = true;
    } else if (node == fz.node && msg == MSG_CLEAR_FAULTS && f->dlc == DDRIVE_CAN_CLEAR_FAULTS_LENGTH) {
        fz.estop_pending = false;
    }
}

static void start(void)
{
    fw_init(&fz.fw, &fz.hal, fz.now_us, 0);
    fz.pushed = 0;
    fz.estop_pending = false;
    fz.hb_seen = false;
    fz.hb_gap_ok = false;
    fz.dropped = false;
    fw_status_t st;
    fw_get_status(&fz.fw, &st);
    CHECK(st.state == STATE_IDLE, "state %u after fw_init", st.state);
    check_status();
}

static void restart(void)
{
    static uint8_t nvm[FAKE_HAL_NVM_SIZE];
    uint16_t enc[HAL_SIDE_COUNT] = {fz.hal.encoder[0], fz.hal.encoder[1]};
    int32_t cur[HAL_SIDE_COUNT] = {fz.hal.current_ma[0], fz.hal.current_ma[1]};
    uint32_t bat = fz.hal.battery_mv;

    memcpy(nvm, fz.hal.nvm, sizeof nvm);
    fake_hal_init(&fz.hal);
    memcpy(fz.hal.nvm, nvm, sizeof nvm);
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        fz.hal.encoder[s] = enc[s];
        fz.hal.current_ma[s] = cur[s];
    }
    fz.hal.battery_mv = bat;
    start();
}

static uint16_t rd16(const uint8_t *b)
{
    return (uint16_t)(b[0] | (uint16_t)b[1] << 8);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1u) {
        return 0;
    }
    memset(&fz, 0, sizeof fz);
    fake_hal_init(&fz.hal);
    uint8_t s0 = data[0];
    fz.now_us = s0 < 128u ? 0xFFFFFFFFu - (uint32_t)s0 * 31250u
                          : (uint32_t)(s0 - 128u) * 0x02000000u + 1u;
    start();

    size_t i = 1;
    while (i < size && fz.steps < FUZZ_FRAMES_MAX_STEPS) {
        uint8_t tag = data[i++];
        size_t left = size - i;
        if (tag <= 0x3Fu) {
            for (unsigned n = 0; n <= tag && fz.steps < FUZZ_FRAMES_MAX_STEPS; n++) {
                step();
            }
        } else if (tag <= 0x4Fu) {
            hal_can_frame_t f;
            memset(&f, 0, sizeof f);
            f.dlc = (uint8_t)((tag & 0x0Fu) > 8u ? 8u : (tag & 0x0Fu));
            if (left < 2u + f.dlc) {
                break;
            }
            f.id = (uint16_t)(rd16(&data[i]) & 0x7FFu);
            memcpy(f.data, &data[i + 2u], f.dlc);
            i += 2u + f.dlc;
            fz.last = f;
            fz.have_last = true;
            push(&f);
        } else if (tag <= 0x5Fu) {
            unsigned n = 4u * ((tag & 0x0Fu) + 1u);
            for (unsigned k = 0; fz.have_last && k < n; k++) {
                push(&fz.last);
            }
        } else if (tag <= 0x7Fu) {
            fz.now_us += ((uint32_t)(tag & 0x1Fu) + 1u) * 1000u;
        } else if (tag <= 0x81u) {
            if (left < 1u) {
                break;
            }
            fz.enc_rate[tag & 1u] = (int8_t)data[i++];
        } else if (tag <= 0x83u) {
            if (left < 2u) {
                break;
            }
            fz.hal.current_ma[tag & 1u] = (int16_t)rd16(&data[i]);
            i += 2u;
        } else if (tag == 0x84u) {
            if (left < 2u) {
                break;
            }
            fz.hal.battery_mv = rd16(&data[i]);
            i += 2u;
        } else if (tag == 0x85u) {
            if (left < 1u) {
                break;
            }
            fz.hal.can_tx_full = (data[i++] & 1u) != 0u;
            if (fz.hal.can_tx_full) {
                fz.hb_gap_ok = true;
            }
        } else if (tag <= 0x87u) {
            if (left < 2u) {
                break;
            }
            fz.hal.encoder[tag & 1u] = (uint16_t)(fz.hal.encoder[tag & 1u] + rd16(&data[i]));
            i += 2u;
        } else if (tag == 0x88u) {
            restart();
        } else {
            step();
        }
    }
    return 0;
}
