/* e2e.c - the E2E profile's receive check (alive counter, CRC, resynchronisation);
 * contract in e2e.h. */
#include "e2e.h"

#include "crc.h"

uint8_t e2e_crc(uint16_t id, const uint8_t *data, uint32_t len)
{
    const uint8_t id_le[2] = { (uint8_t)(id & 0xFFu), (uint8_t)(id >> 8) };
    return crc8_update(crc8_update(0u, id_le, 2u), data, len);
}

void e2e_reset(e2e_rx_t *rx)
{
    rx->seen = false;
    rx->sync = 0u;
}

e2e_result_t e2e_check(e2e_rx_t *rx, const hal_can_frame_t *f, uint8_t counter, uint32_t max_delta,
                       bool with_crc)
{
    if (with_crc) {
        const uint32_t n = f->dlc - 1u; /* the CRC is the last byte */
        if (e2e_crc(f->id, f->data, n) != f->data[n])
            return E2E_ERR_CRC; /* the counter may be corrupt too: keep the reference */
    }
    counter = (uint8_t)(counter & E2E_COUNTER_MASK);
    if (!rx->seen) { /* the first frame after boot or e2e_mode OFF */
        rx->seen = true;
        rx->last = counter;
        rx->sync = 0u;
        return E2E_OK;
    }
    const uint32_t delta = (uint32_t)(counter - rx->last) & E2E_COUNTER_MASK;
    if (delta == 0u)
        return E2E_ERR_REPEATED; /* never fresh: the reference stays */
    rx->last = counter;
    if (delta > max_delta) {
        rx->sync = E2E_SYNC_FRAMES; /* a loss: good frames must re-establish the sequence */
        return E2E_ERR_JUMP;
    }
    if (rx->sync != 0u && --rx->sync != 0u)
        return E2E_ERR_SYNC;
    return E2E_OK;
}
