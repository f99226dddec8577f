/*
 * test_rxorder.c - sim/rxorder.c: a step's frames reach the firmware in bus
 * order, ESTOPs included, each ESTOP once, whichever of the two streams (the
 * ordinary socket, the ESTOP FIFO) shows it first; then the same through the
 * firmware itself (libfw on the fake HAL): CLEAR_FAULTS then ESTOP in one step
 * leaves the robot in ESTOP (issue 22, defect 10).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "fake_hal.h"
#include "fw.h"
#include "rxorder.h"

#define NODE 1u
#define ID(msg) ((uint16_t)((NODE << 5) | (msg)))
#define ESTOP_ID ID(0x00)
#define CLEAR_ID ID(0x03)
#define MAXF 64u

/* Two streams of one bus and what was delivered, in order. */
typedef struct {
    hal_can_frame_t bus[MAXF];   /* the ordinary stream: every frame */
    unsigned nbus, bus_next;
    hal_can_frame_t fifo[MAXF];  /* the ESTOP FIFO */
    unsigned nfifo, fifo_next;
    uint16_t got[MAXF];          /* ids delivered */
    bool got_estop[MAXF];        /* ... and through which interrupt */
    unsigned ngot;
    fw_t *fw;                    /* when set, delivered to the firmware too */
} rig_t;

static int rig_recv(void *ctx, hal_can_frame_t *f)
{
    rig_t *r = ctx;
    if (r->bus_next == r->nbus)
        return 0;
    *f = r->bus[r->bus_next++];
    return 1;
}

static int rig_recv_estop(void *ctx, hal_can_frame_t *f)
{
    rig_t *r = ctx;
    if (r->fifo_next == r->nfifo)
        return 0;
    *f = r->fifo[r->fifo_next++];
    return 1;
}

static bool rig_is_estop(void *ctx, uint16_t id)
{
    (void)ctx;
    return id == ESTOP_ID || id == 0x000;
}

static void rig_deliver(void *ctx, const hal_can_frame_t *f, bool estop)
{
    rig_t *r = ctx;
    assert_true(r->ngot < MAXF);
    r->got[r->ngot] = f->id;
    r->got_estop[r->ngot++] = estop;
    if (r->fw && estop)
        fw_can_estop_isr(r->fw);
    else if (r->fw)
        fw_can_rx_isr(r->fw, f);
}

/* A frame arrives on the bus: the ordinary stream has it, and the FIFO too
 * when it is an ESTOP id (unless fifo_too is false: not yet read there). */
static void arrive(rig_t *r, uint16_t id, bool fifo_too)
{
    hal_can_frame_t f = { .id = id, .dlc = 0 };
    r->bus[r->nbus++] = f;
    if (fifo_too && rig_is_estop(r, id))
        r->fifo[r->nfifo++] = f;
}

static void fresh(rig_t *r, rxorder_t *ro)
{
    memset(r, 0, sizeof *r);
    rxorder_init(ro);
}

static rxorder_io_t io_of(rig_t *r, bool drained)
{
    return (rxorder_io_t){ .recv = rig_recv, .recv_estop = rig_recv_estop, .is_estop = rig_is_estop,
                           .deliver = rig_deliver, .ctx = r, .empty_is_drained = drained };
}

static void test_rxorder_estop_after_the_frames_before_it(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    arrive(&r, CLEAR_ID, true);
    arrive(&r, ESTOP_ID, true);
    arrive(&r, ID(0x02), true); /* after it */
    rxorder_io_t io = io_of(&r, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 3);
    assert_int_equal(r.got[0], CLEAR_ID);
    assert_false(r.got_estop[0]);
    assert_int_equal(r.got[1], ESTOP_ID);
    assert_true(r.got_estop[1]);
    assert_int_equal(r.got[2], ID(0x02));
    assert_false(r.got_estop[2]);
}

/* A backlog past the step's bound: the ESTOP in the FIFO makes the step read
 * on to it (the frames before it first), not one frame further. */
static void test_rxorder_estop_behind_a_backlog_read_up_to_it_this_step(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    for (unsigned i = 0; i < 10; i++)
        arrive(&r, ID(0x04), true);
    arrive(&r, 0x000, true);
    arrive(&r, ID(0x04), true);
    rxorder_io_t io = io_of(&r, true);
    assert_int_equal(rxorder_step(&ro, &io, 4), 0);
    assert_int_equal(r.ngot, 11);
    for (unsigned i = 0; i < 10; i++)
        assert_false(r.got_estop[i]);
    assert_true(r.got_estop[10]);
    r.ngot = 0;
    assert_int_equal(rxorder_step(&ro, &io, 4), 0); /* the rest, no ESTOP again */
    assert_int_equal(r.ngot, 1);
    assert_false(r.got_estop[0]);
}

/* An ESTOP the ordinary stream shows before the FIFO is read: delivered in its
 * place once; its FIFO copy, read in the next step, is not delivered again. */
