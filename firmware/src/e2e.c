/* e2e.c - alive counter and CRC check of protected frames; contract in e2e.h. */
#include "e2e.h"

#include "crc.h"

uint8_t e2e_crc(uint16_t id, const uint8_t *data, uint32_t len)
{
    const uint8_t id_le[2] = { (uint8_t)(id & 0xFFu), (uint8_t)(id >> 8) };
    return crc8_update(crc8_update(0u, id_le, 2u), data, len);
}

e2e_result_t e2e_check(e2e_rx_t *rx, const hal_can_frame_t *f, uint8_t counter, uint32_t max_delta)
{
    const uint32_t n = f->dlc - 1u; /* the CRC is the last byte */
    if (e2e_crc(f->id, f->data, n) != f->data[n])
        return E2E_ERR_CRC; /* the counter may be corrupt too: keep the reference */
    const uint32_t delta = (uint32_t)(counter - rx->last) & E2E_COUNTER_MASK;
    const bool first = !rx->seen;
    if (!first && delta == 0u)
        return E2E_ERR_REPEATED;
    rx->last = (uint8_t)(counter & E2E_COUNTER_MASK);
    rx->seen = true;
    return first || delta <= max_delta ? E2E_OK : E2E_ERR_JUMP;
}
