/* test_replay.c - the candump -L log reader of --replay (sim/replay.c). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "replay.h"

static char path[64];

static void write_log(const char *text)
{
    snprintf(path, sizeof path, "/tmp/ddrive-test-replay-%d.log", (int)getpid());
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* *r = the log text, which must load */
static void load_log(replay_t *r, const char *text)
{
    char err[128];
    write_log(text);
    if (!replay_load(r, path, err, sizeof err))
        fail_msg("%s", err);
}

static int teardown(void **state)
{
    (void)state;
    unlink(path);
    return 0;
}

static void test_replay_load_candump_lines_times_relative_to_first(void **state)
{
    (void)state;
    replay_t r;
    load_log(&r, "(1700000000.500000) vcan0 024#E803F401\n"
                "(1700000000.520250) vcan0 020#\n"
                "\n"
                "(1700000001.5) can1 7FF#0102030405060708\n");
    assert_int_equal(r.count, 3);
    assert_int_equal(r.frames[0].t_us, 0);
    assert_int_equal(r.frames[0].frame.id, 0x024);
    assert_int_equal(r.frames[0].frame.dlc, 4);
    assert_int_equal(r.frames[0].frame.data[0], 0xE8);
    assert_int_equal(r.frames[0].frame.data[3], 0x01);
    assert_int_equal(r.frames[1].t_us, 20250);
    assert_int_equal(r.frames[1].frame.dlc, 0);
    assert_int_equal(r.frames[2].t_us, 1000000);
    assert_int_equal(r.frames[2].frame.id, 0x7FF);
    assert_int_equal(r.frames[2].frame.dlc, 8);
    replay_free(&r);
}

static void test_replay_next_due_delivers_in_order_at_their_times(void **state)
{
    (void)state;
    replay_t r;
    load_log(&r, "(10.000000) vcan0 021#01\n(10.001000) vcan0 022#02\n(10.001000) vcan0 023#03\n");
    const hal_can_frame_t *f = replay_next_due(&r, 0);
    assert_non_null(f);
    assert_int_equal(f->id, 0x021);
    assert_null(replay_next_due(&r, 999));
    f = replay_next_due(&r, 1000);
    assert_non_null(f);
    assert_int_equal(f->id, 0x022);
    f = replay_next_due(&r, 1000);
    assert_non_null(f);
    assert_int_equal(f->id, 0x023);
    assert_null(replay_next_due(&r, 5000000));
    replay_free(&r);
}

static void test_replay_load_skips_extended_remote_and_fd_frames(void **state)
{
    (void)state;
    replay_t r;
    load_log(&r, "(1.0) vcan0 12345678#00\n(1.1) vcan0 123#R\n(1.2) vcan0 123##1AA\n(1.3) vcan0 123#AA\n");
    assert_int_equal(r.count, 1);
    assert_int_equal(r.skipped, 3);
    assert_int_equal(r.frames[0].t_us, 300000); /* relative to the log's first line */
    replay_free(&r);
}

static void expect_error(const char *text, const char *needle)
{
    write_log(text);
    replay_t r;
    char err[256];
    assert_false(replay_load(&r, path, err, sizeof err));
    if (!strstr(err, needle))
        fail_msg("error \"%s\" lacks \"%s\"", err, needle);
    assert_non_null(strstr(err, path));
}

static void test_replay_load_bad_lines_name_file_and_line(void **state)
{
    (void)state;
    expect_error("(1.0) vcan0 123#00\nnot a line\n", ":2: expected a timestamp");
    expect_error("(1.0) vcan0 12#00\n", ":1: identifier must be");
    expect_error("(1.0) vcan0 123#0\n", ":1: data is not whole hexadecimal bytes");
    expect_error("(1.0) vcan0 123#000102030405060708\n", ":1: more than 8 data bytes");
    expect_error("(2.0) vcan0 123#00\n(1.0) vcan0 123#00\n", ":2: timestamp goes backwards");
    expect_error("(1.0) vcan0 1G3#00\n", ":1: identifier is not hexadecimal");
    expect_error("(1.0)\n", ":1: expected an interface name");
}

static void test_replay_load_missing_file_fails(void **state)
{
    (void)state;
    replay_t r;
    char err[256];
    assert_false(replay_load(&r, "/nonexistent/ddrive.log", err, sizeof err));
    assert_non_null(strstr(err, "/nonexistent/ddrive.log"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_teardown(test_replay_load_candump_lines_times_relative_to_first, teardown),
        cmocka_unit_test_teardown(test_replay_next_due_delivers_in_order_at_their_times, teardown),
        cmocka_unit_test_teardown(test_replay_load_skips_extended_remote_and_fd_frames, teardown),
        cmocka_unit_test_teardown(test_replay_load_bad_lines_name_file_and_line, teardown),
        cmocka_unit_test(test_replay_load_missing_file_fails),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