static void test_rxorder_each_estop_once_whichever_stream_first(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    arrive(&r, CLEAR_ID, true);
    arrive(&r, ESTOP_ID, false);
    rxorder_io_t io = io_of(&r, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 2);
    assert_true(r.got_estop[1]);
    r.fifo[r.nfifo++] = r.bus[1]; /* the FIFO's copy, late */
    r.ngot = 0;
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 0);
}

/* The ordinary stream lost an ESTOP's copy (a full socket buffer): the FIFO's
 * is delivered after every frame of the step, and the next ESTOP is in order
 * again once the stream was read to its end. */
static void test_rxorder_copy_lost_delivered_from_the_fifo_then_in_order_again(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    r.fifo[r.nfifo++] = (hal_can_frame_t){ .id = ESTOP_ID };
    arrive(&r, CLEAR_ID, true);
    rxorder_io_t io = io_of(&r, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 2);
    assert_false(r.got_estop[0]);
    assert_true(r.got_estop[1]);
    r.ngot = 0;
    arrive(&r, CLEAR_ID, true);
    arrive(&r, ESTOP_ID, true);
    arrive(&r, ID(0x02), true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 3);
    assert_true(r.got_estop[1]);
    assert_false(r.got_estop[2]);
}

/* Lockstep: the ESTOP's copy is behind the grant (not in the pending queue),
 * so the FIFO's is delivered after the step's frames; the copy, popped at the
 * next grant, is not delivered again (no drain-resync there). */
static void test_rxorder_lockstep_copy_behind_the_grant_delivered_once(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    arrive(&r, CLEAR_ID, true);
    r.fifo[r.nfifo++] = (hal_can_frame_t){ .id = ESTOP_ID };
    rxorder_io_t io = io_of(&r, false);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 2);
    assert_true(r.got_estop[1]);
    r.ngot = 0;
    arrive(&r, ESTOP_ID, false); /* the copy, read at the next boundary */
    io.recv_estop = NULL;
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(r.ngot, 0);
}

/* An ESTOP flood in the ordinary stream ends the step's reading at the bound. */
static unsigned flood_reads;
static int flood_recv(void *ctx, hal_can_frame_t *f)
{
    (void)ctx;
    flood_reads++;
    *f = (hal_can_frame_t){ .id = ESTOP_ID };
    return 1;
}

static void count_deliver(void *ctx, const hal_can_frame_t *f, bool estop)
{
    (void)f;
    (void)estop;
    (*(unsigned *)ctx)++;
}

static void test_rxorder_estop_flood_bounded_per_step(void **state)
{
    (void)state;
    rxorder_t ro;
    rxorder_init(&ro);
    unsigned delivered = 0;
    flood_reads = 0;
    const rxorder_io_t io = { .recv = flood_recv, .recv_estop = NULL, .is_estop = rig_is_estop,
                              .deliver = count_deliver, .ctx = &delivered, .empty_is_drained = true };
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    assert_int_equal(flood_reads, RXORDER_ESTOP_PER_STEP_MAX);
    assert_int_equal(delivered, RXORDER_ESTOP_PER_STEP_MAX);
}

/* Through the firmware: CLEAR_FAULTS then ESTOP in one step ends in ESTOP;
 * ESTOP then CLEAR_FAULTS ends IDLE (each in bus order). */
static void test_rxorder_firmware_clear_faults_then_estop_stays_estopped(void **state)
{
    (void)state;
    rig_t r;
    rxorder_t ro;
    fresh(&r, &ro);
    static hal_t hal;
    static fw_t fw;
    fake_hal_init(&hal);
    uint32_t now = 0;
    fw_init(&fw, &hal, now, (uint8_t)NODE);
    r.fw = &fw;
    rxorder_io_t io = io_of(&r, true);
    fw_status_t st;

    arrive(&r, ESTOP_ID, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    fw_step(&fw, now += FW_STEP_PERIOD_US);
    fw_get_status(&fw, &st);
    assert_int_equal(st.state, 4); /* ESTOP */

    arrive(&r, CLEAR_ID, true);
    arrive(&r, ESTOP_ID, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    fw_step(&fw, now += FW_STEP_PERIOD_US);
    fw_get_status(&fw, &st);
    assert_int_equal(st.state, 4); /* the ESTOP came last */

    arrive(&r, ESTOP_ID, true);
    arrive(&r, CLEAR_ID, true);
    assert_int_equal(rxorder_step(&ro, &io, 32), 0);
    fw_step(&fw, now += FW_STEP_PERIOD_US);
    fw_get_status(&fw, &st);
    assert_int_equal(st.state, 1); /* IDLE: the CLEAR_FAULTS came last */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rxorder_estop_after_the_frames_before_it),
        cmocka_unit_test(test_rxorder_estop_behind_a_backlog_read_up_to_it_this_step),
        cmocka_unit_test(test_rxorder_each_estop_once_whichever_stream_first),
        cmocka_unit_test(test_rxorder_copy_lost_delivered_from_the_fifo_then_in_order_again),
        cmocka_unit_test(test_rxorder_lockstep_copy_behind_the_grant_delivered_once),
        cmocka_unit_test(test_rxorder_estop_flood_bounded_per_step),
        cmocka_unit_test(test_rxorder_firmware_clear_faults_then_estop_stays_estopped),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
