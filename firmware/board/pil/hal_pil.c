/*
 * hal_pil.c - hal.h over the PIL channel (docs/pil.md): the sensors read what
 * this step's STEP message carried, the PWM duty goes back in DONE, and the
 * calls whose answer the simulator alone knows (NVM, and CAN sends while the
 * bus can refuse them) are asked over the channel, one round trip each.
 */
#include <stddef.h>

#include "board.h"

static uint8_t reply_buf[PIL_PAYLOAD_MAX] __attribute__((aligned(4)));

void board_hal_init(hal_t *hal)
{
    __builtin_memset(hal, 0, sizeof *hal);
}

__attribute__((noreturn)) void board_fatal(pil_fault_t *f)
{
    f->stack_used = board_stack_used();
    chan_put(PIL_MSG_FAULT, f, sizeof *f, NULL, 0);
    chan_flush();
    chan_exit(false);
}

/* Send one message and wait for its REPLY; data (dlen bytes) follows the reply. */
static pil_reply_t ask(uint16_t type, const void *a, uint32_t alen, const void *b, uint32_t blen,
                       void *data, uint32_t dlen)
{
    pil_hdr_t h;
    pil_reply_t r;
    chan_put(type, a, alen, b, blen);
    chan_get(&h, reply_buf);
    if (h.type != PIL_MSG_REPLY || h.len != sizeof r + dlen) {
        pil_fault_t f = { .kind = PIL_FAULT_PROTOCOL, .pc = h.type, .lr = h.len };
        board_fatal(&f);
    }
    __builtin_memcpy(&r, reply_buf, sizeof r);
    if (dlen > 0u) {
        __builtin_memcpy(data, reply_buf + sizeof r, dlen);
    }
    return r;
}

uint16_t hal_encoder_read(hal_t *hal, hal_side_t side)
{
    return hal->in.encoder[side];
}

void hal_pwm_set(hal_t *hal, hal_side_t side, int16_t duty_q15)
{
    hal->duty_q15[side] = duty_q15;
}

int32_t hal_current_read_ma(hal_t *hal, hal_side_t side)
{
    return hal->in.current_ma[side];
}

uint32_t hal_battery_read_mv(hal_t *hal)
{
    return hal->in.battery_mv;
}

void board_hal_flush_tx(hal_t *hal)
{
    if (hal->tx_count > 0u) {
        chan_put(PIL_MSG_TX, &hal->tx_count, sizeof hal->tx_count, hal->tx,
                 hal->tx_count * (uint32_t)sizeof hal->tx[0]);
        hal->tx_count = 0;
    }
}

bool hal_can_send(hal_t *hal, const hal_can_frame_t *frame)
{
    if (hal->in.tx_mode == PIL_TX_BATCH) {
        if (hal->tx_count == PIL_TX_BATCH_MAX) {
            board_hal_flush_tx(hal);
        }
        hal->tx[hal->tx_count++] = *frame;
        return true;
    }
    board_hal_flush_tx(hal);
    pil_reply_t r = ask(PIL_MSG_SEND, frame, sizeof *frame, NULL, 0, NULL, 0);
    hal->can_state = (uint8_t)r.can_state;
    return r.ok != 0u;
}

hal_can_error_state_t hal_can_error_state(hal_t *hal)
{
    return (hal_can_error_state_t)hal->can_state;
}

void hal_can_estop_filter(hal_t *hal, uint16_t estop_a, uint16_t estop_b)
{
    const uint16_t ids[2] = { estop_a, estop_b };
    board_hal_flush_tx(hal);
    chan_put(PIL_MSG_ESTOP_FILTER, ids, sizeof ids, NULL, 0);
}

uint32_t hal_nvm_size(hal_t *hal)
{
    return hal->in.nvm_size;
}

bool hal_nvm_read(hal_t *hal, uint32_t addr, void *buf, uint32_t len)
{
    uint8_t *dst = buf;
    board_hal_flush_tx(hal);
    do {
        pil_nvm_t q = { .addr = addr, .len = len > PIL_NVM_CHUNK ? PIL_NVM_CHUNK : len };
        /* the simulator answers no data when it refuses */
        pil_hdr_t h;
        pil_reply_t r;
        chan_put(PIL_MSG_NVM_READ, &q, sizeof q, NULL, 0);
        chan_get(&h, reply_buf);
        __builtin_memcpy(&r, reply_buf, sizeof r);
        if (h.type != PIL_MSG_REPLY || h.len != sizeof r + (r.ok ? q.len : 0u)) {
            pil_fault_t f = { .kind = PIL_FAULT_PROTOCOL, .pc = h.type, .lr = h.len };
            board_fatal(&f);
        }
        if (!r.ok) {
            return false;
        }
        __builtin_memcpy(dst, reply_buf + sizeof r, q.len);
        dst += q.len;
        addr += q.len;
        len -= q.len;
    } while (len > 0u);
    return true;
}

bool hal_nvm_write(hal_t *hal, uint32_t addr, const void *buf, uint32_t len)
{
    const uint8_t *src = buf;
    board_hal_flush_tx(hal);
    do {
        pil_nvm_t q = { .addr = addr, .len = len > PIL_NVM_CHUNK ? PIL_NVM_CHUNK : len };
        pil_reply_t r = ask(PIL_MSG_NVM_WRITE, &q, sizeof q, src, q.len, NULL, 0);
        if (!r.ok) {
            return false; /* a prefix may be written: hal.h's torn write */
        }
        src += q.len;
        addr += q.len;
        len -= q.len;
    } while (len > 0u);
    return true;
}
