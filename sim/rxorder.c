/* rxorder.c - a step's frames to the firmware in bus order (see rxorder.h). */
#include "rxorder.h"

#include <string.h>

void rxorder_init(rxorder_t *ro)
{
    memset(ro, 0, sizeof *ro);
}

/* a after b, free-running counters */
static bool after(uint32_t a, uint32_t b)
{
    return (int32_t)(a - b) > 0;
}

int rxorder_step(rxorder_t *ro, const rxorder_io_t *io, uint32_t max_ordinary)
{
    /* 1. the ESTOP FIFO: what it holds tells how far the ordinary stream must be read */
    hal_can_frame_t fifo[RXORDER_ESTOP_PER_STEP_MAX];
    uint32_t nfifo = 0;
    int k = 0;
    const uint32_t fifo0 = ro->seen_fifo;
    while (io->recv_estop && nfifo < RXORDER_ESTOP_PER_STEP_MAX &&
           (k = io->recv_estop(io->ctx, &fifo[nfifo])) == 1) {
        nfifo++;
        ro->seen_fifo++;
    }
    int rc = k < 0 ? -1 : 0;

    /* 2. the ordinary stream in order, on past the bound while an ESTOP lies ahead */
    uint32_t ordinary = 0, extra = 0, estops = 0;
    hal_can_frame_t f;
    bool drained = false;
    for (;;) {
        const bool wanted = after(ro->seen_fifo, ro->delivered);
        if (ordinary >= max_ordinary && !(wanted && extra < RXORDER_CATCH_UP_MAX))
            break;
        if (estops >= RXORDER_ESTOP_PER_STEP_MAX)
            break; /* an ESTOP flood: the rest next step */
        k = io->recv(io->ctx, &f);
        if (k <= 0) {
            drained = k == 0 && io->empty_is_drained;
            if (k < 0)
                rc = -1;
            break;
        }
        if (io->is_estop(io->ctx, f.id)) {
            estops++;
            ro->seen_ordinary++;
            if (after(ro->seen_ordinary, ro->delivered)) {
                ro->delivered = ro->seen_ordinary;
                io->deliver(io->ctx, &f, true);
            } /* else delivered already, from the FIFO */
            continue;
        }
        if (ordinary >= max_ordinary)
            extra++;
        else
            ordinary++;
        io->deliver(io->ctx, &f, false);
    }

    /* 3. ESTOPs of the FIFO whose copy was not met: after every frame of the step */
    for (uint32_t i = 0; i < nfifo; i++) {
        if (after(fifo0 + i + 1u, ro->delivered)) {
            ro->delivered = fifo0 + i + 1u;
            io->deliver(io->ctx, &fifo[i], true);
        }
    }
    if (drained && after(ro->seen_fifo, ro->seen_ordinary))
        ro->seen_ordinary = ro->seen_fifo; /* the copies were dropped: none will come */
    return rc;
}
